"""Range models: RangeNoise extras (bias, outliers, NLOS), RangeModel, the GTSAM robust noise
models and the Localizer with robust kernels, known and estimated biases; the YAML blocks."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
import yaml

from lcgp_gtsam.errors import InputError, ScenarioError
from lcgp_gtsam.estimation.fim import fim_numpy
from lcgp_gtsam.estimation.graph import measured_pairs, pair_distances
from lcgp_gtsam.estimation.localizer import LocalizationStatus, Localizer
from lcgp_gtsam.estimation.range_noise import gtsam_range_noise
from lcgp_gtsam.model.noise import DEFAULT_ROBUST_K, RangeModel, RangeNoise
from lcgp_gtsam.model.scenario import Scenario, load_scenario

# a well-conditioned hand-made network: 4 anchors on a square, 3 robots inside
POS = np.array([[0, 0], [10, 0], [10, 10], [0, 10], [4, 5], [6, 3], [3, 8.0]])
ANCHORS = np.array([1, 1, 1, 1, 0, 0, 0], dtype=bool)
PAIRS = measured_pairs(POS, 20.0)
LENGTHS = pair_distances(POS, PAIRS)
START = POS + np.where(ANCHORS[:, None], 0.0, 0.4)


# ---------------------------------------------------------------------------------------------
# RangeNoise sampling


@pytest.mark.parametrize("model", ["gaussian", "lognormal"])
def test_default_noise_draws_are_the_plain_models(model):
    length = np.random.default_rng(0).uniform(0.5, 9.0, (7, 13))
    got = RangeNoise(model, 0.2).sample(length, np.random.default_rng(11))
    n = np.random.default_rng(11).standard_normal(length.shape)
    want = length + 0.2 * n if model == "gaussian" else length * np.exp(0.2 * n)
    np.testing.assert_array_equal(got, want)
    # a blocked mask changes nothing while the NLOS effect is off
    again = RangeNoise(model, 0.2).sample(
        length, np.random.default_rng(11), blocked=np.ones(length.shape, bool)
    )
    np.testing.assert_array_equal(again, want)


def test_bias_outliers_and_nlos_follow_the_documented_draws():
    length = np.linspace(1.0, 8.0, 400)
    blocked = np.arange(400) % 3 == 0
    noise = RangeNoise(
        "gaussian",
        0.1,
        bias=0.3,
        outlier_rate=0.2,
        outlier_low=3.0,
        outlier_high=8.0,
        nlos_bias=1.5,
        nlos_sigma_scale=4.0,
    )
    got = noise.sample(length, np.random.default_rng(3), blocked=blocked)
    rng = np.random.default_rng(3)
    n = rng.standard_normal(400)
    hit = rng.random(400) < 0.2
    jump = rng.uniform(3.0, 8.0, 400)
    sigma = np.where(blocked, 0.4, 0.1)
    want = length + sigma * n + 0.3 + np.where(blocked, 1.5, 0.0) + np.where(hit, jump, 0.0)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    extra = got - length - sigma * n - 0.3 - np.where(blocked, 1.5, 0.0)
    jumps = extra[np.abs(extra) > 1e-9]
    assert 40 < jumps.size < 120 and jumps.min() >= 3.0 and jumps.max() <= 8.0


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"outlier_rate": 1.5}, "noise.outliers.rate"),
        ({"outlier_low": 9.0}, "noise.outliers.low"),
        ({"nlos_sigma_scale": 0.0}, "noise.nlos.sigma_scale"),
        ({"bias": float("nan")}, "noise.bias"),
    ],
)
def test_range_noise_rejects_bad_extras(kwargs, field):
    with pytest.raises(InputError) as info:
        RangeNoise("gaussian", 0.25, **kwargs)
    assert info.value.field == field


def test_range_model_defaults_and_matched():
    noise = RangeNoise("lognormal", 0.05, bias=0.2, outlier_rate=0.1)
    m = RangeModel.matched(noise)
    assert (m.model, m.sigma, m.bias, m.robust, m.estimate_bias) == (
        "lognormal",
        0.05,
        0.2,
        "none",
        "none",
    )
    assert RangeModel(robust="huber").kernel_k == 1.345
    assert RangeModel(robust="cauchy").kernel_k == 2.3849
    assert RangeModel(robust="tukey").kernel_k == 4.6851
    assert RangeModel(robust="tukey", robust_k=3.0).kernel_k == 3.0
    assert RangeModel().kernel_k is None
    for bad, field in (
        ({"robust": "hubber"}, "estimator.robust"),
        ({"estimate_bias": "per_pair"}, "estimator.estimate_bias"),
        ({"robust_k": -1.0}, "estimator.robust_k"),
    ):
        with pytest.raises(InputError) as info:
            RangeModel(**bad)  # type: ignore[arg-type]
        assert info.value.field == field


# ---------------------------------------------------------------------------------------------
# GTSAM noise models


def _rho(kernel: str, x: float, k: float) -> float:
    """The M-estimator losses written out (Huber, Cauchy, Tukey)."""
    a = abs(x)
    if kernel == "huber":
        return 0.5 * x * x if a <= k else k * a - 0.5 * k * k
    if kernel == "cauchy":
        return 0.5 * k * k * np.log1p((x / k) ** 2)
    return k * k / 6.0 * (1 - (1 - (x / k) ** 2) ** 3) if a <= k else k * k / 6.0


@pytest.mark.parametrize("kernel", ["none", "huber", "cauchy", "tukey"])
def test_range_factor_error_is_the_kernel_loss_of_the_whitened_residual(kernel):
    sigma = 0.3
    model = RangeModel(sigma=sigma, robust=kernel)  # type: ignore[arg-type]
    noise = gtsam_range_noise(model, sigma)
    k = DEFAULT_ROBUST_K.get(kernel, 0.0)
    vals = gtsam.Values()
    vals.insert(1, gtsam.Point2(0.0, 0.0))
    vals.insert(2, gtsam.Point2(5.0, 0.0))
    for residual in (0.05, 0.3, 1.0, 4.0):
        factor = gtsam.RangeFactor2(1, 2, 5.0 + residual, noise)
        x = residual / sigma
        want = 0.5 * x * x if kernel == "none" else _rho(kernel, x, k)
        assert factor.error(vals) == pytest.approx(want, rel=1e-9)
    if kernel == "none":
        assert isinstance(noise, gtsam.noiseModel.Isotropic)
    else:
        assert isinstance(noise, gtsam.noiseModel.Robust)


# ---------------------------------------------------------------------------------------------
# The Localizer with a range model


def _noisy(sigma: float, seed: int) -> np.ndarray:
    return LENGTHS + sigma * np.random.default_rng(seed).standard_normal(LENGTHS.shape)


def test_robust_kernel_without_outliers_equals_plain_least_squares():
    z = _noisy(0.01, 1)  # every whitened residual far inside every kernel's quadratic zone
    plain = Localizer(ANCHORS, POS[ANCHORS], PAIRS, 0.25).solve(z, START)
    for kernel in ("huber", "cauchy", "tukey"):
        model = RangeModel(sigma=0.25, robust=kernel)  # type: ignore[arg-type]
        res = Localizer(ANCHORS, POS[ANCHORS], PAIRS, 0.25, range_model=model).solve(z, START)
        assert res.status == LocalizationStatus.CONVERGED
        # Cauchy and Tukey weights are below 1 even for small residuals: a tiny difference
        tol = 1e-9 if kernel == "huber" else 1e-4
        np.testing.assert_allclose(res.estimates, plain.estimates, atol=tol)


def test_huber_resists_one_gross_outlier():
    z = _noisy(0.05, 2)
    bad = int(np.flatnonzero((PAIRS[:, 1] == 4) & ANCHORS[PAIRS[:, 0]])[0])
    z[bad] += 5.0
    plain = Localizer(ANCHORS, POS[ANCHORS], PAIRS, 0.05).solve(z, START)
    model = RangeModel(sigma=0.05, robust="huber")
    robust = Localizer(ANCHORS, POS[ANCHORS], PAIRS, 0.05, range_model=model).solve(z, START)
    err_plain = np.linalg.norm(plain.estimates - POS, axis=1).max()
    err_robust = np.linalg.norm(robust.estimates - POS, axis=1).max()
    assert err_robust < 0.5 * err_plain


def test_known_bias_subtracted_equals_the_unbiased_solve():
    z = _noisy(0.05, 3)
    plain = Localizer(ANCHORS, POS[ANCHORS], PAIRS, 0.05).solve(z, START)
    model = RangeModel(sigma=0.05, bias=0.7)
    biased = Localizer(ANCHORS, POS[ANCHORS], PAIRS, 0.05, range_model=model).solve(z + 0.7, START)
    np.testing.assert_allclose(biased.estimates, plain.estimates, atol=1e-9)
    # ignoring that bias moves the estimate
    ignored = Localizer(ANCHORS, POS[ANCHORS], PAIRS, 0.05).solve(z + 0.7, START)
    assert np.abs(ignored.estimates - plain.estimates).max() > 0.1


def test_per_anchor_bias_is_recovered():
    true_bias = np.array([0.5, -0.3, 0.8, 0.2, 0.0, 0.0, 0.0])
    per_pair = np.where(ANCHORS[PAIRS], true_bias[PAIRS], 0.0).sum(axis=1)
    z = LENGTHS + per_pair + 0.02 * np.random.default_rng(4).standard_normal(LENGTHS.shape)
    model = RangeModel(sigma=0.02, estimate_bias="per_anchor")
    loc = Localizer(ANCHORS, POS[ANCHORS], PAIRS, 0.02, range_model=model)
    res = loc.solve(z, START)
    assert res.status == LocalizationStatus.CONVERGED
    assert res.biases is not None
    np.testing.assert_allclose(res.biases[ANCHORS], true_bias[ANCHORS], atol=0.06)
    assert np.all(np.isnan(res.biases[~ANCHORS]))
    assert np.linalg.norm(res.estimates - POS, axis=1).max() < 0.1
    # the plain solve of the same ranges is far off
    plain = Localizer(ANCHORS, POS[ANCHORS], PAIRS, 0.02).solve(z, START)
    assert np.linalg.norm(plain.estimates - POS, axis=1).max() > 0.2


def test_per_robot_bias_adds_both_ends():
    true_bias = np.array([0.4, -0.2, 0.3, 0.1, 0.25, -0.15, 0.05])
    z = LENGTHS + true_bias[PAIRS].sum(axis=1)
    model = RangeModel(sigma=0.01, estimate_bias="per_robot", bias_prior_sigma=1.0)
    res = Localizer(ANCHORS, POS[ANCHORS], PAIRS, 0.01, range_model=model).solve(z, START)
    assert res.biases is not None and np.all(np.isfinite(res.biases))
    # exact ranges: the residual of every range at the estimate is (nearly) zero
    est_len = pair_distances(res.estimates, PAIRS) + res.biases[PAIRS].sum(axis=1)
    np.testing.assert_allclose(est_len, z, atol=0.02)


def test_marginal_covariances_are_the_inverse_information_at_the_estimate():
    z = _noisy(0.1, 5)
    loc = Localizer(ANCHORS, POS[ANCHORS], PAIRS, 0.1)
    res = loc.solve(z, START, marginals=True)
    assert res.covariances is not None
    inv = np.linalg.inv(fim_numpy(res.estimates, ANCHORS, 20.0, RangeNoise("gaussian", 0.1)))
    for k, i in enumerate(np.flatnonzero(~ANCHORS)):
        np.testing.assert_allclose(
            res.covariances[i], inv[2 * k : 2 * k + 2, 2 * k : 2 * k + 2], rtol=1e-6
        )
    assert np.all(np.isnan(res.covariances[ANCHORS]))


def test_plain_range_model_gives_the_default_solve_exactly():
    z = _noisy(0.25, 6)
    plain = Localizer(ANCHORS, POS[ANCHORS], PAIRS, 0.25).solve(z, START)
    same = Localizer(ANCHORS, POS[ANCHORS], PAIRS, 0.25, range_model=RangeModel()).solve(z, START)
    np.testing.assert_array_equal(plain.estimates, same.estimates)
    assert plain.final_error == same.final_error and plain.biases is None


# ---------------------------------------------------------------------------------------------
# YAML: noise extras and the estimator block


def _case1_data() -> dict:
    return load_scenario("case1").to_dict()


def test_default_scenario_dict_has_no_new_keys():
    data = _case1_data()
    assert data["noise"] == {"model": "gaussian", "sigma": 0.25}
    assert "estimator" not in data
    assert load_scenario("case1").range_model == RangeModel(sigma=0.25)


def test_noise_and_estimator_blocks_parse_and_round_trip():
    data = _case1_data()
    data["noise"] = {
        "model": "gaussian",
        "sigma": 0.3,
        "bias": 0.2,
        "outliers": {"rate": 0.05, "high": 6.0},
        "nlos": {"bias": 1.0, "sigma_scale": 2.0},
    }
    data["estimator"] = {"robust": "huber", "estimate_bias": "per_anchor"}
    scn = Scenario.from_dict(data)
    assert scn.noise == RangeNoise(
        "gaussian", 0.3, 0.2, 0.05, 3.0, 6.0, nlos_bias=1.0, nlos_sigma_scale=2.0
    )
    # missing estimator keys are matched to the noise block
    assert scn.range_model == RangeModel(
        sigma=0.3, bias=0.2, robust="huber", estimate_bias="per_anchor"
    )
    back = Scenario.from_dict(yaml.safe_load(scn.to_yaml()))
    assert back == scn


@pytest.mark.parametrize(
    ("block", "value", "field", "text"),
    [
        ("estimator", {"robst": "huber"}, "estimator.robst", "did you mean 'robust'?"),
        ("estimator", {"robust": "hubr"}, "estimator.robust", "unknown kernel"),
        ("estimator", {"robust_k": 0}, "estimator.robust_k", "positive"),
        ("estimator", {"estimate_bias": "all"}, "estimator.estimate_bias", "per_anchor"),
        ("noise", {"outlier": {}}, "noise.outlier", "did you mean 'outliers'?"),
        ("noise", {"outliers": {"rate": 2}}, "noise.outliers.rate", "at most 1"),
        ("noise", {"outliers": {"low": 5, "high": 4}}, "noise.outliers.low", "must not exceed"),
        ("noise", {"nlos": {"sigma_scale": -1}}, "noise.nlos.sigma_scale", "positive"),
    ],
)
def test_bad_range_model_yaml_is_one_line(block, value, field, text):
    data = _case1_data()
    data[block] = value
    with pytest.raises(ScenarioError) as info:
        Scenario.from_dict(data)
    assert info.value.field == field
    assert text in str(info.value) and "\n" not in str(info.value)
