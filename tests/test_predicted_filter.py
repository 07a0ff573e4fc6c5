"""The predicted filter covariance (iSAM2 with odometry) against GTSAM's batch marginals.

With every factor linearized at the true positions, the marginal covariance of the latest
positions in the batch smoother of ranges + odometry is the filter covariance: GTSAM's
``Marginals`` of the whole graph at the truth is the oracle.
"""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.predicted_covariance import (
    filter_blocks_along,
    filter_covariance_profile,
    snapshot_blocks_along,
)
from lcgp_gtsam.model.noise import RangeNoise

ANCHORS = np.array([True, True, False, False])


def tiny_team() -> np.ndarray:
    """Two fixed anchors, two non-anchors moving for 4 timesteps, (n, T, 2)."""
    t = np.arange(4.0)
    a0 = np.stack([np.zeros(4), np.zeros(4)], axis=1)
    a1 = np.stack([np.full(4, 6.0), np.zeros(4)], axis=1)
    n0 = np.stack([1.0 + t, 3.0 + 0.2 * t], axis=1)
    n1 = np.stack([5.0 - 0.5 * t, 4.0 + 0.3 * t], axis=1)
    return np.stack([a0, a1, n0, n1])


def gtsam_latest_blocks(
    traj: np.ndarray, rho: float, noise: RangeNoise, odo: float, upto: int
) -> np.ndarray:
    """Non-anchors' marginal blocks at timestep ``upto`` of the batch graph of ranges at
    timesteps 0..upto and odometry between them, linearized at the truth."""
    n = traj.shape[0]
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    key = lambda t, i: gtsam.symbol("x", t * 10 + i)  # noqa: E731
    anchor_noise = gtsam.noiseModel.Isotropic.Sigma(2, 1e-9)
    odo_noise = gtsam.noiseModel.Isotropic.Sigma(2, odo)
    for t in range(upto + 1):
        p = traj[:, t]
        for i in range(n):
            values.insert(key(t, i), p[i].copy())
            if ANCHORS[i]:
                graph.add(gtsam.PriorFactorPoint2(key(t, i), p[i].copy(), anchor_noise))
            elif t > 0:
                step = p[i] - traj[i, t - 1]
                graph.add(gtsam.BetweenFactorPoint2(key(t - 1, i), key(t, i), step, odo_noise))
        for i in range(n):
            for j in range(i + 1, n):
                length = float(np.linalg.norm(p[i] - p[j]))
                if length < rho and not (ANCHORS[i] and ANCHORS[j]):
                    sigma = float(noise.fisher_sigma(length))
                    model = gtsam.noiseModel.Isotropic.Sigma(1, sigma)
                    graph.add(gtsam.RangeFactor2(key(t, i), key(t, j), length, model))
    marginals = gtsam.Marginals(graph, values)
    return np.stack([marginals.marginalCovariance(key(upto, i)) for i in np.flatnonzero(~ANCHORS)])


@pytest.mark.parametrize("model", ["gaussian", "lognormal"])
def test_filter_blocks_are_the_gtsam_batch_marginals_at_every_timestep(model):
    noise = RangeNoise.from_dict({"model": model, "sigma": 0.25 if model == "gaussian" else 0.05})
    traj = tiny_team()
    rho, odo = 6.5, 0.1
    blocks = filter_blocks_along(traj, ANCHORS, rho, noise, odo)
    for t in range(traj.shape[1]):
        expected = gtsam_latest_blocks(traj, rho, noise, odo, t)
        np.testing.assert_allclose(blocks[2:, t], expected, rtol=1e-6, atol=1e-12)
        np.testing.assert_array_equal(blocks[:2, t], 0.0)


def test_odometry_only_shrinks_the_snapshot_bound_and_fills_singular_timesteps():
    noise = RangeNoise.from_dict({"model": "gaussian", "sigma": 0.25})
    traj = tiny_team()
    rho = 6.5
    snap = snapshot_blocks_along(traj, ANCHORS, rho, noise)
    filt = filter_blocks_along(traj, ANCHORS, rho, noise, 0.1)
    for t in range(traj.shape[1]):
        for i in (2, 3):
            gap = np.linalg.eigvalsh(snap[i, t] - filt[i, t])
            assert gap[0] >= -1e-12  # the filter's block is below the snapshot's (Loewner)
    # a timestep with no range at all: the snapshot bound is infinite, the filter's is the
    # previous one grown by the odometry variance
    fims = np.stack([np.diag([4.0, 9.0]), np.zeros((2, 2))])
    cov = filter_covariance_profile(fims, 0.01)
    np.testing.assert_allclose(cov[1], np.diag([0.25 + 0.01, 1 / 9 + 0.01]))
    assert np.all(np.isinf(filter_covariance_profile(np.zeros((2, 2, 2)), 0.01)))


def test_bad_filter_inputs_are_input_errors():
    with pytest.raises(InputError, match="odometry_sigma"):
        filter_covariance_profile(np.zeros((1, 2, 2)), 0.0)
    with pytest.raises(InputError, match="fims"):
        filter_covariance_profile(np.zeros((2, 2)), 0.01)
