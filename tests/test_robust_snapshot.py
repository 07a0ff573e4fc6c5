"""The robust snapshot estimator and the honesty of its statuses and covariances:
``solve_snapshot`` and ``localize_log(snapshot_method=...)``."""

from __future__ import annotations

import gtsam
import numpy as np
import pandas as pd
import pytest
from scipy.stats import chi2

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.consistency import nees, nees_summary
from lcgp_gtsam.estimation.graph import measured_pairs, pair_distances
from lcgp_gtsam.estimation.localizer import LocalizationStatus
from lcgp_gtsam.estimation.log_localization import localize_log
from lcgp_gtsam.estimation.robust_snapshot import solve_snapshot
from lcgp_gtsam.model.noise import RangeModel, RangeNoise
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.montecarlo.range_log_simulation import simulate_range_log

SIGMA = 0.25


def test_collinear_neighbours_flip_is_ambiguous_with_the_mirror_image():
    # r3 ranges to two anchors on the x axis only: (5, 4) and its mirror (5, -4) fit exactly;
    # a third anchor far off and out of r3's range holds the frame
    anchors = np.array([True, True, True, False])
    pos = np.array([[0.0, 0.0], [10.0, 0.0], [5.0, 30.0], [5.0, 4.0]])
    pairs = np.array([[0, 3], [1, 3]])
    z = pair_distances(pos, pairs)
    prediction = pos.copy()
    prediction[3] = [4.0, 3.0]
    for method in ("lm", "gnc"):
        out = solve_snapshot(anchors, pos[anchors], pairs, z, SIGMA, prediction, method=method)
        assert out.status[3] == LocalizationStatus.AMBIGUOUS
        np.testing.assert_allclose(out.estimates[3], [5.0, 4.0], atol=1e-4)
        np.testing.assert_allclose(out.alternatives[3], [5.0, -4.0], atol=1e-4)
        # the covariance covers both: the spread of the mirror image is in it
        assert out.covariances[3, 1, 1] > 4.0**2 / 2


def test_two_robot_flip_is_never_converged_at_the_mirror_image():
    # r3 and r4 range to the anchors a0, a1 on the x axis and to each other only: the pair
    # mirrored in the x axis fits every range exactly, which no single robot's mirror image
    # does (each robot's neighbours include the other, off the axis)
    anchors = np.array([True, True, True, False, False])
    pos = np.array([[0.0, 0.0], [10.0, 0.0], [5.0, 30.0], [3.0, -2.0], [7.0, -3.0]])
    pairs = np.array([[0, 3], [1, 3], [0, 4], [1, 4], [3, 4]])
    z = pair_distances(pos, pairs)
    mirror = pos * np.array([1.0, -1.0])
    prediction = pos.copy()
    prediction[3:] = mirror[3:] + 0.2  # the prediction on the wrong side
    for method in ("lm", "gnc"):
        out = solve_snapshot(anchors, pos[anchors], pairs, z, SIGMA, prediction, method=method)
        for i in (3, 4):
            assert out.status[i] == LocalizationStatus.AMBIGUOUS
            # one of the two fits is the estimate, the other its alternative
            found = {tuple(np.round(out.estimates[i], 3)), tuple(np.round(out.alternatives[i], 3))}
            assert found == {tuple(pos[i]), tuple(mirror[i])}
            err = out.estimates[i] - pos[i]
            if nees(err, out.covariances[i]) > 5.0**2:
                assert out.status[i] != LocalizationStatus.CONVERGED


def test_extra_range_settles_the_flip():
    anchors = np.array([True, True, True, False])
    pos = np.array([[0.0, 0.0], [10.0, 0.0], [5.0, 12.0], [5.0, 4.0]])
    pairs = np.array([[0, 3], [1, 3], [2, 3]])
    z = pair_distances(pos, pairs)
    out = solve_snapshot(anchors, pos[anchors], pairs, z, SIGMA, pos + 0.5, method="lm")
    assert out.status[3] == LocalizationStatus.CONVERGED
    assert np.all(np.isnan(out.alternatives[3]))
    np.testing.assert_allclose(out.estimates[3], [5.0, 4.0], atol=1e-4)


def test_inconsistent_ranges_are_not_converged():
    anchors = np.array([True, True, True, False])
    pos = np.array([[0.0, 0.0], [10.0, 0.0], [5.0, 12.0], [5.0, 4.0]])
    pairs = np.array([[0, 3], [1, 3], [2, 3]])
    z = pair_distances(pos, pairs) + np.array([0.0, 0.0, 6.0])
    plain = solve_snapshot(anchors, pos[anchors], pairs, z, SIGMA, pos, method="lm")
    assert plain.status[3] == LocalizationStatus.INCONSISTENT
    assert not plain.consistent
    # GNC rejects the outlier; with two ranges left the robot is ambiguous, not converged
    robust = solve_snapshot(anchors, pos[anchors], pairs, z, SIGMA, pos, method="gnc")
    assert robust.inliers.tolist() == [True, True, False]
    np.testing.assert_allclose(robust.estimates[3], [5.0, 4.0], atol=1e-3)
    assert robust.status[3] == LocalizationStatus.AMBIGUOUS


def test_bad_method_and_loss_are_input_errors():
    anchors = np.array([True, True, False])
    pos = np.array([[0.0, 0.0], [10.0, 0.0], [5.0, 4.0]])
    pairs = np.array([[0, 2], [1, 2]])
    with pytest.raises(InputError, match="method"):
        solve_snapshot(anchors, pos[anchors], pairs, np.ones(2), SIGMA, pos, method="ransac")
    with pytest.raises(InputError, match="loss"):
        solve_snapshot(anchors, pos[anchors], pairs, np.ones(2), SIGMA, pos, loss="l1")


# ---------------------------------------------------------------------------------------------
# consistency: the NEES of the snapshot estimator, from GTSAM's own marginals


def _marginal_nees(anchors, pos, pairs, z, est) -> np.ndarray:
    """NEES of the estimate with covariances from a graph built here and gtsam.Marginals."""
    graph = gtsam.NonlinearFactorGraph()
    model = gtsam.noiseModel.Isotropic.Sigma(1, SIGMA)
    key = [gtsam.symbol("x", i) for i in range(len(pos))]
    values = gtsam.Values()
    for i, p in enumerate(est):
        values.insert(key[i], np.asarray(p, dtype=float))
        if anchors[i]:
            fixed = gtsam.noiseModel.Isotropic.Sigma(2, 1e-6)
            graph.add(gtsam.PriorFactorPoint2(key[i], pos[i], fixed))
    for (i, j), r in zip(pairs.tolist(), z.tolist(), strict=True):
        graph.add(gtsam.RangeFactor2(key[i], key[j], r, model))
    marg = gtsam.Marginals(graph, values)
    out = []
    for i in np.flatnonzero(~anchors).tolist():
        e = est[i] - pos[i]
        out.append(float(e @ np.linalg.solve(marg.marginalCovariance(key[i]), e)))
    return np.array(out)


def test_snapshot_nees_is_the_chi_square_mean_on_a_well_conditioned_network():
    anchors = np.array([True, True, True, True, False, False, False])
    pos = np.array([[0, 0], [20, 0], [20, 20], [0, 20], [6, 7], [14, 9], [9, 14]], dtype=float)
    pairs = measured_pairs(pos, 30.0)
    true_z = pair_distances(pos, pairs)
    rng = np.random.default_rng(7)
    own, ours = [], []
    for _ in range(150):
        z = true_z + rng.normal(0.0, SIGMA, true_z.shape)
        out = solve_snapshot(anchors, pos[anchors], pairs, z, SIGMA, pos, method="lm")
        assert all(s == LocalizationStatus.CONVERGED for s in out.status)
        ours.append(_marginal_nees(anchors, pos, pairs, z, out.estimates))
        own.append(nees(out.estimates[~anchors] - pos[~anchors], out.covariances[~anchors]))
    ours_arr, own_arr = np.concatenate(ours), np.concatenate(own)
    np.testing.assert_allclose(own_arr, ours_arr, rtol=1e-4)
    # 450 chi-square(2) values: mean d = 2 within about 3.5 standard errors
    assert 0.85 <= ours_arr.mean() / 2 <= 1.15
    summary = nees_summary(ours_arr, 2)
    assert summary["over_d"] == pytest.approx(ours_arr.mean() / 2)
    lo, hi = chi2.ppf([0.025, 0.975], 2)
    assert summary["inside_95"] == pytest.approx(np.mean((ours_arr >= lo) & (ours_arr <= hi)))
    assert 0.9 <= summary["inside_95"] <= 0.99


# ---------------------------------------------------------------------------------------------
# simulated outlier logs: GNC against no kernel, and no far-off estimate reported converged

SPARSE = {
    "name": "sparse-outliers",
    "bounds": {"x": [0, 30], "y": [0, 30]},
    "sensing_radius": 16.0,
    "noise": {"sigma": SIGMA},
    "robots": [
        {"name": "a0", "start": [2, 2], "goal": [2, 2], "anchor": True},
        {"name": "a1", "start": [16, 2], "goal": [16, 2], "anchor": True},
        {"name": "a2", "start": [2, 16], "goal": [2, 16], "anchor": True},
        {"name": "a3", "start": [28, 14], "goal": [28, 14], "anchor": True},
        {"name": "r0", "start": [8, 8], "goal": [20, 10]},
        {"name": "r1", "start": [10, 14], "goal": [16, 20]},
        {"name": "r2", "start": [14, 6], "goal": [22, 18]},
    ],
}
STEPS = 12
OUTLIER_RATE = 0.05


@pytest.fixture(scope="module")
def outlier_runs():
    scn = Scenario.from_dict(SPARSE)
    s = np.linspace(0.0, 1.0, STEPS)[:, None, None]
    traj = scn.starts[None] * (1 - s) + scn.goals[None] * s
    plain_model = RangeModel(sigma=SIGMA)
    runs = []
    for seed in (1, 2, 3):
        noise = RangeNoise("gaussian", SIGMA, outlier_rate=OUTLIER_RATE)
        ranges, anchors, truth = simulate_range_log(scn, traj, seed, noise)
        out = {}
        for method in ("lm", "gnc"):
            out[method] = localize_log(
                scn,
                ranges,
                anchors,
                truth=truth,
                range_model=plain_model,
                snapshot_method=method,
            )
        runs.append(out)
    return runs


def test_gnc_beats_no_kernel_on_outlier_logs(outlier_runs):
    for out in outlier_runs:
        assert out["gnc"].summary["rmse_m"] < out["lm"].summary["rmse_m"]
    # most ranges are kept: the median error stays at the noise level
    for out in outlier_runs:
        err = out["gnc"].estimates["error"].dropna()
        assert np.median(err[out["gnc"].estimates["status"] != "anchor"]) < 4 * SIGMA


def test_far_off_estimates_are_never_converged(outlier_runs):
    for out in outlier_runs:
        for res in [out["gnc"]]:
            frame: pd.DataFrame = res.estimates
            robots = frame[frame["status"] != "anchor"]
            assert robots["nees"].notna().all()
            # NEES recomputed from the frame's own std/cov columns
            cov = np.stack(
                [
                    np.stack([robots["std_x"] ** 2, robots["cov_xy"]], axis=-1),
                    np.stack([robots["cov_xy"], robots["std_y"] ** 2], axis=-1),
                ],
                axis=-2,
            )
            err = robots[["x", "y"]].to_numpy() - robots[["true_x", "true_y"]].to_numpy()
            values = nees(err, cov)
            np.testing.assert_allclose(values, robots["nees"].to_numpy(), rtol=1e-6)
            far = values > 5.0**2
            assert not (robots["status"].to_numpy()[far] == "converged").any()
            assert res.summary["nees"]["n"] == len(robots)


def test_snapshot_method_is_checked(outlier_runs):
    scn = Scenario.from_dict(SPARSE)
    ranges = pd.DataFrame({"t": [0], "robot_a": ["a0"], "robot_b": ["r0"], "range": [8.0]})
    with pytest.raises(InputError, match="snapshot_method"):
        localize_log(scn, ranges, snapshot_method="ransac")
    with pytest.raises(InputError, match="snapshot_method"):
        localize_log(scn, ranges, estimator="smoothing", snapshot_method="gnc")


# ---------------------------------------------------------------------------------------------
# the Monte Carlo evaluation reports the NEES of its snapshot estimates


def test_evaluate_reports_the_nees_of_gtsam_marginals():
    from lcgp_gtsam.montecarlo.evaluation import evaluate

    scn = Scenario.from_dict(WELL)
    s = np.linspace(0.0, 1.0, 4)[:, None, None]
    traj = scn.starts[None] * (1 - s) + scn.goals[None] * s  # (T, n, d)
    res = evaluate(scn, traj.transpose(1, 0, 2), trials=40, seed=3)
    errors = res.errors
    anchors = scn.anchors
    for (_trial, t), rows in list(errors.groupby(["trial", "t"]))[:12]:
        pos = traj[t]
        pairs = measured_pairs(pos, scn.sensing_radius)
        est = pos.copy()
        est[~anchors] = rows[["est_x", "est_y"]].to_numpy()
        z = pair_distances(pos, pairs)  # the Jacobians at the estimate do not depend on z
        expected = _marginal_nees(anchors, pos, pairs, z, est)
        np.testing.assert_allclose(rows["nees"].to_numpy(), expected, rtol=1e-4)
    ne = res.summary["nees"]
    values = errors["nees"].to_numpy()
    assert ne["n"] == len(values)
    assert ne["over_d"] == pytest.approx(values.mean() / 2)
    per_t = errors.groupby("t")["nees"].mean().to_numpy() / 2
    np.testing.assert_allclose(res.timesteps["nees_over_d"].to_numpy(), per_t)
    assert 0.7 <= ne["over_d"] <= 1.3


WELL = {
    "name": "well-conditioned",
    "bounds": {"x": [0, 20], "y": [0, 20]},
    "sensing_radius": 40.0,
    "noise": {"sigma": SIGMA},
    "robots": [
        {"name": "a0", "start": [0, 0], "goal": [0, 0], "anchor": True},
        {"name": "a1", "start": [20, 0], "goal": [20, 0], "anchor": True},
        {"name": "a2", "start": [20, 20], "goal": [20, 20], "anchor": True},
        {"name": "a3", "start": [0, 20], "goal": [0, 20], "anchor": True},
        {"name": "r0", "start": [6, 7], "goal": [12, 7]},
        {"name": "r1", "start": [14, 9], "goal": [10, 14]},
        {"name": "r2", "start": [9, 14], "goal": [6, 10]},
    ],
}


def test_cli_robust_gnc_writes_statuses_and_nees(tmp_path, capsys):
    from lcgp_gtsam.cli.main import main

    scn = Scenario.from_dict(WELL)
    s = np.linspace(0.0, 1.0, 3)[:, None, None]
    traj = scn.starts[None] * (1 - s) + scn.goals[None] * s
    ranges, anchors, truth = simulate_range_log(scn, traj, 5)
    (tmp_path / "s.yaml").write_text(scn.to_yaml())
    for name, frame in (("r", ranges), ("a", anchors), ("t", truth)):
        frame.to_csv(tmp_path / f"{name}.csv", index=False)
    base = ["localize", "--scenario", str(tmp_path / "s.yaml"), "--ranges", str(tmp_path / "r.csv")]
    base += ["--anchors", str(tmp_path / "a.csv"), "--truth", str(tmp_path / "t.csv")]
    assert main([*base, "--robust", "gnc", "--out", str(tmp_path / "out"), "-q"]) == 0
    est = pd.read_csv(tmp_path / "out" / "estimates.csv")
    assert {"alt_x", "alt_y", "nees"} <= set(est.columns)
    assert set(est["status"]) <= {"anchor", "converged", "ambiguous"}
    assert "NEES / d" in capsys.readouterr().out
    code = main(
        [*base, "--robust", "gnc", "--estimator", "smoothing", "--out", str(tmp_path / "x")]
    )
    assert code == 2
    assert capsys.readouterr().err.strip().startswith("error: --robust:")
