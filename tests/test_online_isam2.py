"""The closed-loop iSAM2 estimator against a batch GTSAM solve of the same factors, and its
window against the full history."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from lcgp_gtsam import execute
from lcgp_gtsam.execution.online_isam2 import OnlineISAM2
from tests.test_execute import safe_plan, tiny_scenario

ANCHORS = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
RANGE_SIGMA, ODOMETRY_SIGMA = 0.1, 0.05


def _run(steps: int, seed: int):
    """A team of three anchors and two robots moving 0.4 m per step on a circle: the true
    positions (steps, 5, 2), the measured pairs and ranges per step, the odometry."""
    rng = np.random.default_rng(seed)
    angle = np.arange(steps) * 0.1
    truth = np.zeros((steps, 5, 2))
    truth[:, :3] = ANCHORS
    truth[:, 3] = np.stack([5 + 4 * np.cos(angle), 5 + 4 * np.sin(angle)], axis=1)
    truth[:, 4] = np.stack([5 - 3 * np.cos(angle), 5 + 3 * np.sin(angle)], axis=1)
    pairs = np.array([(i, j) for i in range(5) for j in range(i + 1, 5) if j >= 3])
    ranges = [
        np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)
        + rng.standard_normal(len(pairs)) * RANGE_SIGMA
        for x in truth
    ]
    odometry = [np.full((5, 2), np.nan)]
    for t in range(1, steps):
        odo = truth[t] - truth[t - 1] + rng.standard_normal((5, 2)) * ODOMETRY_SIGMA
        odometry.append(odo)
    return truth, pairs, ranges, odometry


def _filtered(window: int | None, steps: int, seed: int) -> np.ndarray:
    """The estimator's filtered estimates (steps, 5, 2), started at the dead-reckoned
    prediction like a closed-loop run."""
    truth, pairs, ranges, odometry = _run(steps, seed)
    anchors = np.array([True, True, True, False, False])
    est = OnlineISAM2(anchors, 2, ODOMETRY_SIGMA, None, window=window)
    sigmas = np.full(len(pairs), RANGE_SIGMA)
    out = []
    prediction = truth[0].copy()
    for t in range(steps):
        if t:
            prediction = out[-1] + np.nan_to_num(odometry[t])
        x = est.update(t, truth[t], pairs, ranges[t], sigmas, prediction, odometry[t])
        assert x is not None
        out.append(x)
    return np.stack(out)


def _batch_last(steps: int, seed: int) -> np.ndarray:
    """The batch MAP of every factor up to the last step (GTSAM's LM from the truth): the
    positions at the last step."""
    truth, pairs, ranges, odometry = _run(steps, seed)
    X = lambda t, i: gtsam.symbol("q", t * 5 + i)  # noqa: E731
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    rn = gtsam.noiseModel.Isotropic.Sigma(1, RANGE_SIGMA)
    on = gtsam.noiseModel.Isotropic.Sigma(2, ODOMETRY_SIGMA)
    tight = gtsam.noiseModel.Isotropic.Sigma(2, 1e-6)
    for t in range(steps):
        for i in range(5):
            values.insert(X(t, i), truth[t, i])
        for i in range(3):
            graph.add(gtsam.PriorFactorPoint2(X(t, i), truth[t, i], tight))
        for (i, j), z in zip(pairs.tolist(), ranges[t].tolist(), strict=True):
            graph.add(gtsam.RangeFactor2(X(t, i), X(t, j), z, rn))
        for i in (3, 4):
            if t == 0:
                weak = gtsam.noiseModel.Isotropic.Sigma(2, 10.0)
                graph.add(gtsam.PriorFactorPoint2(X(0, i), truth[0, i], weak))
            else:
                graph.add(gtsam.BetweenFactorPoint2(X(t - 1, i), X(t, i), odometry[t][i], on))
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(1e-12)
    params.setAbsoluteErrorTol(1e-12)
    result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
    return np.array([result.atPoint2(X(steps - 1, i)) for i in range(5)])


@pytest.mark.parametrize("steps", [6, 25])
def test_full_history_filtered_estimate_is_the_batch_map(steps):
    filtered = _filtered(None, steps, seed=5)
    np.testing.assert_allclose(filtered[-1], _batch_last(steps, seed=5), atol=1e-3)


def test_window_filtered_estimates_stay_within_a_millimetre_of_the_full_history():
    steps = 40
    full = _filtered(None, steps, seed=8)
    windowed = _filtered(5, steps, seed=8)
    truth = _run(steps, seed=8)[0]
    err = np.abs(full[:, 3:] - truth[:, 3:]).mean()
    assert err > 0.01  # the estimates are noisy ...
    assert np.abs(windowed - full).max() < 1e-3  # ... the window changes them far less
    np.testing.assert_allclose(windowed[:5], full[:5], atol=1e-9)  # no marginalization yet
    np.testing.assert_allclose(windowed[-1], _batch_last(steps, seed=8), atol=1e-3)


def test_execute_records_the_window_and_full_history_is_selectable():
    sc = tiny_scenario(sigma=0.1)
    plan = safe_plan()
    kept = execute(sc, plan, runs=2, seed=3, estimator="isam2", isam2_window=2)
    full = execute(sc, plan, runs=2, seed=3, estimator="isam2", isam2_window=None)
    assert kept.summary["settings"]["isam2_window"] == 2
    assert full.summary["settings"]["isam2_window"] is None
    for a, b in zip(kept.records, full.records, strict=True):
        np.testing.assert_allclose(a.true[:3], b.true[:3], atol=1e-12)  # same draws, same start
        assert np.abs(a.belief - b.belief).max() < 0.05
    snapshot = execute(sc, plan, runs=1)
    assert snapshot.summary["settings"]["isam2_window"] is None
