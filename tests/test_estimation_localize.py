"""MAP localization: Monte Carlo against the Cramer-Rao bound, edge cases and failures."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation import (
    LocalizationStatus,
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
# The package re-exports the function ``localize``, which shadows the submodule attribute.
localize_module = importlib.import_module("lcgp_gtsam.estimation.localize")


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


def test_one_neighbour_robot_is_unlocalizable():
    # Robot 8 only sees robot 7 (distance 2 with radius 3; the others are farther away).
    pos = np.array([[0, 0], [3, 0], [0, 3], [1.5, 1.5], [2.0, 4.0], [4.0, 6.0]], dtype=float)
    anchors = np.array([True, True, True, False, False, False])
    counts = np.bincount(measured_pairs(pos, 3.0).ravel(), minlength=6)
    assert counts[5] == 1
    res = localize(pos, anchors, 3.0, NOISE, rng=np.random.default_rng(0))
    assert res.status == LocalizationStatus.UNLOCALIZABLE
    assert np.isnan(res.estimates[3:]).all()


def test_indeterminant_system_maps_to_unlocalizable(monkeypatch):
    class Raising:
        def __init__(self, *args):
            pass

        def optimize(self):
            raise RuntimeError("Indeterminant linear system detected while working near x3")

    monkeypatch.setattr(localize_module.gtsam, "LevenbergMarquardtOptimizer", Raising)
    res = localize(POS, ANCHORS, RADIUS, NOISE, rng=np.random.default_rng(0))
    assert res.status == LocalizationStatus.UNLOCALIZABLE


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
