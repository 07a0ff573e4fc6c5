"""FIM tests: hand-worked networks, GTSAM == numpy == batch on random networks, properties."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation import (
    RangeNoise,
    a_optimality,
    build_range_graph,
    crlb,
    e_optimality,
    fim_batch,
    fim_gtsam,
    fim_numpy,
    fim_profile,
    measured_pairs,
    robot_key,
    robot_of_key,
)
from lcgp_gtsam.estimation import fim as fim_module

SIGMA = 0.5  # w = 1 / sigma^2 = 4 for Gaussian ranges


def _both(positions, anchors, radius, noise):
    """FIM by definition (GTSAM) and by numpy assembly, asserted equal."""
    fg = fim_gtsam(positions, anchors, radius, noise)
    fn = fim_numpy(positions, anchors, radius, noise)
    np.testing.assert_allclose(fg, fn, rtol=1e-12, atol=1e-12)
    return fg


# ----------------------------------------------------------------------------- hand-worked
def test_one_nonanchor_three_anchors_2d_gaussian():
    # Non-anchor at the origin; anchors at distances 3, 4, 5 (a 3-4-5 right triangle).
    # u = (x - x_j) / L: (-1, 0), (0, -1), (-0.6, -0.8); w = 1 / 0.5^2 = 4.
    # F = 4 ([[1, 0], [0, 0]] + [[0, 0], [0, 1]] + [[0.36, 0.48], [0.48, 0.64]])
    #   = 4 [[1.36, 0.48], [0.48, 1.64]] = [[5.44, 1.92], [1.92, 6.56]].
    pos = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 4.0], [3.0, 4.0]])
    anchors = np.array([False, True, True, True])
    f = _both(pos, anchors, 6.0, RangeNoise("gaussian", SIGMA))
    np.testing.assert_allclose(f, [[5.44, 1.92], [1.92, 6.56]], rtol=1e-12)


def test_one_nonanchor_three_anchors_2d_lognormal():
    # Same network, w = 1 / (sigma^2 L^2) = 4 / L^2: 4/9, 4/16 = 0.25, 4/25 = 0.16.
    # F = 4/9 [[1, 0], [0, 0]] + 0.25 [[0, 0], [0, 1]] + 0.16 [[0.36, 0.48], [0.48, 0.64]]
    #   = [[4/9 + 0.0576, 0.0768], [0.0768, 0.25 + 0.1024]].
    pos = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 4.0], [3.0, 4.0]])
    anchors = np.array([False, True, True, True])
    f = _both(pos, anchors, 6.0, RangeNoise("lognormal", SIGMA))
    np.testing.assert_allclose(f, [[4 / 9 + 0.0576, 0.0768], [0.0768, 0.3524]], rtol=1e-12)


@pytest.mark.parametrize("model", ["gaussian", "lognormal"])
def test_one_nonanchor_three_anchors_3d(model):
    # Non-anchor at the origin, anchors at (3,0,0), (0,4,0), (2,2,1) (distances 3, 4, 3).
    # u: (-1,0,0), (0,-1,0), (-2,-2,-1)/3 -> u u^T = [[4,4,2],[4,4,2],[2,2,1]] / 9.
    # Gaussian: w = 4 for all.  Log-normal: w = 4/9, 4/16, 4/9.
    pos = np.array([[0.0, 0, 0], [3.0, 0, 0], [0.0, 4, 0], [2.0, 2, 1]])
    anchors = np.array([False, True, True, True])
    w1, w2, w3 = (4.0, 4.0, 4.0) if model == "gaussian" else (4 / 9, 0.25, 4 / 9)
    expected = (
        w1 * np.diag([1.0, 0, 0])
        + w2 * np.diag([0.0, 1, 0])
        + w3 * np.array([[4, 4, 2], [4, 4, 2], [2, 2, 1]]) / 9
    )
    f = _both(pos, anchors, 7.0, RangeNoise(model, SIGMA))
    np.testing.assert_allclose(f, expected, rtol=1e-12)


@pytest.mark.parametrize("model", ["gaussian", "lognormal"])
def test_two_nonanchor_chain_2d(model):
    # Chain A - x1 - x2 - B, plus anchor C on x2; every measured range is 5 (radius 5.5):
    #   A=(0,0), x1=(4,3), x2=(7,-1), B=(7,-6), C=(12,-1); other pairs are >= 7 apart.
    # u_A1 = (x1-A)/5 = (0.8, 0.6)   -> [[0.64, 0.48], [0.48, 0.36]]
    # u_12 = (x1-x2)/5 = (-0.6, 0.8) -> [[0.36, -0.48], [-0.48, 0.64]]
    # u_2B = (x2-B)/5 = (0, 1)       -> [[0, 0], [0, 1]]
    # u_2C = (x2-C)/5 = (-1, 0)      -> [[1, 0], [0, 0]]
    # F11 = w (O_A1 + O_12) = w I;  F22 = w (O_12 + O_2B + O_2C) = w [[1.36, -0.48], [-0.48, 1.64]]
    # F12 = -w O_12.  Gaussian w = 1/0.25 = 4; log-normal w = 1/(0.25 * 25) = 0.16.
    pos = np.array([[0.0, 0.0], [4.0, 3.0], [7.0, -1.0], [7.0, -6.0], [12.0, -1.0]])
    anchors = np.array([True, False, False, True, True])
    w = 4.0 if model == "gaussian" else 0.16
    expected = w * np.array(
        [
            [1.0, 0.0, -0.36, 0.48],
            [0.0, 1.0, 0.48, -0.64],
            [-0.36, 0.48, 1.36, -0.48],
            [0.48, -0.64, -0.48, 1.64],
        ]
    )
    f = _both(pos, anchors, 5.5, RangeNoise(model, SIGMA))
    np.testing.assert_allclose(f, expected, rtol=1e-12, atol=1e-15)
    assert e_optimality(f) > 0


@pytest.mark.parametrize("model", ["gaussian", "lognormal"])
def test_two_nonanchor_chain_3d(model):
    # p=(0,0,0), q=(0,0,2) non-anchors; anchors a1=(2,0,0), a2=(0,2,0) and a5=(0,0,-2) on p,
    # a3=(2,0,2), a4=(0,2,2) on q; radius 2.5, all measured ranges are 2.
    # p: x (a1), y (a2), z (a5, q) -> F_pp = w diag(1, 1, 2); q: x, y, z (p) -> F_qq = w I;
    # F_pq = -w e3 e3^T.  Gaussian w = 4; log-normal w = 1 / (0.25 * 4) = 1.
    pos = np.array(
        [[0.0, 0, 0], [0.0, 0, 2], [2.0, 0, 0], [0.0, 2, 0], [2.0, 0, 2], [0.0, 2, 2], [0, 0, -2]]
    )
    anchors = np.array([False, False, True, True, True, True, True])
    w = 4.0 if model == "gaussian" else 1.0
    expected = np.zeros((6, 6))
    expected[:3, :3] = w * np.diag([1.0, 1.0, 2.0])
    expected[3:, 3:] = w * np.eye(3)
    expected[2, 5] = expected[5, 2] = -w
    f = _both(pos, anchors, 2.5, RangeNoise(model, SIGMA))
    np.testing.assert_allclose(f, expected, rtol=1e-12, atol=1e-15)
    # z block w [[2, -1], [-1, 1]] has eigenvalues w (3 -+ sqrt 5) / 2: the smallest overall.
    assert e_optimality(f) == pytest.approx(w * (3 - np.sqrt(5)) / 2, rel=1e-12)


def test_hessian_with_anchor_priors_has_same_nonanchor_block():
    # The definition excludes the priors; with priors in the graph the non-anchor block is the
    # same, because a prior only touches its anchor's own diagonal block.
    pos = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 4.0], [3.0, 4.0]])
    anchors = np.array([False, True, True, True])
    noise = RangeNoise("gaussian", SIGMA)
    rg = build_range_graph(pos, anchors, 6.0, noise)
    h, _ = rg.graph.linearize(rg.values(pos)).hessian(rg.ordering())
    np.testing.assert_allclose(h[:2, :2], fim_gtsam(pos, anchors, 6.0, noise), rtol=1e-12)
    assert h[2, 2] > 1e11  # the 1e-6 prior


# ----------------------------------------------------------------------------- measures
def test_measures_on_known_matrix():
    f = np.diag([2.0, 4.0])
    assert e_optimality(f) == pytest.approx(2.0)
    assert a_optimality(f) == pytest.approx(-0.75)
    assert crlb(f, 2) == pytest.approx(np.sqrt(0.75))
    assert crlb(np.diag([2.0, 4.0, 1.0, 1.0]), 2) == pytest.approx(np.sqrt(2.75 / 2))


def test_measures_on_empty_and_singular():
    empty = np.zeros((0, 0))
    assert e_optimality(empty) == np.inf
    assert a_optimality(empty) == 0.0
    assert crlb(empty, 3) == 0.0
    singular = np.array([[1.0, 1.0], [1.0, 1.0]])
    assert a_optimality(singular) == -np.inf
    assert crlb(singular, 2) == np.inf
    assert a_optimality(np.diag([1.0, 1e-13])) == -np.inf  # below 1e-12 * max(1, lambda_max)
    assert np.isfinite(a_optimality(np.diag([1.0, 1e-11])))


def test_fim_batch_shape_and_empty():
    noise = RangeNoise()
    pb = np.random.default_rng(0).uniform(0, 5, (4, 5, 2))
    anchors = np.array([True, True, False, False, False])
    assert fim_batch(pb, anchors, 3.0, noise).shape == (4, 6, 6)
    assert fim_batch(pb, np.ones(5, bool), 3.0, noise).shape == (4, 0, 0)
    assert fim_gtsam(pb[0], np.ones(5, bool), 3.0, noise).shape == (0, 0)


# ----------------------------------------------------------------------------- graph
def _profile_trajectories() -> tuple[np.ndarray, np.ndarray]:
    """(n, T, d) = (6, 5, 2): 3 anchors, 3 non-anchors; robot 5 out of range at t = 2
    (a singular FIM), robot 4 pushed to the edge at t = 3 (weakly determined)."""
    start = np.array([[0, 0], [6, 0], [0, 6], [2, 2], [4, 3], [2.5, 4.5]], dtype=float)
    traj = start[:, None, :] + np.linspace(0.0, 3.0, 5)[None, :, None]
    traj[5, 2] = [40.0, 40.0]
    traj[4, 3] = [9.5, 9.0]
    return traj, np.array([True, True, True, False, False, False])


@pytest.mark.parametrize("method", ["numpy", "gtsam"])
@pytest.mark.parametrize("model", ["gaussian", "lognormal"])
def test_fim_profile_equals_the_measures_of_each_gtsam_fim(method, model):
    traj, anchors = _profile_trajectories()
    noise = RangeNoise(model, 0.2)
    lam, trace_inv = fim_profile(traj, anchors, 8.0, noise, method=method)
    fims = [fim_gtsam(traj[:, t], anchors, 8.0, noise) for t in range(traj.shape[1])]
    expected_lam = [np.linalg.eigvalsh(f)[0] for f in fims]
    np.testing.assert_allclose(lam, expected_lam, rtol=1e-9, atol=1e-12)
    assert np.isinf(trace_inv[2])  # robot 5 alone: singular
    finite = [t for t in range(5) if t != 2]
    np.testing.assert_allclose(
        trace_inv[finite], [np.trace(np.linalg.inv(fims[t])) for t in finite], rtol=1e-9
    )
    assert lam[3] < lam[0]


def test_fim_profile_edge_cases():
    traj, anchors = _profile_trajectories()
    noise = RangeNoise("gaussian", 0.2)
    lam, trace_inv = fim_profile(traj, np.ones(6, dtype=bool), 8.0, noise)
    assert np.isinf(lam).all() and (trace_inv == 0).all()  # nothing to localize
    # no robot at all (a plan that failed before planning anyone): the same, no exception
    for method in ("numpy", "gtsam"):
        lam, trace_inv = fim_profile(
            np.zeros((0, 4, 2)), np.zeros(0, dtype=bool), 8.0, noise, method=method
        )
        assert lam.shape == (4,) and np.isinf(lam).all() and (trace_inv == 0).all()
    traj[4, 1] = traj[3, 1]  # robots 3 and 4 coincide at t = 1
    with pytest.raises(InputError, match="coincide"):
        fim_profile(traj, anchors, 8.0, noise)
    for method in ("numpy", "gtsam"):
        lam, trace_inv = fim_profile(
            traj, anchors, 8.0, noise, method=method, coincident="singular"
        )
        assert lam[1] == 0.0 and np.isinf(trace_inv[1])
        assert np.isfinite(trace_inv[[0, 3, 4]]).all()
    with pytest.raises(InputError, match="method"):
        fim_profile(traj, anchors, 8.0, noise, method="eigen")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="trajectories"):
        fim_profile(traj[:, 0], anchors, 8.0, noise)


@pytest.mark.parametrize("chunk_bytes", [1, 3000, 2**40])
def test_fim_profile_in_chunks_of_timesteps_equals_each_timesteps_own_fim(monkeypatch, chunk_bytes):
    """However the timesteps are split into chunks (one per chunk at 1 byte), every measure
    is that of the timestep's own FIM, bit for bit, and a coincidence names its timestep."""
    rng = np.random.default_rng(4)
    traj = np.cumsum(rng.normal(0.0, 0.6, (12, 9, 2)), axis=1) + rng.uniform(0, 12, (12, 1, 2))
    anchors = np.arange(12) % 4 == 0
    noise = RangeNoise("lognormal", 0.3)
    monkeypatch.setattr(fim_module, "PROFILE_CHUNK_BYTES", chunk_bytes)
    lam, trace_inv = fim_profile(traj, anchors, 8.0, noise)
    for t in range(traj.shape[1]):
        one_lam, one_tr = fim_profile(traj[:, t : t + 1], anchors, 8.0, noise)
        assert (lam[t], trace_inv[t]) == (one_lam[0], one_tr[0])
        f = fim_gtsam(traj[:, t], anchors, 8.0, noise)
        np.testing.assert_allclose(lam[t], np.linalg.eigvalsh(f)[0], rtol=1e-9, atol=1e-12)
    traj[7, 6] = traj[2, 6]  # robots 2 and 7 coincide at t = 6 only
    with pytest.raises(InputError, match="robots 2 and 7 coincide in network 6;"):
        fim_profile(traj, anchors, 8.0, noise)


def test_measured_pairs_strict_and_ordered():
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [0.5, 0.1]])
    pairs = measured_pairs(pos, 2.0)  # (1, 2) is exactly 2.0 apart: not measured
    assert pairs.tolist() == [[0, 1], [0, 3], [1, 3]]
    assert measured_pairs(pos, 2.0 + 1e-12).tolist() == [[0, 1], [0, 3], [1, 2], [1, 3]]


def test_measured_pairs_kdtree_path_matches_dense():
    rng = np.random.default_rng(3)
    pos = rng.uniform(0, 20, (150, 2))
    pairs = measured_pairs(pos, 3.0)
    i, j = np.triu_indices(150, 1)
    dist = np.linalg.norm(pos[i] - pos[j], axis=1)
    expected = np.stack([i, j], 1)[dist < 3.0]
    np.testing.assert_array_equal(pairs, expected)


def test_range_graph_structure_and_keys():
    pos = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 4.0], [3.0, 4.0]])
    anchors = np.array([False, True, True, True])
    rg = build_range_graph(pos, anchors, 4.5, RangeNoise("lognormal", 0.1))
    assert rg.graph.size() == len(rg.pairs) + 3
    assert rg.pairs.tolist() == [[0, 1], [0, 2], [1, 3], [2, 3]]
    np.testing.assert_allclose(rg.sigmas, 0.1 * np.array([3.0, 4.0, 4.0, 3.0]))
    assert rg.key(2) == robot_key(2) == gtsam.symbol("x", 2)
    assert rg.robot(robot_key(3)) == 3 == robot_of_key(robot_key(3))
    assert rg.graph.error(rg.values(pos)) == pytest.approx(0.0, abs=1e-18)


@pytest.mark.parametrize(
    "positions",
    [np.zeros((3,)), np.zeros((3, 4)), np.zeros((3, 1)), np.array([[0.0, np.nan], [1, 1]])],
)
def test_bad_shapes_raise_input_error(positions):
    with pytest.raises(InputError):
        fim_numpy(positions, np.zeros(len(positions), bool), 2.0, RangeNoise())


def test_coincident_robots_raise_input_error():
    pos = np.array([[0.0, 0.0], [1.0, 1.0], [1.0, 1.0 + 1e-12]])
    anchors = np.array([True, False, False])
    for fn in (fim_numpy, fim_gtsam):
        with pytest.raises(InputError, match="coincide"):
            fn(pos, anchors, 5.0, RangeNoise())
    with pytest.raises(InputError, match="coincide"):
        build_range_graph(pos, anchors, 5.0, RangeNoise())
    # Two coincident anchors are rejected too (their range factor would be degenerate).
    with pytest.raises(InputError, match="coincide"):
        build_range_graph(pos, np.array([True, True, True]), 5.0, RangeNoise())


def test_wrong_anchor_mask_and_ranges():
    pos = np.array([[0.0, 0.0], [1.0, 0.0]])
    with pytest.raises(InputError, match="anchors"):
        fim_numpy(pos, np.array([True]), 2.0, RangeNoise())
    with pytest.raises(InputError, match="ranges"):
        build_range_graph(pos, np.array([True, False]), 2.0, RangeNoise(), ranges=[1.0, 2.0])


# ----------------------------------------------------------------------------- hypothesis
@st.composite
def networks(draw, max_n: int = 12):
    """Random well-separated networks in a 10 m box, with a margin around the radius."""
    d = draw(st.sampled_from([2, 3]))
    n = draw(st.integers(2, max_n))
    if draw(st.booleans()):
        pos = draw(arrays(np.float64, (n, d), elements=st.floats(0.0, 10.0, allow_nan=False)))
    else:  # distinct cells of a 2.5 m grid, jittered: separated, irregular, any n
        rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
        shape = (5, 5) if d == 2 else (4, 4, 3)
        cells = np.array(np.unravel_index(rng.choice(np.prod(shape), n, replace=False), shape))
        pos = cells.T.reshape(n, d) * 2.5 + rng.uniform(-0.8, 0.8, (n, d))
    i, j = np.triu_indices(n, 1)
    dist = np.linalg.norm(pos[i] - pos[j], axis=1)
    assume(dist.min() > 0.5)
    radius = draw(st.floats(2.0, 14.0))
    assume(np.abs(dist - radius).min() > 1e-6)
    anchors = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)))
    noise = RangeNoise(draw(st.sampled_from(["gaussian", "lognormal"])), draw(st.floats(0.05, 1)))
    return pos, anchors, radius, noise


HYP = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])


@HYP
@given(networks())
def test_gtsam_numpy_batch_agree(net):
    pos, anchors, radius, noise = net
    fg = fim_gtsam(pos, anchors, radius, noise)
    fn = fim_numpy(pos, anchors, radius, noise)
    other = pos * 1.1 + 3.0  # a second, different network in the same batch
    fb = fim_batch(np.stack([pos, other]), anchors, radius, noise)
    scale = max(1e-300, np.abs(fg).max(initial=0.0))
    np.testing.assert_allclose(fn, fg, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(fb[0], fg, rtol=0, atol=1e-9 * scale)
    f_other = fim_numpy(other, anchors, radius, noise)  # compiled; the batch is vectorized numpy
    other_scale = max(1e-300, np.abs(f_other).max(initial=0.0))
    np.testing.assert_allclose(fb[1], f_other, rtol=0, atol=1e-12 * other_scale)
    np.testing.assert_array_equal(fn, fn.T)
    if fn.size:
        lam = np.linalg.eigvalsh(fn)
        assert lam[0] >= -1e-12 * max(1.0, lam[-1])  # PSD


@HYP
@given(networks(), st.integers(0, 2**32 - 1))
def test_spectrum_invariant_under_rigid_motion(net, seed):
    pos, anchors, radius, noise = net
    d = pos.shape[1]
    rng = np.random.default_rng(seed)
    q, r = np.linalg.qr(rng.standard_normal((d, d)))
    q = q * np.sign(np.diag(r))  # a uniformly random orthogonal matrix (maybe a reflection)
    moved = pos @ q.T + rng.uniform(-50, 50, d)
    lam = np.linalg.eigvalsh(fim_numpy(pos, anchors, radius, noise))
    lam_moved = np.linalg.eigvalsh(fim_gtsam(moved, anchors, radius, noise))
    np.testing.assert_allclose(
        lam_moved, lam, rtol=0, atol=1e-9 * max(1.0, np.abs(lam).max(initial=0.0))
    )


@HYP
@given(networks(), st.data())
def test_lemma1_few_neighbors_is_singular(net, data):
    pos, anchors, radius, noise = net
    d = pos.shape[1]
    n = pos.shape[0]
    # Move robot 0 (made a non-anchor) so that it has fewer than d neighbors.
    anchors = anchors.copy()
    anchors[0] = False
    keep = data.draw(st.integers(0, d - 1))
    others = pos[1:]
    if keep == 0 or n == 1:
        new = others.mean(axis=0) + 100.0  # out of range of everyone
    else:
        # Put it next to `keep` chosen robots, far from the rest: place the others far away.
        pos = pos.copy()
        pos[1 + keep :] += 1000.0
        new = pos[1 : 1 + keep].mean(axis=0) + 0.25
        assume(np.linalg.norm(pos[1 : 1 + keep] - new, axis=1).min() > 1e-3)
        assume(np.linalg.norm(pos[1 : 1 + keep] - new, axis=1).max() < radius - 1e-6)
    pos = pos.copy()
    pos[0] = new
    f = fim_gtsam(pos, anchors, radius, noise)
    lam = np.linalg.eigvalsh(f)
    assert lam[0] <= 1e-12 * max(1.0, lam[-1])
    assert a_optimality(f) == -np.inf
