"""The Cramer-Rao bound of the trajectory problem (ranges of every timestep plus odometry):
GTSAM's Hessian and marginals of the smoother's graph as the oracle, the two odometry limits,
and ``localize_log``'s smoothing summary against it."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.fim import fim_gtsam
from lcgp_gtsam.estimation.log_localization import localize_log
from lcgp_gtsam.estimation.smoother import smooth_trajectory, trajectory_key
from lcgp_gtsam.estimation.trajectory_crlb import (
    odometry_weights,
    range_fims,
    trajectory_crlb,
    trajectory_information,
)
from lcgp_gtsam.model.noise import RangeNoise
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.montecarlo.range_log_simulation import simulate_odometry_log, simulate_range_log

SIGMA = 0.3
RADIUS = 9.0
NOISE = RangeNoise("gaussian", SIGMA)


def _network(seed: int, T: int = 7, n: int = 7, d: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """(T, n, d) random walks in a 12 m box; the first d + 1 robots are static anchors (seeded)."""
    rng = np.random.default_rng(seed)
    start = rng.uniform(0.0, 12.0, (n, d))
    walk = np.cumsum(rng.normal(0.0, 0.6, (T, n, d)), axis=0)
    anchors = np.zeros(n, dtype=bool)
    anchors[: d + 1] = True
    walk[:, anchors] = 0.0
    return start[None] + walk, anchors


def _pairs(pos: np.ndarray, anchors: np.ndarray) -> np.ndarray:
    """Every pair closer than RADIUS that involves a non-anchor (the FIM's measured pairs)."""
    n = pos.shape[0]
    i, j = np.triu_indices(n, k=1)
    near = np.linalg.norm(pos[i] - pos[j], axis=1) < RADIUS
    keep = near & ~(anchors[i] & anchors[j])
    return np.stack([i[keep], j[keep]], axis=1).astype(np.int64)


def _gtsam_hessian(
    pos: np.ndarray, anchors: np.ndarray, odo_sigma: np.ndarray, has: np.ndarray
) -> np.ndarray:
    """Dense Hessian of the smoother's graph (range, anchor prior and odometry factors) at the
    true positions with exact ranges, non-anchor rows and columns only (time-major)."""
    T, n, d = pos.shape
    rng_f = gtsam.RangeFactor2 if d == 2 else gtsam.RangeFactor3
    prior = gtsam.PriorFactorPoint2 if d == 2 else gtsam.PriorFactorPoint3
    between = gtsam.BetweenFactorPoint2 if d == 2 else gtsam.BetweenFactorPoint3
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    rn = gtsam.noiseModel.Isotropic.Sigma(1, SIGMA)
    for t in range(T):
        for i in range(n):
            values.insert(trajectory_key(t, i, n), pos[t, i])
            if anchors[i]:
                an = gtsam.noiseModel.Isotropic.Sigma(d, 1e-6)
                graph.add(prior(trajectory_key(t, i, n), pos[t, i], an))
            elif t and has[t - 1, i]:
                on = gtsam.noiseModel.Isotropic.Sigma(d, float(odo_sigma[t - 1, i]))
                k0, k1 = trajectory_key(t - 1, i, n), trajectory_key(t, i, n)
                graph.add(between(k0, k1, pos[t, i] - pos[t - 1, i], on))
        for i, j in _pairs(pos[t], anchors).tolist():
            z = float(np.linalg.norm(pos[t, i] - pos[t, j]))
            graph.add(rng_f(trajectory_key(t, i, n), trajectory_key(t, j, n), z, rn))
    ordering = gtsam.Ordering()
    for t in range(T):
        for i in range(n):
            ordering.push_back(trajectory_key(t, i, n))
    hessian, _ = graph.linearize(values).hessian(ordering)
    na = np.flatnonzero(~anchors).tolist()
    keep = [(t * n + i) * d + a for t in range(T) for i in na for a in range(d)]
    return np.asarray(hessian[np.ix_(keep, keep)])


def _blocks_of(cov: np.ndarray, anchors: np.ndarray, T: int, d: int) -> np.ndarray:
    """(T, n, d, d) diagonal blocks of a dense time-major covariance (NaN for anchors)."""
    n = anchors.shape[0]
    na = np.flatnonzero(~anchors)
    out = np.full((T, n, d, d), np.nan)
    for t in range(T):
        for q, i in enumerate(na.tolist()):
            s = (t * na.size + q) * d
            out[t, i] = cov[s : s + d, s : s + d]
    return out


@pytest.mark.parametrize(("seed", "d"), [(1, 2), (2, 2), (8, 3)])
def test_information_and_bound_equal_gtsam_hessian(seed, d):
    pos, anc = _network(seed, n=7 if d == 2 else 8, d=d)
    T, n, _ = pos.shape
    rng = np.random.default_rng(seed + 10)
    sig = rng.uniform(0.05, 0.5, (T - 1, n))
    has = rng.random((T - 1, n)) > 0.15  # some steps without odometry
    hessian = _gtsam_hessian(pos, anc, sig, has)
    assert np.linalg.eigvalsh(hessian)[0] > 1e-3  # a determined trajectory: inv is the oracle
    info = trajectory_information(
        range_fims(pos, anc, RADIUS, NOISE), odometry_weights(anc, T, sig, has), d
    )
    np.testing.assert_allclose(info.toarray(), hessian, rtol=0, atol=1e-9 * np.abs(hessian).max())
    bound = trajectory_crlb(pos, anc, RADIUS, NOISE, odometry_sigma=sig, has_odometry=has)
    want = _blocks_of(np.linalg.inv(hessian), anc, T, d)
    np.testing.assert_allclose(bound.covariances[:, ~anc], want[:, ~anc], rtol=1e-8)
    assert np.isnan(bound.covariances[:, anc]).all()
    trace = np.trace(want[:, ~anc], axis1=2, axis2=3)
    np.testing.assert_allclose(bound.trace, trace.sum(axis=1), rtol=1e-8)
    np.testing.assert_allclose(bound.per_robot[:, ~anc], np.sqrt(trace), rtol=1e-8)
    m = int((~anc).sum())
    assert bound.rms() == pytest.approx(np.sqrt(trace.sum(axis=1).mean() / m), rel=1e-8)


def test_bound_equals_the_smoothers_marginals_at_the_truth():
    """The batch smoother run on exact ranges from the truth stays there; its gtsam.Marginals
    are the smoothing bound, and ISAM2's marginals right after timestep t the filtering one."""
    pos, anc = _network(3, T=6)
    T = pos.shape[0]
    steps = []
    for t in range(T):
        p = _pairs(pos[t], anc)
        z = np.linalg.norm(pos[t, p[:, 0]] - pos[t, p[:, 1]], axis=1)
        steps.append((p, z, np.full(z.shape, SIGMA)))
    odo = np.diff(pos, axis=0)
    for method, kind in (("batch", "smoothing"), ("isam2", "filtering")):
        est = smooth_trajectory(
            anc, pos[:, anc], steps, pos, odometry=odo, odometry_sigma=0.1,
            method=method, marginals=True,
        )  # fmt: skip
        assert est.covariances is not None
        bound = trajectory_crlb(pos, anc, RADIUS, NOISE, odometry_sigma=0.1, kind=kind)
        np.testing.assert_allclose(est.covariances[:, ~anc], bound.covariances[:, ~anc], rtol=1e-8)


def test_filtering_bound_is_the_inverse_of_the_information_up_to_t():
    pos, anc = _network(4, T=6)
    T, n, d = pos.shape
    sig = np.full((T - 1, n), 0.2)
    has = np.ones((T - 1, n), dtype=bool)
    bound = trajectory_crlb(pos, anc, RADIUS, NOISE, odometry_sigma=0.2, kind="filtering")
    m = int((~anc).sum())
    for t in range(T):
        hessian = _gtsam_hessian(pos[: t + 1], anc, sig[:t], has[:t])
        last = np.linalg.inv(hessian)[-m * d :, -m * d :]
        for q, i in enumerate(np.flatnonzero(~anc).tolist()):
            block = last[q * d : (q + 1) * d, q * d : (q + 1) * d]
            np.testing.assert_allclose(bound.covariances[t, i], block, rtol=1e-8)
    smooth = trajectory_crlb(pos, anc, RADIUS, NOISE, odometry_sigma=0.2)
    np.testing.assert_allclose(smooth.trace[-1], bound.trace[-1], rtol=1e-10)  # same data at T-1
    assert np.all(smooth.trace[:-1] < bound.trace[:-1])


def test_huge_odometry_sigma_gives_the_snapshot_crlb():
    pos, anc = _network(5)
    T = pos.shape[0]
    assert trajectory_crlb(pos, anc, RADIUS, NOISE).singular_timesteps == 0
    loose = trajectory_crlb(pos, anc, RADIUS, NOISE, odometry_sigma=1e5)
    none = trajectory_crlb(pos, anc, RADIUS, NOISE)
    for t in range(T):
        inv = np.linalg.inv(fim_gtsam(pos[t], anc, RADIUS, NOISE))
        want = _blocks_of(inv, anc, 1, 2)[0]
        np.testing.assert_allclose(none.covariances[t, ~anc], want[~anc], rtol=1e-9)
        np.testing.assert_allclose(loose.covariances[t, ~anc], want[~anc], rtol=1e-6)


def test_tiny_odometry_sigma_gives_the_bound_of_the_summed_information():
    """Rigid odometry makes a robot's positions one unknown plus known displacements: every
    timestep's bound is that of the time-summed FIM (each F_t at that timestep's geometry)."""
    pos, anc = _network(6)
    T = pos.shape[0]
    total = sum(fim_gtsam(pos[t], anc, RADIUS, NOISE) for t in range(T))
    want = _blocks_of(np.linalg.inv(total), anc, 1, 2)[0]
    tight = trajectory_crlb(pos, anc, RADIUS, NOISE, odometry_sigma=1e-4)
    for t in range(T):
        np.testing.assert_allclose(tight.covariances[t, ~anc], want[~anc], rtol=1e-4)


def test_a_robot_out_of_range_is_bounded_through_its_odometry_only():
    pos, anc = _network(7, T=5)
    far = pos.copy()
    far[2, 5] = [500.0, 500.0]  # robot 5 measures nothing at timestep 2
    snap = trajectory_crlb(far, anc, RADIUS, NOISE)
    assert np.isinf(snap.per_robot[2, 5]) and np.isinf(snap.trace[2])
    assert np.isfinite(snap.per_robot[2, [3, 4, 6]]).all()  # the others keep their bound
    assert snap.singular_timesteps == 1
    has = np.ones((4, 7), dtype=bool)
    linked = trajectory_crlb(far, anc, RADIUS, NOISE, odometry_sigma=0.1, has_odometry=has)
    assert np.isfinite(linked.trace).all()
    # its bound at t=2 is at least that of its neighbours' bounds plus one odometry step
    assert linked.per_robot[2, 5] ** 2 > 2 * 0.1**2
    has[1:3, 5] = False  # no odometry into or out of timestep 2
    cut = trajectory_crlb(far, anc, RADIUS, NOISE, odometry_sigma=0.1, has_odometry=has)
    assert np.isinf(cut.per_robot[2, 5]) and np.isfinite(cut.per_robot[[0, 1, 3, 4], 5]).all()


def test_coincident_robots_give_no_range_information_at_that_timestep():
    pos, anc = _network(7, T=5)
    pos[2, 4] = pos[2, 3]
    snap = trajectory_crlb(pos, anc, RADIUS, NOISE)
    assert np.isinf(snap.trace[2]) and np.isfinite(np.delete(snap.trace, 2)).all()
    linked = trajectory_crlb(pos, anc, RADIUS, NOISE, odometry_sigma=0.1)
    assert np.isfinite(linked.trace).all()


def test_bad_inputs():
    pos, anc = _network(0, T=3)
    with pytest.raises(InputError, match="odometry_sigma"):
        trajectory_crlb(pos, anc, RADIUS, NOISE, odometry_sigma=-1.0)
    with pytest.raises(InputError, match="odometry_sigma"):
        trajectory_crlb(pos, anc, RADIUS, NOISE, odometry_sigma=np.ones((3, 7)))
    with pytest.raises(InputError, match="kind"):
        trajectory_crlb(pos, anc, RADIUS, NOISE, kind="snapshot")
    with pytest.raises(InputError, match="positions"):
        trajectory_crlb(pos[0], anc, RADIUS, NOISE)
    with pytest.raises(InputError, match="dimension"):
        trajectory_crlb(np.zeros((3, 7, 4)), anc, RADIUS, NOISE)


# ---------------------------------------------------------------------------------------------
# localize_log compares the smoothers with this bound

SCENARIO = {
    "name": "crlb-log",
    "bounds": {"x": [0, 20], "y": [0, 20]},
    "sensing_radius": 30.0,
    "noise": {"sigma": 0.25},
    "robots": [
        {"name": "a0", "start": [1, 1], "goal": [1, 1], "anchor": True},
        {"name": "a1", "start": [19, 1], "goal": [19, 1], "anchor": True},
        {"name": "a2", "start": [19, 19], "goal": [19, 19], "anchor": True},
        {"name": "r0", "start": [5, 5], "goal": [15, 5]},
        {"name": "r1", "start": [5, 15], "goal": [15, 15]},
        {"name": "r2", "start": [10, 8], "goal": [10, 12]},
    ],
}
STEPS = 15
ODO_SIGMA = 0.05
NOISE_LOG = RangeNoise("gaussian", 0.25)


def _efficient_band(scn: Scenario, traj: np.ndarray) -> tuple[float, float]:
    """The 0.1 % and 99.9 % quantiles of RMSE / CRLB for an efficient smoother, whose whole
    trajectory error is drawn from N(0, J^-1), J the trajectory information (4000 draws)."""
    T, _, d = traj.shape
    anc = scn.anchors
    fims = range_fims(traj, anc, scn.sensing_radius, NOISE_LOG)
    info = trajectory_information(fims, odometry_weights(anc, T, ODO_SIGMA), d).toarray()
    bound = trajectory_crlb(traj, anc, scn.sensing_radius, NOISE_LOG, odometry_sigma=ODO_SIGMA)
    rng = np.random.default_rng(99)
    chol = np.linalg.cholesky(np.linalg.inv(info))
    err = (chol @ rng.standard_normal((info.shape[0], 4000))).T.reshape(4000, T, -1, d)
    ratio = np.sqrt((err**2).sum(axis=-1).mean(axis=(1, 2))) / bound.rms()
    low, high = np.quantile(ratio, [0.001, 0.999])
    return float(low), float(high)


def test_localize_log_compares_the_smoothers_with_the_trajectory_bound():
    scn = Scenario.from_dict(SCENARIO)
    s = np.linspace(0.0, 1.0, STEPS)[:, None, None]
    traj = scn.starts[None] * (1 - s) + scn.goals[None] * s
    low, high = _efficient_band(scn, traj)
    bound = trajectory_crlb(traj, scn.anchors, 30.0, NOISE_LOG, odometry_sigma=ODO_SIGMA)
    filt = trajectory_crlb(
        traj, scn.anchors, 30.0, NOISE_LOG, odometry_sigma=ODO_SIGMA, kind="filtering"
    )
    ratios = []
    for seed in range(4):
        ranges, anchors, truth = simulate_range_log(scn, traj, seed)
        odometry = simulate_odometry_log(scn, traj, seed, ODO_SIGMA)
        res = localize_log(
            scn, ranges, anchors, estimator="smoothing", odometry=odometry,
            odometry_sigma=ODO_SIGMA, truth=truth, marginals=False,
        )  # fmt: skip
        s_ = res.summary
        assert s_["crlb_kind"] == "smoothing"
        assert s_["crlb_rms_m"] == pytest.approx(bound.rms(), rel=1e-9)
        assert s_["crlb_snapshot_rms_m"] > 1.5 * s_["crlb_rms_m"]  # odometry adds information
        assert s_["rmse_over_crlb"] == pytest.approx(s_["rmse_m"] / bound.rms(), rel=1e-9)
        crlb_col = res.estimates.set_index(["robot", "t"])["crlb"]
        assert crlb_col[("r1", 7)] == pytest.approx(bound.per_robot[7, 4], rel=1e-9)
        ratios.append(s_["rmse_over_crlb"])
        if seed == 0:
            online = localize_log(
                scn, ranges, anchors, estimator="isam2", odometry=odometry,
                odometry_sigma=ODO_SIGMA, truth=truth, marginals=False,
            )  # fmt: skip
            assert online.summary["crlb_kind"] == "filtering"
            assert online.summary["crlb_rms_m"] == pytest.approx(filt.rms(), rel=1e-9)
    # The MAP smoother is efficient here (small noise against the geometry): each seed's ratio
    # lies in the band of an estimator whose error is the CRLB Gaussian, widened by 10 % for
    # the nonlinearity.
    assert all(0.9 * low < r < 1.1 * high for r in ratios), (ratios, low, high)
