"""MAP localization: the Localizer against GTSAM, statuses, the CRB, edge cases and failures."""

from __future__ import annotations

import importlib

import gtsam
import numpy as np
import pytest

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation import (
    LMSettings,
    LocalizationStatus,
    Localizer,
    RangeNoise,
    crlb,
    fim_numpy,
    localize,
    measured_pairs,
)

# Three anchors around five non-anchors; radius 15 -> every pair measured (28 ranges):
# well conditioned (lambda_min ~ 16.7 at sigma 0.25), so MAP is close to efficient.
POS = np.array(
    [[0, 0], [8, 0], [4, 7], [2, 2], [6, 2], [4, 5], [2.5, 4.5], [5.5, 4.0]], dtype=float
)
ANCHORS = np.array([True, True, True, False, False, False, False, False])
RADIUS = 15.0
NOISE = RangeNoise("gaussian", 0.25)
localizer_module = importlib.import_module("lcgp_gtsam.estimation.localizer")

# A hand-made network for the GTSAM comparisons: anchors 0-2, non-anchors 3-5, the measured
# pairs listed by hand (not every pair), one sigma per pair.
HAND_POS = np.array([[0, 0], [6, 0], [0, 6], [2, 2], [4, 3], [2.5, 5]], dtype=float)
HAND_ANCHORS = np.array([True, True, True, False, False, False])
HAND_PAIRS = np.array([[0, 3], [1, 3], [1, 4], [2, 4], [2, 5], [3, 4], [3, 5], [4, 5], [0, 1]])
HAND_SIGMAS = np.array([0.1, 0.2, 0.15, 0.1, 0.3, 0.25, 0.1, 0.2, 0.05])


def _hand_ranges(seed: int) -> np.ndarray:
    p = HAND_POS
    true = np.hypot(*(p[HAND_PAIRS[:, 0]] - p[HAND_PAIRS[:, 1]]).T)
    return true + np.random.default_rng(seed).normal(0.0, HAND_SIGMAS)


def _gtsam_reference(ranges, start, sigmas, params):
    """The same MAP problem written out with GTSAM directly: (estimates, iterations, error)."""
    graph = gtsam.NonlinearFactorGraph()
    for (i, j), z, s in zip(HAND_PAIRS.tolist(), ranges.tolist(), sigmas.tolist(), strict=True):
        model = gtsam.noiseModel.Isotropic.Sigma(1, s)
        graph.add(gtsam.RangeFactor2(gtsam.symbol("x", i), gtsam.symbol("x", j), z, model))
    prior_noise = gtsam.noiseModel.Isotropic.Sigma(2, 1e-6)
    for i in (0, 1, 2):
        graph.add(gtsam.PriorFactorPoint2(gtsam.symbol("x", i), HAND_POS[i], prior_noise))
    values = gtsam.Values()
    for i in range(6):
        values.insert(gtsam.symbol("x", i), HAND_POS[i] if HAND_ANCHORS[i] else start[i])
    optimizer = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
    result = optimizer.optimize()
    est = np.array([result.atPoint2(gtsam.symbol("x", i)) for i in range(6)])
    return est, optimizer.iterations(), optimizer.error()


@pytest.mark.parametrize("shared_sigma", [False, True])
def test_localizer_equals_a_graph_built_with_gtsam_directly(shared_sigma):
    sigmas = np.full(len(HAND_PAIRS), 0.2) if shared_sigma else HAND_SIGMAS
    ranges = _hand_ranges(11)
    start = HAND_POS + np.random.default_rng(12).normal(0.0, 0.4, HAND_POS.shape)
    start[HAND_ANCHORS] = HAND_POS[HAND_ANCHORS]
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(100)
    params.setRelativeErrorTol(1e-5)
    params.setAbsoluteErrorTol(1e-5)
    ref, ref_iters, ref_error = _gtsam_reference(ranges, start, sigmas, params)

    loc = Localizer(HAND_ANCHORS, HAND_POS[:3], HAND_PAIRS, 0.2 if shared_sigma else sigmas)
    res = loc.solve(ranges, start)
    assert res.status == LocalizationStatus.CONVERGED and res.localized
    assert 0 < res.iterations == ref_iters
    np.testing.assert_allclose(res.estimates, ref, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(res.estimates[:3], HAND_POS[:3])  # known, exactly
    assert res.final_error == pytest.approx(ref_error, rel=1e-9)
    assert res.final_error > 0
    # the same start given as the non-anchor rows only, and as ready Values (reused)
    again = loc.solve(ranges, start[~HAND_ANCHORS])
    np.testing.assert_array_equal(again.estimates, res.estimates)
    values = loc.start_values(start)
    for _ in range(2):
        np.testing.assert_array_equal(loc.solve(ranges, values).estimates, res.estimates)
    with pytest.raises(InputError, match="truth"):
        _ = res.errors  # a Localizer does not know the non-anchors' true positions


def test_localizer_3d_equals_localize():
    pos = np.array(
        [[0, 0, 0], [6, 0, 0], [0, 6, 0], [0, 0, 6], [2, 2, 2], [4, 1, 3], [1, 4, 2]], dtype=float
    )
    anchors = np.array([True] * 4 + [False] * 3)
    noise = RangeNoise("lognormal", 0.05)
    pairs = measured_pairs(pos, 12.0)
    lengths = np.linalg.norm(pos[pairs[:, 0]] - pos[pairs[:, 1]], axis=1)
    ranges = noise.sample(lengths, np.random.default_rng(2))
    loc = Localizer.for_network(pos, anchors, 12.0, noise)
    assert loc.dimension == 3 and loc.num_pairs == len(pairs)
    res = loc.solve(ranges, pos)
    ref = localize(pos, anchors, 12.0, noise, ranges=ranges)
    np.testing.assert_array_equal(res.estimates, ref.estimates)
    assert res.iterations == ref.iterations and res.status == ref.status == "converged"


def _real_indeterminant_error() -> RuntimeError:
    """GTSAM's own exception for an underdetermined system: Gauss-Newton (no damping) on a
    network whose robot 4 has a single range."""
    graph = gtsam.NonlinearFactorGraph()
    model = gtsam.noiseModel.Isotropic.Sigma(1, 0.1)
    for i, j, z in ((0, 3, 2.9), (1, 3, 2.7), (2, 3, 2.8), (3, 4, 4.3)):
        graph.add(gtsam.RangeFactor2(gtsam.symbol("x", i), gtsam.symbol("x", j), z, model))
    prior_noise = gtsam.noiseModel.Isotropic.Sigma(2, 1e-6)
    values = gtsam.Values()
    for i, p in enumerate([[0, 0], [4, 0], [0, 4], [2.3, 2.3], [5.3, 5.3]]):
        values.insert(gtsam.symbol("x", i), np.array(p, dtype=float))
        if i < 3:
            graph.add(
                gtsam.PriorFactorPoint2(gtsam.symbol("x", i), np.array(p, float), prior_noise)
            )
    try:
        gtsam.GaussNewtonOptimizer(graph, values).optimize()
    except RuntimeError as exc:
        return exc
    pytest.fail("GTSAM solved an underdetermined system")


class _StubOptimizer:
    """Stands in for gtsam.LevenbergMarquardtOptimizer: raises ``exc`` or returns ``values``."""

    exc: BaseException | None = None
    values: gtsam.Values | None = None

    def __init__(self, graph, start, params):
        pass

    def optimize(self):
        if self.exc is not None:
            raise self.exc
        return self.values

    def error(self):
        return float("nan")

    def iterations(self):
        return 3


def test_status_of_gtsam_exceptions_and_non_finite_results(monkeypatch):
    loc = Localizer(HAND_ANCHORS, HAND_POS[:3], HAND_PAIRS, HAND_SIGMAS)
    ranges = _hand_ranges(0)
    real = _real_indeterminant_error()
    monkeypatch.setattr(localizer_module.gtsam, "LevenbergMarquardtOptimizer", _StubOptimizer)

    _StubOptimizer.exc = real
    res = loc.solve(ranges, HAND_POS)
    assert res.status == LocalizationStatus.UNLOCALIZABLE and not res.localized
    assert np.isnan(res.estimates[3:]).all() and np.isnan(res.final_error)
    np.testing.assert_array_equal(res.estimates[:3], HAND_POS[:3])

    _StubOptimizer.exc = RuntimeError("some other GTSAM error")
    assert loc.solve(ranges, HAND_POS).status == LocalizationStatus.FAILED

    _StubOptimizer.exc = None
    nan_values = gtsam.Values()
    for i in range(6):
        nan_values.insert(gtsam.symbol("x", i), np.full(2, np.nan))
    _StubOptimizer.values = nan_values
    res = loc.solve(ranges, HAND_POS)
    assert res.status == LocalizationStatus.FAILED and res.iterations == 3
    assert np.isnan(res.estimates[3:]).all()


def test_iteration_cap_is_max_iterations_status():
    ranges = _hand_ranges(3)
    start = HAND_POS + 1.0 * (~HAND_ANCHORS)[:, None]
    capped = Localizer(
        HAND_ANCHORS, HAND_POS[:3], HAND_PAIRS, HAND_SIGMAS, lm=LMSettings(1, 0.0, 0.0)
    )
    res = capped.solve(ranges, start)
    assert res.status == LocalizationStatus.MAX_ITERATIONS and res.localized
    assert res.iterations == 1 and np.isfinite(res.estimates).all()
    free = Localizer(HAND_ANCHORS, HAND_POS[:3], HAND_PAIRS, HAND_SIGMAS).solve(ranges, start)
    assert free.status == LocalizationStatus.CONVERGED and free.iterations > 1


def test_status_codes_round_trip_and_texts():
    texts = ["converged", "max_iterations", "unlocalizable", "failed", "ambiguous", "inconsistent"]
    assert [s.value for s in LocalizationStatus] == texts
    for code, status in enumerate(LocalizationStatus):
        assert status.code == code and LocalizationStatus.from_code(code) is status
    assert LocalizationStatus.decode(np.array([[3, 0], [1, 2]], dtype=np.int8)).tolist() == [
        ["failed", "converged"],
        ["max_iterations", "unlocalizable"],
    ]
    # the existing codes keep their meaning; ambiguous and inconsistent estimates exist
    assert sorted(LocalizationStatus.localized_codes().tolist()) == [0, 1, 4, 5]
    with pytest.raises(InputError, match="status"):
        LocalizationStatus.from_code(7)


def test_localizer_input_errors():
    args = (HAND_ANCHORS, HAND_POS[:3], HAND_PAIRS, HAND_SIGMAS)
    with pytest.raises(InputError, match="anchor_positions"):
        Localizer(HAND_ANCHORS, HAND_POS, HAND_PAIRS, HAND_SIGMAS)
    with pytest.raises(InputError, match="pairs"):
        Localizer(HAND_ANCHORS, HAND_POS[:3], HAND_PAIRS + 1, HAND_SIGMAS)
    with pytest.raises(InputError, match="sigmas"):
        Localizer(HAND_ANCHORS, HAND_POS[:3], HAND_PAIRS, HAND_SIGMAS[:-1])
    with pytest.raises(InputError, match="sigmas"):
        Localizer(HAND_ANCHORS, HAND_POS[:3], HAND_PAIRS, -HAND_SIGMAS)
    with pytest.raises(InputError, match="max_iterations"):
        LMSettings(max_iterations=0)
    loc = Localizer(*args)
    with pytest.raises(InputError, match="ranges"):
        loc.solve(np.ones(3), HAND_POS)
    with pytest.raises(InputError, match="ranges"):
        loc.solve(np.full(len(HAND_PAIRS), np.nan), HAND_POS)
    with pytest.raises(InputError, match="init"):
        loc.solve(_hand_ranges(0), np.zeros((2, 2)))


def test_monte_carlo_rms_error_matches_crlb():
    bound = crlb(fim_numpy(POS, ANCHORS, RADIUS, NOISE), 2)
    rng = np.random.default_rng(20240601)
    sq = []
    for _ in range(2000):
        res = localize(POS, ANCHORS, RADIUS, NOISE, rng=rng)
        assert res.status == LocalizationStatus.CONVERGED
        sq.append(res.errors[~ANCHORS] ** 2)
    rms = float(np.sqrt(np.mean(sq)))
    # The CRB bounds unbiased estimators; a good MAP solve on a well-conditioned network is
    # within a few percent of it (the sampling error of 10,000 squared errors is ~1%).
    assert 0.9 * bound <= rms <= 1.1 * bound, (rms, bound)


def test_exact_ranges_recover_truth_from_perturbed_start():
    pairs = measured_pairs(POS, RADIUS)
    ranges = np.linalg.norm(POS[pairs[:, 0]] - POS[pairs[:, 1]], axis=1)
    res = localize(
        POS,
        ANCHORS,
        RADIUS,
        NOISE,
        ranges=ranges,
        init="perturbed",
        init_sigma=0.3,
        rng=np.random.default_rng(1),
        relative_tolerance=1e-12,
        absolute_tolerance=1e-14,
    )
    assert res.status == LocalizationStatus.CONVERGED
    assert res.iterations > 0
    np.testing.assert_allclose(res.estimates, POS, atol=1e-6)
    np.testing.assert_array_equal(res.errors[ANCHORS], 0.0)
    assert res.rms_error < 1e-6
    assert res.final_error < 1e-10


def test_same_ranges_same_answer_from_truth_and_perturbed_start():
    rng = np.random.default_rng(3)
    pairs = measured_pairs(POS, RADIUS)
    ranges = NOISE.sample(np.linalg.norm(POS[pairs[:, 0]] - POS[pairs[:, 1]], axis=1), rng)
    kw = {"ranges": ranges, "relative_tolerance": 1e-12, "absolute_tolerance": 1e-14}
    a = localize(POS, ANCHORS, RADIUS, NOISE, **kw)
    b = localize(POS, ANCHORS, RADIUS, NOISE, init="perturbed", rng=rng, **kw)
    c = localize(POS, ANCHORS, RADIUS, NOISE, init=POS + 0.2, **kw)
    np.testing.assert_allclose(b.estimates, a.estimates, atol=1e-6)
    np.testing.assert_allclose(c.estimates, a.estimates, atol=1e-6)
    assert a.final_error > 0


@pytest.mark.parametrize("model", ["gaussian", "lognormal"])
def test_3d_network_solves(model):
    rng = np.random.default_rng(4)
    pos = np.array(
        [[0, 0, 0], [6, 0, 0], [0, 6, 0], [0, 0, 6], [2, 2, 2], [4, 1, 3], [1, 4, 2], [3, 3, 4]],
        dtype=float,
    )
    anchors = np.array([True] * 4 + [False] * 4)
    res = localize(pos, anchors, 12.0, RangeNoise(model, 0.05), rng=rng)
    assert res.status == LocalizationStatus.CONVERGED
    assert res.estimates.shape == (8, 3)
    assert res.rms_error < 0.5


def test_out_of_range_robot_is_unlocalizable():
    pos = np.vstack([POS, [[60.0, 60.0]]])
    anchors = np.r_[ANCHORS, False]
    res = localize(pos, anchors, RADIUS, NOISE, rng=np.random.default_rng(0))
    assert res.status == LocalizationStatus.UNLOCALIZABLE
    assert np.isnan(res.estimates[~anchors]).all()
    np.testing.assert_array_equal(res.estimates[anchors], pos[anchors])
    assert np.isnan(res.errors[~anchors]).all() and (res.errors[anchors] == 0).all()
    assert not res.localized and np.isnan(res.rms_error)


def test_one_neighbor_robot_is_unlocalizable():
    # Robot 8 only sees robot 7 (distance 2 with radius 3; the others are farther away).
    pos = np.array([[0, 0], [3, 0], [0, 3], [1.5, 1.5], [2.0, 4.0], [4.0, 6.0]], dtype=float)
    anchors = np.array([True, True, True, False, False, False])
    counts = np.bincount(measured_pairs(pos, 3.0).ravel(), minlength=6)
    assert counts[5] == 1
    res = localize(pos, anchors, 3.0, NOISE, rng=np.random.default_rng(0))
    assert res.status == LocalizationStatus.UNLOCALIZABLE
    assert np.isnan(res.estimates[3:]).all()


def test_max_iterations_status():
    res = localize(
        POS,
        ANCHORS,
        RADIUS,
        NOISE,
        rng=np.random.default_rng(5),
        init="perturbed",
        init_sigma=1.0,
        max_iterations=1,
        relative_tolerance=0.0,
        absolute_tolerance=0.0,
    )
    assert res.status == LocalizationStatus.MAX_ITERATIONS
    assert res.iterations == 1
    assert res.localized


def test_coincident_robots_raise():
    pos = POS.copy()
    pos[4] = pos[3]
    with pytest.raises(InputError, match="coincide"):
        localize(pos, ANCHORS, RADIUS, NOISE, rng=np.random.default_rng(0))


def test_input_errors():
    with pytest.raises(InputError, match="rng"):
        localize(POS, ANCHORS, RADIUS, NOISE)  # no ranges and no generator
    with pytest.raises(InputError, match="ranges"):
        localize(POS, ANCHORS, RADIUS, NOISE, ranges=np.ones(3))
    with pytest.raises(InputError, match="init"):
        localize(POS, ANCHORS, RADIUS, NOISE, rng=0, init=np.zeros((2, 2)))
    with pytest.raises(InputError, match="init"):
        localize(POS, ANCHORS, RADIUS, NOISE, rng=0, init="zeros")
    assert localize(POS, ANCHORS, RADIUS, NOISE, rng=7).status == "converged"  # int seed
