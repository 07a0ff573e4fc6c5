"""The team trajectory smoother: hand-worked cases, the snapshot Localizer, ISAM2 vs batch,
determinacy against a brute-force null space, robust kernels and known biases."""

from __future__ import annotations

import numpy as np
import pytest

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation import LMSettings, LocalizationStatus, Localizer, RangeNoise, fim_numpy
from lcgp_gtsam.estimation.smoother import (
    first_determined,
    smooth_trajectory,
    trajectory_key,
)
from lcgp_gtsam.model.noise import RangeModel

CONVERGED = LocalizationStatus.CONVERGED.code
UNLOCALIZABLE = LocalizationStatus.UNLOCALIZABLE.code
TIGHT = LMSettings(max_iterations=500, relative_tolerance=1e-12, absolute_tolerance=1e-12)

# Three fixed anchors (0, 1, 2) and one moving non-anchor (3), two timesteps.
ANCHORS = np.array([True, True, True, False])
TRUTH = np.array(
    [
        [[0, 0], [10, 0], [0, 10], [3, 4]],
        [[0, 0], [10, 0], [0, 10], [4, 4.5]],
    ],
    dtype=float,
)
ALL_ANCHOR_PAIRS = [[0, 3], [1, 3], [2, 3]]


def _steps(truth, pairs_per_t, sigma=0.1, noise=None, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for t, pairs in enumerate(pairs_per_t):
        p = np.array(pairs, dtype=np.int64).reshape(-1, 2)
        z = np.linalg.norm(truth[t, p[:, 0]] - truth[t, p[:, 1]], axis=1)
        if noise is not None:
            z = z + noise * rng.standard_normal(z.shape)
        out.append((p, z, np.full(len(p), sigma)))
    return out


def _unit_rows(truth, t, pairs, sigma):
    """Range Jacobian rows (u / sigma) of the non-anchor 3 at timestep t (anchor ends)."""
    rows = []
    for i, j in pairs:
        diff = truth[t, i] - truth[t, j]
        u = diff / np.linalg.norm(diff)
        rows.append((-u if j == 3 else u) / sigma)
    return np.array(rows)


@pytest.mark.parametrize("method", ["batch", "isam2"])
def test_exact_ranges_and_odometry_give_the_truth(method):
    steps = _steps(TRUTH, [ALL_ANCHOR_PAIRS, ALL_ANCHOR_PAIRS])
    odo = TRUTH[1:] - TRUTH[:-1]
    res = smooth_trajectory(
        ANCHORS, TRUTH[:, :3], steps, TRUTH + 0.3, odometry=odo, method=method, lm=TIGHT
    )
    np.testing.assert_allclose(res.estimates, TRUTH, atol=1e-6)
    assert res.status.tolist() == [CONVERGED, CONVERGED]
    assert res.final_error < 1e-9
    assert res.determined is not None and res.determined.all()


def test_batch_marginals_are_the_inverse_of_the_hand_built_information():
    """Exact data: the MAP is the truth and its covariance is the inverse of J^T J (numpy)."""
    sigma, s_odo = 0.1, 0.05
    steps = _steps(TRUTH, [ALL_ANCHOR_PAIRS, [[0, 3], [1, 3]]], sigma=sigma)
    odo = TRUTH[1:] - TRUTH[:-1]
    res = smooth_trajectory(
        ANCHORS,
        TRUTH[:, :3],
        steps,
        TRUTH,
        odometry=odo,
        odometry_sigma=s_odo,
        lm=TIGHT,
        marginals=True,
    )
    j0 = _unit_rows(TRUTH, 0, ALL_ANCHOR_PAIRS, sigma)
    j1 = _unit_rows(TRUTH, 1, [[0, 3], [1, 3]], sigma)
    info = np.zeros((4, 4))
    info[:2, :2] = j0.T @ j0
    info[2:, 2:] = j1.T @ j1
    odo_info = np.eye(2) / s_odo**2
    info += np.block([[odo_info, -odo_info], [-odo_info, odo_info]])
    cov = np.linalg.inv(info)
    assert res.covariances is not None
    np.testing.assert_allclose(res.covariances[0, 3], cov[:2, :2], rtol=1e-6)
    np.testing.assert_allclose(res.covariances[1, 3], cov[2:, 2:], rtol=1e-6)
    assert np.isnan(res.covariances[:, :3]).all()  # anchors have none

    # ISAM2's covariance at t = 0 is the filtered one: timestep 0's information alone
    filt = smooth_trajectory(
        ANCHORS,
        TRUTH[:, :3],
        steps,
        TRUTH,
        odometry=odo,
        odometry_sigma=s_odo,
        method="isam2",
        marginals=True,
    )
    assert filt.covariances is not None
    np.testing.assert_allclose(filt.covariances[0, 3], np.linalg.inv(j0.T @ j0), rtol=1e-5)
    np.testing.assert_allclose(filt.covariances[1, 3], cov[2:, 2:], rtol=1e-5)


def _network(seed: int, n: int = 7, T: int = 6, noise: float = 0.2):
    """A random team: 3 anchors in a triangle, non-anchors wandering inside it."""
    rng = np.random.default_rng(seed)
    anchors = np.zeros(n, dtype=bool)
    anchors[:3] = True
    start = np.vstack([[[0, 0], [12, 0], [6, 10]], rng.uniform(3, 8, (n - 3, 2))])
    moves = rng.normal(0, 0.5, (T - 1, n, 2))
    moves[:, :3] = 0.0
    truth = start[None] + np.concatenate([np.zeros((1, n, 2)), np.cumsum(moves, axis=0)])
    pairs = [[i, j] for i in range(n) for j in range(i + 1, n)]
    steps = _steps(truth, [pairs] * T, sigma=noise, noise=noise, seed=seed + 1)
    return anchors, truth, steps


def test_huge_odometry_noise_gives_the_snapshot_estimates():
    anchors, truth, steps = _network(3)
    odo = truth[1:] - truth[:-1] + np.random.default_rng(9).normal(0, 0.1, truth[1:].shape)
    res = smooth_trajectory(
        anchors, truth[:, anchors], steps, truth, odometry=odo, odometry_sigma=1e4, lm=TIGHT
    )
    for t, (pairs, ranges, sigmas) in enumerate(steps):
        loc = Localizer(anchors, truth[t, anchors], pairs, sigmas, lm=TIGHT)
        snap = loc.solve(ranges, truth[t])
        np.testing.assert_allclose(res.estimates[t], snap.estimates, atol=1e-5)
    # and odometry with a realistic sigma does change them
    fused = smooth_trajectory(anchors, truth[:, anchors], steps, truth, odometry=odo, lm=TIGHT)
    assert np.max(np.abs(fused.estimates - res.estimates)) > 1e-3


def test_isam2_final_estimate_equals_batch_at_the_last_timestep():
    anchors, truth, steps = _network(5, T=8)
    odo = truth[1:] - truth[:-1] + np.random.default_rng(2).normal(0, 0.1, truth[1:].shape)
    init = truth + np.random.default_rng(4).normal(0, 0.2, truth.shape)
    batch = smooth_trajectory(anchors, truth[:, anchors], steps, init, odometry=odo, lm=TIGHT)
    isam = smooth_trajectory(anchors, truth[:, anchors], steps, init, odometry=odo, method="isam2")
    np.testing.assert_allclose(isam.estimates[-1], batch.estimates[-1], atol=1e-3)
    # earlier timesteps are filtered (no future data), so they differ from the smoothed ones
    assert np.max(np.abs(isam.estimates[0] - batch.estimates[0])) > 1e-3
    assert (isam.status == CONVERGED).all() and (batch.status == CONVERGED).all()


def test_robot_determined_only_through_odometry():
    """At t = 1 robot 3 measures one range: its snapshot FIM is singular, odometry fixes it."""
    steps = _steps(TRUTH, [ALL_ANCHOR_PAIRS, [[0, 3]]])
    fim1 = fim_numpy(TRUTH[1], ANCHORS, 5.1, RangeNoise("gaussian", 0.1))  # only pair (0, 3)
    assert np.linalg.eigvalsh(fim1)[0] < 1e-12  # singular snapshot
    odo = TRUTH[1:] - TRUTH[:-1]
    for method in ("batch", "isam2"):
        res = smooth_trajectory(
            ANCHORS, TRUTH[:, :3], steps, TRUTH + 0.2, odometry=odo, method=method, lm=TIGHT
        )
        assert res.status.tolist() == [CONVERGED, CONVERGED]
        np.testing.assert_allclose(res.estimates[1, 3], TRUTH[1, 3], atol=1e-4)
        alone = smooth_trajectory(ANCHORS, TRUTH[:, :3], steps, TRUTH + 0.2, method=method)
        assert alone.status.tolist() == [CONVERGED, UNLOCALIZABLE]
        assert np.isnan(alone.estimates[1, 3]).all()
        np.testing.assert_allclose(alone.estimates[1, :3], TRUTH[1, :3])  # anchors known


def test_future_ranges_determine_the_past_in_batch_not_in_isam2():
    steps = _steps(TRUTH, [[[0, 3]], ALL_ANCHOR_PAIRS])
    odo = TRUTH[1:] - TRUTH[:-1]
    batch = smooth_trajectory(ANCHORS, TRUTH[:, :3], steps, TRUTH + 0.2, odometry=odo, lm=TIGHT)
    assert batch.status.tolist() == [CONVERGED, CONVERGED]
    np.testing.assert_allclose(batch.estimates[:, 3], TRUTH[:, 3], atol=1e-5)
    isam = smooth_trajectory(
        ANCHORS, TRUTH[:, :3], steps, TRUTH + 0.2, odometry=odo, method="isam2"
    )
    assert isam.status.tolist() == [UNLOCALIZABLE, CONVERGED]  # filtered: t = 0 had one range
    assert np.isnan(isam.estimates[0, 3]).all()
    np.testing.assert_allclose(isam.estimates[1, 3], TRUTH[1, 3], atol=1e-6)
    # the weak prior that held x(0) while it was undetermined is gone: exact data, zero error
    assert isam.final_error < 1e-10


def _brute_force_determined(anchors, pos, steps, has_odo, upto):
    """Determinacy of every variable of timesteps 0..upto from the SVD of the full Jacobian."""
    _, n, d = pos.shape
    na = np.flatnonzero(~anchors)
    col = {(t, i): q for q, (t, i) in enumerate((t, i) for t in range(upto + 1) for i in na)}
    rows = []
    for t in range(upto + 1):
        pairs, _, sig = steps[t]
        for (i, j), s in zip(pairs.tolist(), sig.tolist(), strict=True):
            u = (pos[t, i] - pos[t, j]) / np.linalg.norm(pos[t, i] - pos[t, j]) / s
            r = np.zeros(len(col) * d)
            if (t, i) in col:
                r[col[t, i] * d : col[t, i] * d + d] += u
            if (t, j) in col:
                r[col[t, j] * d : col[t, j] * d + d] -= u
            rows.append(r)
        if t < upto:
            for i in na[has_odo[t, na]].tolist():
                for c in range(d):
                    r = np.zeros(len(col) * d)
                    r[col[t, i] * d + c], r[col[t + 1, i] * d + c] = -1.0, 1.0
                    rows.append(r)
    jac = np.array(rows).reshape(-1, len(col) * d)
    _, sv, vt = np.linalg.svd(jac)
    rank = int(np.sum(sv > 1e-9 * max(1.0, sv[0] if sv.size else 0.0)))
    null = vt[rank:].T
    out = np.ones((upto + 1, n), dtype=bool)
    for (t, i), q in col.items():
        out[t, i] = np.linalg.norm(null[q * d : q * d + d]) < 1e-6
    return out


@pytest.mark.parametrize("seed", range(6))
def test_first_determined_matches_a_brute_force_null_space(seed):
    """Sparse random ranges and odometry gaps; every prefix graph against a dense SVD."""
    rng = np.random.default_rng(100 + seed)
    n, T, d = 6, 5, 2
    anchors = np.array([True, True, False, False, False, False])
    pos = rng.uniform(0, 10, (T, n, d))
    steps = []
    for _ in range(T):
        pairs = [[i, j] for i in range(n) for j in range(i + 1, n) if rng.random() < 0.3]
        p = np.array(pairs, dtype=np.int64).reshape(-1, 2)
        steps.append((p, np.ones(len(p)), rng.uniform(0.1, 0.5, len(p))))
    has_odo = rng.random((T - 1, n)) < 0.6
    first = first_determined(anchors, pos, steps, has_odo)
    for u in range(T):
        brute = _brute_force_determined(anchors, pos, steps, has_odo, u)
        np.testing.assert_array_equal(first[: u + 1] <= u, brute, err_msg=f"prefix {u}")
    whole = first_determined(anchors, pos, steps, has_odo, causal=False)
    np.testing.assert_array_equal(whole < T, first < T)


def test_huber_kernel_resists_an_outlier_and_a_known_bias_is_removed():
    anchors, truth, steps = _network(7, T=4, noise=0.01)
    pairs, ranges, sigmas = steps[2]
    bad = ranges.copy()
    bad[int(np.flatnonzero(~anchors[pairs[:, 1]])[0])] += 5.0  # an outlier at t = 2
    steps_bad = [*steps[:2], (pairs, bad, sigmas), *steps[3:]]
    odo = truth[1:] - truth[:-1]
    args = (anchors, truth[:, anchors], steps_bad, truth)
    plain = smooth_trajectory(*args, odometry=odo, lm=TIGHT)
    huber = smooth_trajectory(*args, odometry=odo, lm=TIGHT, range_model=RangeModel(robust="huber"))
    err_plain = np.nanmax(np.abs(plain.estimates[2] - truth[2]))
    err_huber = np.nanmax(np.abs(huber.estimates[2] - truth[2]))
    assert err_huber < 0.5 * err_plain

    biased = [(p, z + 0.7, s) for p, z, s in steps]
    known = smooth_trajectory(
        anchors,
        truth[:, anchors],
        biased,
        truth,
        odometry=odo,
        lm=TIGHT,
        range_model=RangeModel(bias=0.7),
    )
    exact = smooth_trajectory(anchors, truth[:, anchors], steps, truth, odometry=odo, lm=TIGHT)
    np.testing.assert_allclose(known.estimates, exact.estimates, atol=1e-8)


def test_keys_and_bad_input():
    assert trajectory_key(2, 1, 4) != trajectory_key(1, 2, 4)
    assert trajectory_key(0, 3, 4) < trajectory_key(1, 0, 4)  # time-major key order
    steps = _steps(TRUTH, [ALL_ANCHOR_PAIRS, ALL_ANCHOR_PAIRS])
    args = (ANCHORS, TRUTH[:, :3], steps, TRUTH)
    with pytest.raises(InputError, match="method"):
        smooth_trajectory(*args, method="kalman")
    with pytest.raises(InputError, match="odometry"):
        smooth_trajectory(*args, odometry=np.zeros((2, 4, 2)))
    half = np.zeros((1, 4, 2))
    half[0, 3, 0] = np.nan
    with pytest.raises(InputError, match="partly NaN"):
        smooth_trajectory(*args, odometry=half)
    with pytest.raises(InputError, match="steps"):
        smooth_trajectory(ANCHORS, TRUTH[:, :3], steps[:1], TRUTH)
    with pytest.raises(InputError, match="anchor_positions"):
        smooth_trajectory(ANCHORS, TRUTH[:1, :3], steps, TRUTH)
    # a guess on an anchor (robot 3 at anchor 0's origin) is no data: solved, not refused
    guessed = smooth_trajectory(ANCHORS, TRUTH[:, :3], steps, np.zeros_like(TRUTH), lm=TIGHT)
    np.testing.assert_allclose(guessed.estimates[:, 3], TRUTH[:, 3], atol=1e-6)
    # where determinacy is judged is the caller's: positions there must be apart
    with pytest.raises(InputError, match="coincide"):
        smooth_trajectory(*args, determinacy_at=np.zeros_like(TRUTH))
    with pytest.raises(InputError, match="range_model"):
        smooth_trajectory(*args, range_model="huber")  # type: ignore[arg-type]


@pytest.mark.parametrize("method", ["batch", "isam2"])
def test_a_per_anchor_bias_is_estimated_over_the_whole_trajectory(method):
    anchors, truth, steps = _network(11, n=6, T=5, noise=0.01)
    biased = []
    for p, z, s in steps:
        z = z + 0.6 * ((p[:, 0] == 0) | (p[:, 1] == 0))  # every range of anchor 0 is long
        biased.append((p, z, s))
    odo = truth[1:] - truth[:-1]
    model = RangeModel(sigma=0.01, estimate_bias="per_anchor")
    res = smooth_trajectory(
        anchors,
        truth[:, anchors],
        biased,
        truth + 0.1,
        odometry=odo,
        method=method,
        range_model=model,
        lm=TIGHT,
    )
    assert res.biases is not None
    # anchor 0-1 and 0-2 ranges carry b0 + b1 and b0 + b2, so all three are estimated
    np.testing.assert_allclose(res.biases[:3], [0.6, 0.0, 0.0], atol=0.03)
    assert np.isnan(res.biases[3:]).all()  # non-anchors have none
    plain = smooth_trajectory(
        anchors, truth[:, anchors], biased, truth + 0.1, odometry=odo, method=method, lm=TIGHT
    )
    err = np.nanmax(np.abs(res.estimates - truth))
    assert err < 0.05 < np.nanmax(np.abs(plain.estimates - truth))
