"""``evaluate(estimator=...)`` and ``lcgp evaluate --estimator``: trajectory estimators with
simulated odometry, model mismatch and NLOS ranges, against the snapshot evaluation."""

from __future__ import annotations

import dataclasses
import json
import warnings

import numpy as np
import pytest
from test_evaluation import make_scenario, straight_trajectories

from lcgp_gtsam import cli, load_scenario, plan
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation import LocalizationStatus
from lcgp_gtsam.io.evaluation_dir import evaluate_into
from lcgp_gtsam.io.plan_dir import write_trajectories
from lcgp_gtsam.model.noise import RangeModel, RangeNoise
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.montecarlo import evaluate
from lcgp_gtsam.montecarlo.line_of_sight import blocked_pairs, obstacle_footprints
from lcgp_gtsam.montecarlo.odometry import simulate_odometry

UNLOCALIZABLE = LocalizationStatus.UNLOCALIZABLE.code


@pytest.fixture(scope="module")
def tiny():
    scn = make_scenario()
    return scn, straight_trajectories(scn, 5)


def test_huge_odometry_noise_reproduces_the_snapshot_trials(tiny):
    """Trial k of both estimators draws the same ranges: with useless odometry the smoothed
    estimates are the snapshot ones."""
    scn, traj = tiny
    snap = evaluate(scn, traj, trials=3, seed=7)
    smooth = evaluate(scn, traj, trials=3, seed=7, estimator="smoothing", odometry_sigma=1e5)
    np.testing.assert_allclose(smooth.raw.estimates, snap.raw.estimates, atol=1e-2)
    assert smooth.summary["estimator"] == "smoothing"
    assert smooth.summary["odometry_sigma"] == 1e5
    assert snap.summary["estimator"] == "snapshot" and snap.summary["odometry_sigma"] is None
    # with useful odometry the errors shrink
    fused = evaluate(scn, traj, trials=3, seed=7, estimator="smoothing", odometry_sigma=0.01)
    assert fused.ale < 0.8 * snap.ale


def test_odometry_localizes_a_robot_out_of_range(tiny):
    """r0 leaves everybody's range at t = 2: the snapshot cannot localize t = 2, smoothing and
    ISAM2 can (through r0's odometry), and the timestep statistics say so."""
    scn, _ = tiny
    traj = straight_trajectories(scn, 5)
    traj[:, :, :] = traj[:, :1, :]
    traj[4, 2] = [25.0, 25.0]
    snap = evaluate(scn, traj, trials=3, seed=0)
    assert (snap.raw.status[:, 2] == UNLOCALIZABLE).all()
    for estimator in ("smoothing", "isam2"):
        res = evaluate(scn, traj, trials=3, seed=0, estimator=estimator)
        assert res.availability == 1.0
        assert res.summary["unlocalizable_timesteps"] == 0
        err = res.timesteps.set_index("t")["mean_error"]
        assert err.loc[2] < 1.0  # dead reckoning over 2 steps of sigma 0.1 m
    # the LC columns stay the planner's per-timestep FIM measures
    assert not snap.timesteps.set_index("t").loc[2, "lc_ok"]


def test_a_robot_never_in_range_leaves_every_timestep_unlocalizable(tiny):
    """r0 stays out of range: no estimator localizes a timestep, even r1 gets no estimate
    there (availability means the same for every estimator)."""
    scn, _ = tiny
    traj = straight_trajectories(scn, 4)
    traj[:, :, :] = traj[:, :1, :]
    traj[3] = [25.0, 25.0]
    for estimator in ("snapshot", "smoothing", "isam2"):
        res = evaluate(scn, traj, trials=2, seed=0, estimator=estimator)
        assert (res.raw.status == UNLOCALIZABLE).all(), estimator
        assert np.isnan(res.raw.estimates).all(), estimator
        assert res.summary["unlocalizable_timesteps"] == 4
        assert res.summary["solver_failures"] == 0


def test_isam2_is_filtered_and_its_last_timestep_matches_smoothing(tiny):
    scn, traj = tiny
    smooth = evaluate(scn, traj, trials=2, seed=1, estimator="smoothing")
    isam = evaluate(scn, traj, trials=2, seed=1, estimator="isam2")
    np.testing.assert_allclose(isam.raw.estimates[:, -1], smooth.raw.estimates[:, -1], atol=5e-3)
    assert np.max(np.abs(isam.raw.estimates[:, 0] - smooth.raw.estimates[:, 0])) > 1e-3


def test_trajectory_estimators_do_not_depend_on_workers_or_chunks(tiny, tmp_path):
    scn, traj = tiny
    for estimator in ("smoothing", "isam2"):
        a = evaluate_into(tmp_path / "a", scn, traj, trials=4, seed=2, estimator=estimator)
        b = evaluate_into(
            tmp_path / "b",
            scn,
            traj,
            trials=4,
            seed=2,
            estimator=estimator,
            workers=2,
            chunk_trials=1,
        )
        for f in ("errors.csv", "timesteps.csv", "trials.csv", "summary.json"):
            assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
        assert np.array_equal(a.raw.estimates, b.raw.estimates, equal_nan=True)
        # trial k does not depend on the number of trials
        few = evaluate(scn, traj, trials=2, seed=2, estimator=estimator)
        np.testing.assert_array_equal(few.raw.estimates, a.raw.estimates[:2])


def test_settings_fingerprint_records_the_estimator(tiny):
    scn, traj = tiny
    fps = {
        evaluate(scn, traj, trials=1, **kw).summary["settings_fingerprint"]
        for kw in (
            {},
            {"estimator": "smoothing"},
            {"estimator": "smoothing", "odometry_sigma": 0.2},
            {"estimator": "isam2"},
            {"range_model": RangeModel(robust="huber")},
        )
    }
    assert len(fps) == 5
    # the matched model given explicitly is the default evaluation
    default = evaluate(scn, traj, trials=2, seed=0)
    matched = evaluate(scn, traj, trials=2, seed=0, range_model=RangeModel.matched(scn.noise))
    assert default.summary["settings_fingerprint"] == matched.summary["settings_fingerprint"]
    np.testing.assert_array_equal(default.raw.estimates, matched.raw.estimates)


def _walled(noise: RangeNoise) -> Scenario:
    """Four anchors and two non-anchors; a wall blocks the pairs across x = 3."""
    robots = [
        {"name": "a0", "start": [1, 1], "goal": [1, 2], "anchor": True},
        {"name": "a1", "start": [5, 1], "goal": [5, 2], "anchor": True},
        {"name": "a2", "start": [1, 5], "goal": [1, 6], "anchor": True},
        {"name": "a3", "start": [5, 5], "goal": [5, 6], "anchor": True},
        {"name": "r0", "start": [2, 3], "goal": [2, 4]},
        {"name": "r1", "start": [4, 3], "goal": [4, 4]},
    ]
    wall = [[2.9, 2.5], [3.1, 2.5], [3.1, 4.5], [2.9, 4.5]]
    scn = Scenario.from_dict(
        {
            "name": "walled",
            "bounds": {"x": [0, 10], "y": [0, 10]},
            "robots": robots,
            "obstacles": [{"polygon": {"points": wall}}],
            "sensing_radius": 8.0,
        }
    )
    return dataclasses.replace(scn, noise=noise)


def test_nlos_mask_from_the_obstacles():
    scn = _walled(RangeNoise())
    obstacles = obstacle_footprints(scn)
    pos = scn.starts
    pairs = np.array([[4, 5], [0, 4], [1, 4], [0, 1], [2, 3]])
    # r0 (2, 3) - r1 (4, 3) crosses the wall; a1 (5, 1) - r0 (2, 3) crosses x = 3 at y = 2.33,
    # below the wall; the others stay on one side
    np.testing.assert_array_equal(
        blocked_pairs(obstacles, pos, pairs), [True, False, False, False, False]
    )


def test_nlos_and_outliers_simulated_robust_kernel_estimated():
    base = make_scenario(extra=2)
    traj = straight_trajectories(base, 5)
    noisy = dataclasses.replace(base, noise=RangeNoise(sigma=0.1, outlier_rate=0.2))
    plain = evaluate(noisy, traj, trials=4, seed=0, estimator="smoothing")
    # the matched model (sigma 0.1) plus a Huber kernel: only the kernel differs
    model = dataclasses.replace(RangeModel.matched(noisy.noise), robust="huber")
    huber = evaluate(noisy, traj, trials=4, seed=0, estimator="smoothing", range_model=model)
    assert huber.ale < 0.8 * plain.ale
    assert huber.summary["range_model"]["robust"] == "huber"
    assert plain.summary["range_model"]["robust"] == "none"
    # NLOS: the simulated ranges of blocked pairs get the NLOS bias
    ideal = _walled(RangeNoise(sigma=0.05))
    nlos = _walled(RangeNoise(sigma=0.05, nlos_bias=2.0))
    still = np.repeat(ideal.starts[:, None, :], 3, axis=1)
    a = evaluate(ideal, still, trials=2, seed=0)
    b = evaluate(nlos, still, trials=2, seed=0)
    assert b.ale > a.ale + 0.05  # the biased r0-r1 ranges pull the two apart


def test_simulated_odometry_is_displacement_plus_noise():
    pos = np.cumsum(np.ones((4, 3, 2)), axis=0)
    anchors = np.array([True, False, False])
    odo = simulate_odometry(pos, anchors, 0.1, np.random.default_rng(0))
    noise = np.random.default_rng(0).standard_normal((3, 2, 2)) * 0.1
    np.testing.assert_allclose(odo[:, 1:], 1.0 + noise)
    assert np.isnan(odo[:, 0]).all()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"estimator": "kalman"}, "estimator"),
        ({"estimator": "smoothing", "paper_metrics": True}, "paper"),
        ({"estimator": "smoothing", "odometry_sigma": 0.0}, "odometry_sigma"),
        ({"estimator": "smoothing", "odometry_sigma": "big"}, "odometry_sigma"),
        ({"range_model": "huber"}, "range_model"),
    ],
)
def test_bad_estimator_arguments(tiny, kwargs, match):
    scn, traj = tiny
    with pytest.raises(InputError, match=match):
        evaluate(scn, traj, trials=1, **kwargs)


def test_batched_solver_falls_back_to_gtsam_for_trajectory_estimators(tiny):
    scn, traj = tiny
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = evaluate(scn, traj, trials=2, seed=0, estimator="smoothing", solver="batched")
    assert any("GTSAM" in str(w.message) for w in caught)
    ref = evaluate(scn, traj, trials=2, seed=0, estimator="smoothing")
    np.testing.assert_array_equal(res.raw.estimates, ref.raw.estimates)
    assert res.summary["solver_used"] == "gtsam"


def test_paper_case1_smoothing_beats_snapshot_quickly():
    scenario = load_scenario("case1")
    result = plan(scenario, planner="lcgp")
    snap = evaluate(scenario, result.trajectories, trials=2, seed=0)
    for estimator in ("smoothing", "isam2"):
        res = evaluate(scenario, result.trajectories, trials=2, seed=0, estimator=estimator)
        assert res.availability == 1.0
        assert res.ale < snap.ale


def test_cli_estimator_options(tiny, tmp_path, capsys):
    scn, traj = tiny
    d = tmp_path / "plan"
    d.mkdir()
    (d / "scenario.yaml").write_text(scn.to_yaml())
    write_trajectories(d / "trajectories.csv", scn.robot_names, traj)
    (d / "plan.json").write_text(json.dumps({"planner": "hand", "success": True}))
    argv = ["evaluate", str(d), "--trials", "2", "--quiet", "--estimator", "isam2"]
    code = cli.main([*argv, "--odometry-sigma", "0.2"])
    out = capsys.readouterr()
    assert code == 0, out.err
    assert "estimator  isam2" in out.out
    summary = json.loads((d / "evaluation" / "summary.json").read_text())
    assert summary["estimator"] == "isam2" and summary["odometry_sigma"] == 0.2
    for bad, expect in (
        (["--estimator", "kalman"], "error: --estimator: must be one of"),
        (["--estimator", "smoothing", "--odometry-sigma", "-1"], "error: --odometry-sigma:"),
        (["--estimator", "smoothing", "--odometry-sigma", "x"], "error: --odometry-sigma:"),
    ):
        code = cli.main(["evaluate", str(d), "--trials", "1", "--quiet", *bad])
        err = capsys.readouterr().err.strip()
        assert code == 2 and err.startswith(expect) and "\n" not in err, err


@pytest.mark.parametrize("estimator", ["smoothing", "isam2"])
def test_trajectory_estimators_report_the_nees_of_their_marginals(tiny, estimator):
    """With useless odometry the smoother's marginals are the snapshot ones, so the NEES the
    trajectory estimators report (from their own marginals) is the snapshot NEES (the inverse
    range information at the estimate), estimate by estimate."""
    scn, traj = tiny
    snap = evaluate(scn, traj, trials=3, seed=7)
    smooth = evaluate(scn, traj, trials=3, seed=7, estimator=estimator, odometry_sigma=1e5)
    ours = smooth.errors["nees"].to_numpy()
    ref = snap.errors["nees"].to_numpy()
    assert np.isfinite(ours).all() and np.isfinite(ref).all()
    # (ISAM2 stops relinearizing a little before the batch optimum)
    np.testing.assert_allclose(ours, ref, rtol=6e-2, atol=1e-3)
    assert smooth.summary["nees"]["n"] == ours.size
    assert np.isfinite(smooth.timesteps["nees_over_d"]).all()
    # real odometry shrinks the covariances: the NEES is still that of the estimate's errors
    fused = evaluate(scn, traj, trials=3, seed=7, estimator=estimator, odometry_sigma=0.01)
    assert fused.summary["nees"]["n"] == ours.size
