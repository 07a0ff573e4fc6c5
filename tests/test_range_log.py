"""Range logs: the CSV formats and their validation, simulated logs, ``localize_log`` and the
``lcgp localize`` / ``lcgp simulate-ranges`` commands end to end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from lcgp_gtsam.cli.main import main
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.fim import fim_gtsam
from lcgp_gtsam.estimation.graph import measured_pairs, pair_distances
from lcgp_gtsam.estimation.localizer import Localizer
from lcgp_gtsam.estimation.log_localization import localize_log
from lcgp_gtsam.io.log_csv import read_log_csv
from lcgp_gtsam.io.plan_dir import write_trajectories
from lcgp_gtsam.model.noise import RangeModel, RangeNoise
from lcgp_gtsam.model.range_log import parse_odometry, parse_range_log
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.montecarlo.range_log_simulation import simulate_odometry_log, simulate_range_log

SCENARIO = {
    "name": "small-log",
    "bounds": {"x": [0, 20], "y": [0, 20]},
    "sensing_radius": 30.0,
    "noise": {"sigma": 0.25},
    "robots": [
        {"name": "a0", "start": [1, 1], "goal": [1, 1], "anchor": True},
        {"name": "a1", "start": [19, 1], "goal": [19, 1], "anchor": True},
        {"name": "a2", "start": [19, 19], "goal": [19, 19], "anchor": True},
        {"name": "a3", "start": [1, 19], "goal": [1, 19], "anchor": True},
        {"name": "r0", "start": [5, 5], "goal": [15, 5]},
        {"name": "r1", "start": [5, 15], "goal": [15, 15]},
        {"name": "r2", "start": [10, 8], "goal": [10, 12]},
    ],
}
T = 20


@pytest.fixture(scope="module")
def scn() -> Scenario:
    return Scenario.from_dict(SCENARIO)


@pytest.fixture(scope="module")
def traj(scn) -> np.ndarray:
    """(T, n, d): every robot on a straight line from start to goal."""
    s = np.linspace(0.0, 1.0, T)[:, None, None]
    return scn.starts[None] * (1 - s) + scn.goals[None] * s


def _ranges(rows: list[tuple]) -> pd.DataFrame:
    return pd.DataFrame(rows, columns=["t", "robot_a", "robot_b", "range"])


GOOD = [(0, "a0", "r0", 5.6), (0, "a1", "r0", 14.5), (1, "a2", "r1", 14.0)]


# ---------------------------------------------------------------------------------------------
# Validation: every bad input is one InputError line naming the file and line


@pytest.mark.parametrize(
    ("rows", "field", "text"),
    [
        ([(0, "a0", "r00", 5.0)], "ranges.csv line 2: robot_b", "did you mean 'r0'?"),
        ([(0, "a0", "r0", -1.0)], "ranges.csv line 2: range", ">= 0"),
        ([(0, "a0", "r0", float("nan"))], "ranges.csv line 2: range", "finite"),
        ([(0, "a0", "r0", "far")], "ranges.csv line 2: range", "not a number"),
        ([(1, "a0", "r0", 5.0), (0, "a1", "r0", 5.0)], "ranges.csv line 3: t", "non-decreasing"),
        ([(0, "r0", "r0", 5.0)], "ranges.csv line 2: robot_b", "measured against itself"),
        ([(0.5, "a0", "r0", 5.0)], "ranges.csv line 2: t", "integer"),
        ([(-1, "a0", "r0", 5.0)], "ranges.csv line 2: t", "non-negative"),
    ],
)
def test_bad_ranges_are_one_line(scn, rows, field, text):
    with pytest.raises(InputError) as info:
        parse_range_log(scn, _ranges(rows))
    assert info.value.field == field
    assert text in info.value.problem and "\n" not in str(info.value)


def test_missing_columns_and_empty_frames(scn):
    with pytest.raises(InputError, match=r"ranges.csv: missing column\(s\) range"):
        parse_range_log(scn, _ranges(GOOD).drop(columns="range"))
    with pytest.raises(InputError, match=r"ranges\.csv: has no rows"):
        parse_range_log(scn, _ranges([]))
    bad_sigma = _ranges(GOOD).assign(sigma=[0.1, 0.0, 0.1])
    with pytest.raises(InputError, match="line 3: sigma: must be a positive number"):
        parse_range_log(scn, bad_sigma)


def _anchors(scn, times, drop: int | None = None, extra: list | None = None) -> pd.DataFrame:
    rows = [
        (name, t, *scn.starts[i])
        for i, name in enumerate(scn.robot_names)
        if scn.anchors[i]
        for t in times
    ]
    if drop is not None:
        rows.pop(drop)
    rows += extra or []
    return pd.DataFrame(rows, columns=["robot", "t", "x", "y"])


def test_bad_anchor_files_are_one_line(scn):
    ranges = _ranges(GOOD)
    with pytest.raises(InputError, match="no row for 'a0' at timestep t = 1"):
        parse_range_log(scn, ranges, _anchors(scn, [0, 1], drop=1))
    dup = _anchors(scn, [0, 1], extra=[("a2", 1, 19.0, 19.0)])
    with pytest.raises(InputError, match="a second row for 'a2' at t = 1"):
        parse_range_log(scn, ranges, dup)
    with pytest.raises(InputError, match="'r0' is not an anchor"):
        parse_range_log(scn, ranges, _anchors(scn, [0, 1], extra=[("r0", 0, 5.0, 5.0)]))
    back = _anchors(scn, [1, 0])
    with pytest.raises(InputError, match="must be in increasing t"):
        parse_range_log(scn, ranges, back)
    with pytest.raises(InputError, match=r"missing column\(s\) y"):
        parse_range_log(scn, ranges, _anchors(scn, [0, 1]).drop(columns="y"))
    with pytest.raises(InputError, match="has a z column but the scenario is 2-D"):
        parse_range_log(scn, ranges, _anchors(scn, [0, 1]).assign(z=0.0))


def test_odometry_forms(scn):
    times = np.arange(3)
    unicycle = pd.DataFrame({"robot": ["r0"], "t": [0], "distance": [1.0], "heading_change": [0]})
    np.testing.assert_array_equal(parse_odometry(scn, unicycle, times)[0, 4], [1.0, 0.0])
    odo = pd.DataFrame({"robot": ["r0", "r1", "r0"], "t": [0, 0, 1], "dx": [1, 2, 3], "dy": 0.5})
    out = parse_odometry(scn, odo, times)
    assert out.shape == (2, 7, 2)
    np.testing.assert_array_equal(out[0, 4], [1.0, 0.5])
    np.testing.assert_array_equal(out[1, 4], [3.0, 0.5])
    assert np.isnan(out[1, 5]).all() and np.isnan(out[:, :4]).all()
    with pytest.raises(InputError, match="a second row for 'r0' at t = 0"):
        parse_odometry(scn, pd.concat([odo, odo.iloc[:1]]), times)


def test_csv_files_read_as_text_names_and_empty_files_fail(tmp_path):
    p = tmp_path / "ranges.csv"
    p.write_text("t,robot_a,robot_b,range\n0,007,nan,1.5\n")
    frame = read_log_csv(p, ("robot_a", "robot_b"))
    assert frame["robot_a"].tolist() == ["007"] and frame["robot_b"].tolist() == ["nan"]
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(InputError, match="not a readable CSV"):
        read_log_csv(empty)
    with pytest.raises(InputError, match="no such file"):
        read_log_csv(tmp_path / "missing.csv")


def test_static_anchors_and_timesteps(scn):
    ranges = _ranges([(2, "a0", "r0", 5.0), (4, "a1", "r1", 5.0)])
    log = parse_range_log(scn, ranges)
    np.testing.assert_array_equal(log.times, [2, 4])  # t = 3 holds no data: no timestep
    assert [s[1].tolist() for s in log.steps] == [[5.0], [5.0]]
    assert log.anchor_positions.shape == (2, 4, 2)
    np.testing.assert_array_equal(log.anchor_positions[1], scn.starts[scn.anchors])
    # odometry linking 2 -> 3 adds t = 3 (empty); the whole span is every integer
    linked = parse_range_log(scn, ranges, also=np.array([2, 3, 7]))
    np.testing.assert_array_equal(linked.times, [2, 3, 4])
    assert [s[1].tolist() for s in linked.steps] == [[5.0], [], [5.0]]
    np.testing.assert_array_equal(parse_range_log(scn, ranges, span=True).times, [2, 3, 4])
    assert not log.has_sigma and np.isnan(log.steps[0][2]).all()


# ---------------------------------------------------------------------------------------------
# Simulation


def test_simulated_log_is_the_noise_model_drawn_in_order(scn, traj):
    noise = RangeNoise("gaussian", 0.3, bias=0.1)
    ranges, anchors, truth = simulate_range_log(scn, traj, 5, noise)
    pairs = [measured_pairs(traj[t], scn.sensing_radius) for t in range(T)]
    lengths = np.concatenate([pair_distances(traj[t], pairs[t]) for t in range(T)])
    n = np.random.default_rng(5).standard_normal(lengths.shape)
    np.testing.assert_allclose(ranges["range"], lengths + 0.3 * n + 0.1, atol=1e-12)
    assert ranges["t"].tolist() == [t for t in range(T) for _ in range(len(pairs[t]))]
    assert len(anchors) == 4 * T and len(truth) == 7 * T
    back = parse_range_log(scn, ranges, anchors)
    np.testing.assert_array_equal(back.anchor_positions, traj[:, scn.anchors])


def test_nlos_ranges_cross_obstacles():
    data = dict(SCENARIO, obstacles=[{"circle": {"center": [10, 2], "radius": 1.0}}])
    scn = Scenario.from_dict(data)
    pos = scn.starts[None]
    noise = RangeNoise("gaussian", 1e-9, nlos_bias=2.0)
    ranges, _, _ = simulate_range_log(scn, pos, 0, noise)
    pairs = measured_pairs(pos[0], scn.sensing_radius)
    extra = ranges["range"].to_numpy() - pair_distances(pos[0], pairs)
    # a0 (1, 1) - a1 (19, 1) passes 1 m from the disc centre at (10, 2): blocked
    names = list(zip(ranges["robot_a"], ranges["robot_b"], strict=True))
    assert extra[names.index(("a0", "a1"))] == pytest.approx(2.0)
    blocked = np.abs(extra - 2.0) < 1e-6
    assert 1 <= blocked.sum() < len(pairs) // 2 and np.all(np.abs(extra[~blocked]) < 1e-6)


# ---------------------------------------------------------------------------------------------
# localize_log


def test_snapshot_estimates_are_the_timestep_solves(scn, traj):
    ranges, anchors, truth = simulate_range_log(scn, traj, 2)
    res = localize_log(scn, ranges, anchors, init=truth, truth=truth)
    est = res.estimates
    assert list(est.columns) == [
        "robot", "t", "time", "x", "y", "status", "std_x", "std_y", "cov_xy",
        "true_x", "true_y", "error", "crlb", "alt_x", "alt_y", "nees",
    ]  # fmt: skip
    assert len(est) == 7 * T
    for t in (0, 7, 19):
        rows = ranges[ranges["t"] == t]
        idx = {name: i for i, name in enumerate(scn.robot_names)}
        pairs = np.array(
            [[idx[a], idx[b]] for a, b in zip(rows.robot_a, rows.robot_b, strict=True)]
        )
        loc = Localizer(scn.anchors, traj[t, scn.anchors], pairs, 0.25)
        direct = loc.solve(rows["range"].to_numpy(), traj[t], marginals=True)
        np.testing.assert_allclose(res.positions[t], direct.estimates, atol=1e-9)
        at_t = est[est["t"] == t].set_index("robot")
        r0 = scn.robot_index("r0")
        assert at_t.loc["r0", "x"] == pytest.approx(direct.estimates[r0, 0], abs=1e-9)
        assert direct.covariances is not None
        assert at_t.loc["r0", "std_y"] == pytest.approx(np.sqrt(direct.covariances[r0, 1, 1]))
        # per-robot CRLB: sqrt(trace) of the robot's block of the inverse GTSAM FIM at truth
        inv = np.linalg.inv(fim_gtsam(traj[t], scn.anchors, 30.0, RangeNoise("gaussian", 0.25)))
        assert at_t.loc["r1", "crlb"] == pytest.approx(np.sqrt(inv[2, 2] + inv[3, 3]))
    err = np.linalg.norm(res.positions - traj, axis=-1)[:, ~scn.anchors]
    assert res.summary["rmse_m"] == pytest.approx(np.sqrt(np.mean(err**2)))
    assert (est.loc[est.robot == "a1", "status"] == "anchor").all()
    assert est["time"].tolist() == (est["t"] * scn.dt).tolist()


def test_gaussian_log_reaches_the_crlb(scn, traj):
    for seed in (0, 1, 2):
        ranges, anchors, truth = simulate_range_log(scn, traj, seed)
        res = localize_log(scn, ranges, anchors, truth=truth, marginals=False)
        assert res.summary["localized"] == 3 * T
        assert 0.6 < res.summary["rmse_over_crlb"] < 1.3


def test_outliers_huber_beats_plain_least_squares(scn, traj):
    noise = RangeNoise("gaussian", 0.25, outlier_rate=0.05)
    ratios: dict[str, list[float]] = {"none": [], "huber": []}
    for seed in range(5):
        ranges, anchors, truth = simulate_range_log(scn, traj, seed, noise)
        for kernel in ratios:
            model = RangeModel(sigma=0.25, robust=kernel)  # type: ignore[arg-type]
            res = localize_log(
                scn, ranges, anchors, truth=truth, range_model=model, marginals=False
            )
            ratios[kernel].append(res.summary["rmse_over_crlb"])
    assert np.median(ratios["huber"]) < 2.0 < np.median(ratios["none"])
    assert sum(h < p for h, p in zip(ratios["huber"], ratios["none"], strict=True)) >= 4


def test_estimated_anchor_bias_in_a_log(scn, traj):
    ranges, anchors, truth = simulate_range_log(scn, traj[:6], 3, RangeNoise("gaussian", 0.05))
    ranges = ranges.copy()
    biased = ranges["robot_a"].eq("a1") | ranges["robot_b"].eq("a1")
    ranges.loc[biased, "range"] += 0.6
    model = RangeModel(sigma=0.05, estimate_bias="per_anchor")
    res = localize_log(scn, ranges, anchors, truth=truth, range_model=model, init=truth)
    est = res.summary["estimated_bias_m"]
    assert est["a1"] == pytest.approx(0.6, abs=0.08)
    assert abs(est["a0"]) < 0.08 and abs(est["a2"]) < 0.08
    assert res.summary["rmse_m"] < 0.1


def test_undetermined_robot_is_reported_not_guessed(scn, traj):
    ranges, anchors, _ = simulate_range_log(scn, traj[:3], 4)
    only_two = ~(ranges["robot_b"].eq("r2") & ~ranges["robot_a"].isin(["a0", "a1"]))
    only_two &= ~ranges["robot_a"].eq("r2")
    res = localize_log(scn, ranges[only_two], anchors)
    r2 = scn.robot_index("r2")
    # two ranges fix r2 only up to a mirror image... which is still locally determined
    assert np.isfinite(res.positions[:, r2]).all()
    one = ~(ranges["robot_a"].eq("r2") | ranges["robot_b"].eq("r2")) | (
        ranges["robot_a"].eq("a0") & ranges["robot_b"].eq("r2")
    )
    res = localize_log(scn, ranges[one], anchors)
    assert np.isnan(res.positions[:, r2]).all()
    assert (res.status[:, r2] == "unlocalizable").all()
    assert np.isfinite(res.positions[:, scn.robot_index("r0")]).all()
    assert res.covariances is not None and np.isfinite(res.covariances[:, 4]).all()


def test_smoothing_with_odometry(scn, traj):
    ranges, anchors, truth = simulate_range_log(scn, traj, 6)
    rng = np.random.default_rng(0)
    rows = [
        (name, t, *(traj[t + 1, i] - traj[t, i] + rng.normal(0, 0.05, 2)))
        for i, name in enumerate(scn.robot_names)
        for t in range(T - 1)
    ]
    odometry = pd.DataFrame(rows, columns=["robot", "t", "dx", "dy"])
    with pytest.raises(InputError, match="snapshot estimator uses no odometry"):
        localize_log(scn, ranges, anchors, odometry=odometry)
    res = localize_log(
        scn, ranges, anchors, estimator="smoothing", odometry=odometry, odometry_sigma=0.05,
        truth=truth,
    )  # fmt: skip
    snap = localize_log(scn, ranges, anchors, truth=truth)
    assert res.summary["localized"] == 3 * T
    assert res.summary["rmse_m"] < snap.summary["rmse_m"]


# ---------------------------------------------------------------------------------------------
# The command line


def _plan_dir(tmp: Path, scn: Scenario, traj: np.ndarray) -> Path:
    d = tmp / "plan"
    d.mkdir()
    (d / "scenario.yaml").write_text(scn.to_yaml())
    write_trajectories(d / "trajectories.csv", scn.robot_names, np.transpose(traj, (1, 0, 2)))
    return d


def _one_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


def test_cli_simulate_then_localize_round_trip(tmp_path, scn, traj, capsys):
    plan = _plan_dir(tmp_path, scn, traj)
    log = tmp_path / "log"
    assert main(["simulate-ranges", str(plan), "--out", str(log), "--seed", "3"]) == 0
    assert {p.name for p in log.iterdir()} == {
        "ranges.csv", "anchors.csv", "truth.csv", "scenario.yaml", "summary.json"
    }  # fmt: skip
    out = tmp_path / "loc"
    argv = [
        "localize", "--scenario", str(log / "scenario.yaml"), "--ranges", str(log / "ranges.csv"),
        "--anchors", str(log / "anchors.csv"), "--truth", str(log / "truth.csv"),
        "--out", str(out), "--robust", "huber", "-q",
    ]  # fmt: skip
    capsys.readouterr()
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "RMS error" in printed and "CRLB" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["kind"] == "lcgp-localize" and summary["range_model"]["robust"] == "huber"
    assert summary["inputs"]["ranges"]["sha256"] and "gtsam" in summary["versions"]
    written = pd.read_csv(out / "estimates.csv", dtype={"robot": str})
    api = localize_log(
        scn,
        read_log_csv(log / "ranges.csv", ("robot_a", "robot_b")),
        read_log_csv(log / "anchors.csv"),
        range_model=RangeModel(sigma=0.25, robust="huber"),
        truth=read_log_csv(log / "truth.csv"),
    ).estimates
    pd.testing.assert_frame_equal(written, api, check_dtype=False, atol=1e-12)
    assert summary["rmse_m"] == pytest.approx(
        np.sqrt(np.mean(written.loc[~written.robot.str.startswith("a"), "error"] ** 2))
    )
    # running again replaces the folder; an unrelated folder is refused
    assert main(argv) == 0
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("keep me")
    capsys.readouterr()
    bad = [*argv[:-5], "--out", str(other), "-q"]
    assert main(bad) == 2
    assert "'notes.txt', which lcgp localize did not write" in _one_error(capsys.readouterr().err)
    assert (other / "notes.txt").read_text() == "keep me"


def test_cli_bad_log_is_one_line_exit_2(tmp_path, scn, capsys):
    (tmp_path / "s.yaml").write_text(scn.to_yaml())
    ranges = tmp_path / "ranges.csv"
    ranges.write_text("t,robot_a,robot_b,range\n0,a0,r0,5.0\n0,a0,r9,-2\n")
    code = main(
        ["localize", "--scenario", str(tmp_path / "s.yaml"), "--ranges", str(ranges),
         "--out", str(tmp_path / "o"), "-q"]
    )  # fmt: skip
    assert code == 2
    line = _one_error(capsys.readouterr().err)
    assert "ranges.csv line 3: robot_b" in line and "'r9' is not in scenario" in line
    assert not (tmp_path / "o").exists()
    code = main(["localize", "--ranges", str(ranges), "--out", str(tmp_path / "o"), "-q"])
    assert code == 2 and "--scenario" in _one_error(capsys.readouterr().err)


def test_simulated_odometry_is_the_true_displacement_plus_noise(scn, traj):
    odo = simulate_odometry_log(scn, traj, 4, 0.1)
    assert list(odo.columns) == ["robot", "t", "dx", "dy"] and len(odo) == 3 * (T - 1)
    parsed = parse_odometry(scn, odo, np.arange(T))
    noise = np.random.default_rng([4, 1]).normal(0.0, 0.1, (T - 1, 7, 2))
    want = np.diff(traj, axis=0) + noise
    np.testing.assert_allclose(parsed[:, ~scn.anchors], want[:, ~scn.anchors], atol=1e-12)
    assert np.isnan(parsed[:, scn.anchors]).all()


def test_cli_smoothing_with_simulated_odometry(tmp_path, scn, traj, capsys):
    plan = _plan_dir(tmp_path, scn, traj)
    log = tmp_path / "log"
    argv = ["simulate-ranges", str(plan), "--out", str(log), "--odometry-sigma", "0.05"]
    assert main(argv) == 0
    assert (log / "odometry.csv").is_file()
    out = tmp_path / "smooth"
    argv = [
        "localize", "--scenario", str(log / "scenario.yaml"), "--ranges", str(log / "ranges.csv"),
        "--odometry", str(log / "odometry.csv"), "--odometry-sigma", "0.05",
        "--estimator", "smoothing", "--truth", str(log / "truth.csv"), "--out", str(out), "-q",
    ]  # fmt: skip
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["estimator"] == "smoothing" and summary["localized"] == 3 * T
    snap = tmp_path / "snap"
    snap_argv = [*argv[:5], "--truth", str(log / "truth.csv"), "--out", str(snap), "-q"]
    assert main(snap_argv) == 0
    assert summary["rmse_m"] < json.loads((snap / "summary.json").read_text())["rmse_m"]


def test_cli_names_the_bound_each_estimator_is_compared_with(tmp_path, scn, traj, capsys):
    plan = _plan_dir(tmp_path, scn, traj)
    log = tmp_path / "log"
    assert main(["simulate-ranges", str(plan), "--out", str(log), "--odometry-sigma", "0.05"]) == 0
    base = [
        "localize", "--scenario", str(log / "scenario.yaml"), "--ranges", str(log / "ranges.csv"),
        "--truth", str(log / "truth.csv"),
    ]  # fmt: skip
    odometry = ["--odometry", str(log / "odometry.csv"), "--odometry-sigma", "0.05"]
    kinds = {}
    for estimator in ("snapshot", "smoothing", "isam2"):
        extra = [] if estimator == "snapshot" else odometry
        out = tmp_path / estimator
        capsys.readouterr()
        assert main([*base, *extra, "--estimator", estimator, "--out", str(out)]) == 0
        printed = capsys.readouterr().out
        kinds[estimator] = json.loads((out / "summary.json").read_text())
        assert f"{kinds[estimator]['crlb_kind']} CRLB" in printed
    assert [kinds[e]["crlb_kind"] for e in kinds] == ["snapshot", "smoothing", "filtering"]
    assert "crlb_snapshot_rms_m" not in kinds["snapshot"]
    for e in ("smoothing", "isam2"):  # odometry information only lowers the bound
        assert kinds[e]["crlb_snapshot_rms_m"] == pytest.approx(kinds["snapshot"]["crlb_rms_m"])
        assert kinds[e]["crlb_rms_m"] < kinds["snapshot"]["crlb_rms_m"]
    assert kinds["smoothing"]["crlb_rms_m"] < kinds["isam2"]["crlb_rms_m"]
