"""Unicycle odometry (``robot,t,distance,heading_change``) for team range logs: the Pose2 path
of the trajectory smoother, its simulation and parsing, and ``lcgp localize`` end to end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from lcgp_gtsam.cli.main import main
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.log_localization import localize_log
from lcgp_gtsam.estimation.smoother import initial_headings, smooth_trajectory
from lcgp_gtsam.io.log_csv import read_log_csv
from lcgp_gtsam.io.plan_dir import write_trajectories
from lcgp_gtsam.model.range_log import odometry_form, parse_odometry
from lcgp_gtsam.model.scenario import Scenario, load_scenario
from lcgp_gtsam.montecarlo.range_log_simulation import simulate_odometry_log, simulate_range_log

SCENARIO = {
    "name": "unicycle-log",
    "bounds": {"x": [0, 20], "y": [0, 20]},
    "sensing_radius": 30.0,
    "noise": {"sigma": 0.2},
    "robots": [
        {"name": "a0", "start": [1, 1], "goal": [1, 1], "anchor": True},
        {"name": "a1", "start": [19, 1], "goal": [19, 1], "anchor": True},
        {"name": "a2", "start": [10, 19], "goal": [10, 19], "anchor": True},
        {"name": "r0", "start": [5, 5], "goal": [5, 5]},
        {"name": "r1", "start": [14, 12], "goal": [14, 12]},
    ],
}
T = 12


def _unicycle_truth(scn: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(T, n, 2) positions and (T-1, n, 2) exact (distance, heading_change) of two robots
    driving arcs (r1 waits at steps 4 and 5), integrated by hand from a start and heading."""
    n = len(scn.robots)
    pos = np.broadcast_to(scn.starts, (T, n, 2)).copy()
    odo = np.full((T - 1, n, 2), np.nan)
    for i, heading, turn, dist in ((3, 0.4, 0.15, 0.9), (4, 2.5, -0.2, 0.7)):
        p, h = scn.starts[i].copy(), heading
        for t in range(T):
            pos[t, i] = p
            if t < T - 1:
                d = 0.0 if (i == 4 and t in (4, 5)) else dist
                odo[t, i] = (d, turn)
                p = p + d * np.array([np.cos(h), np.sin(h)])
                h += turn
    return pos, odo


@pytest.fixture(scope="module")
def scn() -> Scenario:
    return Scenario.from_dict(SCENARIO)


def _steps(scn: Scenario, pos: np.ndarray, sigma: float) -> list:
    n = len(scn.robots)
    anc = scn.anchors
    pairs = np.array([(a, b) for a in range(n) for b in range(a + 1, n) if not anc[a] & anc[b]])
    out = []
    for t in range(pos.shape[0]):
        z = np.linalg.norm(pos[t, pairs[:, 0]] - pos[t, pairs[:, 1]], axis=1)
        out.append((pairs, z, np.full(len(z), sigma)))
    return out


@pytest.mark.parametrize(("method", "tol", "spread"), [("batch", 1e-6, 0.3), ("isam2", 1e-4, 0.05)])
def test_exact_unicycle_odometry_recovers_the_truth(scn, method, tol, spread):
    # exact data modelled as precise (sigmas 1e-3): the weak heading prior at the perturbed
    # start's headings then moves the optimum by far less than the tolerance. ISAM2 stops
    # relinearizing below its threshold, hence its looser tolerance; its undamped steps need
    # a closer start (the first headings come from the start's first displacement)
    pos, odo = _unicycle_truth(scn)
    init = pos + np.random.default_rng(3).normal(0.0, spread, pos.shape)
    out = smooth_trajectory(
        scn.anchors,
        pos[:, scn.anchors],
        _steps(scn, pos, 1e-3),
        init,
        odometry=odo,
        odometry_sigma=1e-3,
        odometry_kind="unicycle",
        odometry_heading_sigma=1e-3,
        method=method,
        marginals=True,
    )
    assert (out.statuses == "converged").all()
    np.testing.assert_allclose(out.estimates, pos, atol=tol)
    cov = out.covariances[:, ~scn.anchors]
    assert np.all(np.linalg.eigvalsh(cov) > 0)


def test_unicycle_covariance_is_the_world_frame_translation_block(scn):
    """The reported covariance is the world-frame position block (GTSAM's Pose2 covariance is
    in the body frame): rotating the whole problem (anchors, truth, start) by R must rotate
    the estimates by R and every covariance to R C R^T, while the body-frame blocks (the
    headings turn with R) would not change."""
    pos, odo = _unicycle_truth(scn)
    steps = _steps(scn, pos, 0.1)
    rot = 0.7  # rotate the whole problem: world-frame covariances must rotate with it
    c, s = np.cos(rot), np.sin(rot)
    R = np.array([[c, -s], [s, c]])
    base = smooth_trajectory(
        scn.anchors, pos[:, scn.anchors], steps, pos, odometry=odo, odometry_kind="unicycle",
        marginals=True,
    )  # fmt: skip
    turned = pos @ R.T
    out = smooth_trajectory(
        scn.anchors, turned[:, scn.anchors], steps, turned, odometry=odo,
        odometry_kind="unicycle", marginals=True,
    )  # fmt: skip
    na = ~scn.anchors
    np.testing.assert_allclose(out.estimates[:, na], base.estimates[:, na] @ R.T, atol=1e-6)
    want = R @ base.covariances[:, na] @ R.T
    np.testing.assert_allclose(out.covariances[:, na], want, rtol=1e-4, atol=1e-10)


def test_simulated_unicycle_odometry_dead_reckons_the_truth(scn):
    pos, odo = _unicycle_truth(scn)
    frame = simulate_odometry_log(scn, pos, 0, 0.0, form="unicycle", heading_sigma=0.0)
    assert list(frame.columns) == ["robot", "t", "distance", "heading_change"]
    assert odometry_form(frame) == "unicycle"
    parsed = parse_odometry(scn, frame, np.arange(T))
    heading = initial_headings(pos)
    for i in np.flatnonzero(~scn.anchors).tolist():  # integrate from the true start and heading
        p, h = pos[0, i].copy(), heading[0, i]
        for t in range(T - 1):
            d, turn = parsed[t, i]
            p = p + d * np.array([np.cos(h), np.sin(h)])
            h += turn
            np.testing.assert_allclose(p, pos[t + 1, i], atol=1e-9)
    np.testing.assert_allclose(parsed[:, ~scn.anchors, 0], odo[:, ~scn.anchors, 0], atol=1e-12)
    noisy = parse_odometry(
        scn, simulate_odometry_log(scn, pos, 5, 0.1, form="unicycle"), np.arange(T)
    )
    err = (noisy - parsed)[:, ~scn.anchors]
    assert 0.05 < err[..., 0].std() < 0.2 and 0.02 < err[..., 1].std() < 0.1


def test_noisy_unicycle_log_is_about_as_accurate_as_world_frame_odometry(scn):
    """The same trajectories and ranges, odometry in either form with equal distance and
    per-axis sigmas: the unicycle smoother must be within a factor 1.5 of the world-frame
    one (their odometry information differs, the heading being estimated, but both are far
    better than ranges at a single timestep)."""
    pos, _ = _unicycle_truth(scn)
    ranges, anchors, truth = simulate_range_log(scn, pos, 11)
    world = simulate_odometry_log(scn, pos, 11, 0.05)
    unicycle = simulate_odometry_log(scn, pos, 11, 0.05, form="unicycle", heading_sigma=0.02)
    common = {"estimator": "smoothing", "odometry_sigma": 0.05, "truth": truth}
    w = localize_log(scn, ranges, anchors, odometry=world, **common)
    u = localize_log(scn, ranges, anchors, odometry=unicycle, odometry_heading_sigma=0.02, **common)
    snap = localize_log(scn, ranges, anchors, truth=truth)
    ratio = u.summary["rmse_m"] / w.summary["rmse_m"]
    assert 1 / 1.5 < ratio < 1.5, (u.summary["rmse_m"], w.summary["rmse_m"])
    assert u.summary["rmse_m"] < snap.summary["rmse_m"]
    assert u.summary["crlb_kind"] == "snapshot"


def test_unicycle_parse_errors_are_one_line(scn, tmp_path):
    times = np.arange(3)
    both = pd.DataFrame({"robot": ["r0"], "t": [0], "dx": [1.0], "dy": [0.0], "distance": [1.0]})
    with pytest.raises(InputError, match="has both world-frame"):
        parse_odometry(scn, both, times)
    half = pd.DataFrame({"robot": ["r0"], "t": [0], "distance": [1.0]})
    with pytest.raises(InputError, match=r"missing column.* heading_change"):
        parse_odometry(scn, half, times)
    bad = pd.DataFrame({"robot": ["r0"], "t": [0], "distance": ["x"], "heading_change": [0.0]})
    with pytest.raises(InputError, match="line 2: distance"):
        parse_odometry(scn, bad, times)
    d3 = dict(SCENARIO, dimension=3, bounds={"x": [0, 20], "y": [0, 20], "z": [0, 5]})
    d3["robots"] = [dict(r, start=[*r["start"], 1], goal=[*r["goal"], 1]) for r in d3["robots"]]
    d3["robots"].append({"name": "a3", "start": [10, 10, 4], "goal": [10, 10, 4], "anchor": True})
    scn3 = Scenario.from_dict(d3)
    uni = pd.DataFrame({"robot": ["r0"], "t": [0], "distance": [1.0], "heading_change": [0.0]})
    with pytest.raises(InputError, match="needs a 2-D scenario") as info:
        parse_odometry(scn3, uni, times)
    assert "\n" not in str(info.value)
    with pytest.raises(InputError, match="needs a 2-D scenario"):
        simulate_odometry_log(scn3, np.zeros((3, 5, 3)), 0, 0.1, form="unicycle")


def _case1_plan(tmp: Path, scn: Scenario, steps: int) -> Path:
    s = np.linspace(0.0, 1.0, steps)[:, None, None]
    traj = scn.starts[None] * (1 - s) + scn.goals[None] * s
    d = tmp / "plan"
    d.mkdir()
    (d / "scenario.yaml").write_text(scn.to_yaml())
    write_trajectories(d / "trajectories.csv", scn.robot_names, np.transpose(traj, (1, 0, 2)))
    return d


@pytest.mark.parametrize("estimator", ["smoothing", "isam2"])
def test_cli_simulate_then_localize_unicycle_on_case_1(tmp_path, case_files, estimator, capsys):
    scn = load_scenario(case_files[1])
    plan = _case1_plan(tmp_path, scn, 10)
    log = tmp_path / "log"
    argv = [
        "simulate-ranges", str(plan), "--out", str(log), "--odometry-sigma", "0.05",
        "--odometry-form", "unicycle", "--odometry-heading-sigma", "0.02", "--seed", "2",
    ]  # fmt: skip
    assert main(argv) == 0
    odo = read_log_csv(log / "odometry.csv")
    assert odometry_form(odo) == "unicycle"
    assert json.loads((log / "summary.json").read_text())["odometry_form"] == "unicycle"
    out = tmp_path / "est"
    argv = [
        "localize", "--scenario", str(log / "scenario.yaml"), "--ranges", str(log / "ranges.csv"),
        "--odometry", str(log / "odometry.csv"), "--odometry-sigma", "0.05",
        "--odometry-heading-sigma", "0.02", "--estimator", estimator,
        "--anchors", str(log / "anchors.csv"),
        "--truth", str(log / "truth.csv"), "--out", str(out), "-q",
    ]  # fmt: skip
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    n_robots = int((~scn.anchors).sum())
    assert summary["localized"] == 10 * n_robots
    assert summary["settings"]["odometry_heading_sigma"] == 0.02
    est = pd.read_csv(out / "estimates.csv")
    assert np.isfinite(est["error"]).all()
    # the ranges alone (snapshot) versus ranges + unicycle odometry on the same log (the
    # anchors move along their plan: both are given anchors.csv)
    snap = tmp_path / "snap"
    anchors = ["--anchors", str(log / "anchors.csv")]
    truth = ["--truth", str(log / "truth.csv")]
    assert main([*argv[:5], *anchors, *truth, "--out", str(snap), "-q"]) == 0
    snap_rmse = json.loads((snap / "summary.json").read_text())["rmse_m"]
    # on this short straight-line log the unicycle smoothers stay within 2x the error of the
    # multi-hypothesis snapshot estimator (they do not beat it here)
    assert summary["rmse_m"] < 2.0 * snap_rmse
    capsys.readouterr()
    bad = tmp_path / "bad.csv"
    odo.assign(dx=0.0).to_csv(bad, index=False)
    code = main([*argv[:6], str(bad), *argv[7:-3], "--out", str(tmp_path / "x"), "-q"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "both world-frame" in err[0]
