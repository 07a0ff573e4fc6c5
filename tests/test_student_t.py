"""The Student-t range model end to end: the scenario's noise block, its Fisher weight (against
the t density and GTSAM's factor), the FIM (against GTSAM and by hand), the LC check (against
brute force), the Monte Carlo evaluation (against the CRLB) and range-log localization."""

from __future__ import annotations

import json
import math

import gtsam
import numpy as np
import pandas as pd
import pytest
import scipy.integrate
import scipy.stats
import yaml

from lcgp_gtsam.cli.main import main
from lcgp_gtsam.errors import InputError, ScenarioError
from lcgp_gtsam.estimation import IncrementalLCChecker, fim_gtsam, fim_numpy
from lcgp_gtsam.estimation.fim import fim_batch
from lcgp_gtsam.estimation.localizer import Localizer
from lcgp_gtsam.estimation.log_localization import localize_log
from lcgp_gtsam.estimation.range_noise import gtsam_range_noise, robust_kernel
from lcgp_gtsam.io.plan_dir import write_trajectories
from lcgp_gtsam.model.constraints import LocalizabilityConstraint
from lcgp_gtsam.model.noise import RangeModel, RangeNoise
from lcgp_gtsam.model.scenario import Scenario, parse_scenario
from lcgp_gtsam.montecarlo import evaluate
from lcgp_gtsam.montecarlo.range_log_simulation import simulate_range_log

SIGMA, NU = 0.2, 4.0
#: The Fisher information of a location under Student-t (scale SIGMA, NU degrees of freedom).
W = (NU + 1) / ((NU + 3) * SIGMA**2)
T_NOISE = RangeNoise("student_t", SIGMA, nu=NU)

SCENARIO_YAML = """
name: student-t
bounds: {x: [0, 20], y: [0, 20]}
sensing_radius: 30.0
noise: {model: student_t, sigma: 0.2, nu: 4}
robots:
  - {name: a0, start: [1, 1], goal: [1, 1], anchor: true}
  - {name: a1, start: [19, 1], goal: [19, 1], anchor: true}
  - {name: a2, start: [19, 19], goal: [19, 19], anchor: true}
  - {name: a3, start: [1, 19], goal: [1, 19], anchor: true}
  - {name: r0, start: [5, 5], goal: [15, 5]}
  - {name: r1, start: [5, 15], goal: [15, 15]}
"""


@pytest.fixture(scope="module")
def scn() -> Scenario:
    return parse_scenario(SCENARIO_YAML)


def _traj(scn: Scenario, T: int) -> np.ndarray:
    """(n, T, d): every robot on a straight line from start to goal."""
    s = np.linspace(0.0, 1.0, T)[None, :, None]
    return scn.starts[:, None, :] * (1 - s) + scn.goals[:, None, :] * s


# ---------------------------------------------------------------------------------------------
# The scenario block


def test_the_noise_block_parses_round_trips_and_matches_the_estimator(scn):
    assert scn.noise == T_NOISE
    assert scn.noise.to_dict() == {"model": "student_t", "sigma": 0.2, "nu": 4.0}
    assert scn.range_model == RangeModel("student_t", 0.2, nu=4.0)
    assert parse_scenario(scn.to_yaml()) == scn
    data = yaml.safe_load(SCENARIO_YAML)
    data["estimator"] = {"nu": 8, "bias": 0.1}
    assert Scenario.from_dict(data).range_model == RangeModel("student_t", 0.2, 0.1, nu=8.0)
    data["estimator"] = {"model": "gaussian", "sigma": 0.3}  # another model drops nu
    assert Scenario.from_dict(data).range_model == RangeModel("gaussian", 0.3)


@pytest.mark.parametrize(
    ("block", "value", "field", "text"),
    [
        ("noise", {"model": "student_t", "sigma": 0.2}, "noise.nu", "required"),
        ("noise", {"model": "student_t", "nu": 0}, "noise.nu", "positive"),
        ("noise", {"model": "student_t", "nu": "four"}, "noise.nu", "expected a number"),
        ("noise", {"model": "gaussian", "nu": 4}, "noise.nu", "only model student_t"),
        ("noise", {"model": "student", "nu": 4}, "noise.model", "student_t"),
        ("noise", {"model": "student_t", "nu": 4, "sigma": 1e9}, "noise.sigma", "this world"),
        ("estimator", {"robust": "huber"}, "estimator.robust", "own robust loss"),
    ],
)
def test_bad_blocks_are_one_line_naming_the_field(block, value, field, text):
    data = yaml.safe_load(SCENARIO_YAML)
    data[block] = value
    with pytest.raises(ScenarioError) as info:
        Scenario.from_dict(data)
    assert info.value.field == field
    assert text in str(info.value) and "\n" not in str(info.value)


def test_draws_are_the_scale_times_standard_t():
    length = np.random.default_rng(0).uniform(0.5, 9.0, (5, 11))
    got = T_NOISE.sample(length, np.random.default_rng(7))
    want = length + SIGMA * np.random.default_rng(7).standard_t(NU, length.shape)
    np.testing.assert_array_equal(got, want)


# ---------------------------------------------------------------------------------------------
# The Fisher weight against the density and GTSAM's factor


def test_the_factor_loss_is_the_t_negative_log_likelihood_and_its_score_gives_the_weight():
    model = RangeModel("student_t", SIGMA, nu=NU)
    kernel = robust_kernel(model)
    assert kernel is not None
    t = scipy.stats.t(NU, scale=SIGMA)
    for r in (-1.3, -0.2, 0.05, 0.4, 2.5):
        e = r / SIGMA  # GTSAM applies the kernel to the whitened residual
        nll = -(t.logpdf(r) - t.logpdf(0.0))
        assert kernel.loss(e) - kernel.loss(0.0) == pytest.approx(nll, rel=1e-12)

    # Fisher information = E[psi(r)^2], psi = d loss / d r = weight(e) e / sigma (GTSAM's IRLS)
    def integrand(r: float) -> float:
        return float((kernel.weight(r / SIGMA) * (r / SIGMA) / SIGMA) ** 2 * t.pdf(r))

    info, _ = scipy.integrate.quad(integrand, -np.inf, np.inf, epsabs=0, epsrel=1e-10)
    assert info == pytest.approx(W, rel=1e-8)
    # and the same number from the density alone: E[(d/dr log f)^2]
    h = 1e-6
    score_sq = lambda r: ((t.logpdf(r + h) - t.logpdf(r - h)) / (2 * h)) ** 2 * t.pdf(r)  # noqa: E731
    assert scipy.integrate.quad(score_sq, -np.inf, np.inf)[0] == pytest.approx(W, rel=1e-6)
    np.testing.assert_array_equal(T_NOISE.fisher_weight(np.array([0.5, 3.0, 9.0])), [W, W, W])


# ---------------------------------------------------------------------------------------------
# The FIM


def test_fim_on_three_robots_is_the_hand_formula_and_gtsams_information():
    pos = np.array([[0.0, 0.0], [4.0, 0.0], [1.0, 3.0]])
    anchors = np.array([True, True, False])
    u0 = (pos[2] - pos[0]) / np.linalg.norm(pos[2] - pos[0])
    u1 = (pos[2] - pos[1]) / np.linalg.norm(pos[2] - pos[1])
    hand = (NU + 1) / ((NU + 3) * SIGMA**2) * (np.outer(u0, u0) + np.outer(u1, u1))
    np.testing.assert_allclose(fim_numpy(pos, anchors, 10.0, T_NOISE), hand, rtol=1e-14)
    np.testing.assert_allclose(fim_gtsam(pos, anchors, 10.0, T_NOISE), hand, rtol=1e-12)


def test_fim_of_a_random_network_equals_gtsam_and_the_batch_assembly():
    rng = np.random.default_rng(4)
    for d in (2, 3):
        pos = rng.uniform(0, 10, (9, d))
        anchors = np.arange(9) < d + 1
        f = fim_numpy(pos, anchors, 7.0, T_NOISE)
        np.testing.assert_allclose(f, fim_gtsam(pos, anchors, 7.0, T_NOISE), rtol=1e-9, atol=1e-9)
        np.testing.assert_array_equal(fim_batch(pos[None], anchors, 7.0, T_NOISE)[0], f)


def test_fim_is_the_covariance_of_the_t_graphs_gradient_at_the_truth():
    """E[g g^T] of the gradient of the t negative log-likelihood at the true positions (GTSAM's
    linearized Student-t factors, noisy ranges) is the FIM: the definition of the Fisher
    information, with GTSAM's factor as the oracle."""
    pos = np.array([[0.0, 0.0], [6.0, 0.0], [0.0, 6.0], [2.0, 2.5], [4.0, 3.0]])
    anchors = np.array([True, True, True, False, False])
    loc = Localizer.for_network(pos, anchors, 10.0, T_NOISE)
    truth = loc.start_values(pos)
    keys = [loc.keys[i] for i in np.flatnonzero(~anchors)]
    rng = np.random.default_rng(0)
    lengths = np.linalg.norm(pos[loc.pairs[:, 0]] - pos[loc.pairs[:, 1]], axis=1)
    draws = 4000
    outer = np.zeros((4, 4))
    for _ in range(draws):
        z = T_NOISE.sample(lengths, rng)
        grad = loc.graph(z).linearize(truth).gradientAtZero()
        g = np.concatenate([grad.at(k) for k in keys])
        outer += np.outer(g, g)
    want = fim_numpy(pos, anchors, 10.0, T_NOISE)
    np.testing.assert_allclose(outer / draws, want, rtol=0, atol=0.06 * np.abs(want).max())


# ---------------------------------------------------------------------------------------------
# The LC check


def test_checker_decisions_equal_brute_force_lambda_min():
    rng = np.random.default_rng(2)
    planned = np.vstack([[[0, 0], [8, 0], [0, 8]], rng.uniform(0, 8, (5, 2))])
    anchors = np.arange(8) < 3
    cands = rng.uniform(-2, 10, (300, 2))
    lam = np.array(
        [
            np.linalg.eigvalsh(
                fim_gtsam(np.vstack([planned, c]), np.r_[anchors, False], 6.0, T_NOISE)
            )[0]
            for c in cands
        ]
    )
    beta = float(np.median(lam[lam > 1e-6]))
    clear = np.abs(lam - beta) > 1e-9 * beta
    con = LocalizabilityConstraint(e_bound=beta)
    got = IncrementalLCChecker(planned, anchors, 6.0, T_NOISE, con).check(cands)
    np.testing.assert_array_equal(got[clear], (lam >= beta)[clear])
    assert 50 < got.sum() < 250
    # the Gaussian law with the same Fisher weight decides the same, a Gaussian of sigma does not
    same = RangeNoise("gaussian", SIGMA * math.sqrt((NU + 3) / (NU + 1)))
    np.testing.assert_array_equal(
        IncrementalLCChecker(planned, anchors, 6.0, same, con).check(cands)[clear], got[clear]
    )
    plain = IncrementalLCChecker(planned, anchors, 6.0, RangeNoise("gaussian", SIGMA), con)
    assert plain.check(cands).sum() > got.sum()


# ---------------------------------------------------------------------------------------------
# Monte Carlo evaluation


def test_monte_carlo_errors_follow_the_crlb_and_beat_least_squares():
    """Eight anchors around two robots: with many ranges per robot the maximum-likelihood
    estimate of the Student-t factors comes close to the CRLB, and least squares on the same
    draws (Gaussian factors of the t variance nu / (nu - 2) sigma^2) stays above it."""
    data = yaml.safe_load(SCENARIO_YAML)
    data["noise"]["sigma"] = 0.05
    ring = [[1, 1], [10, 0.5], [19, 1], [19.5, 10], [19, 19], [10, 19.5], [1, 19], [0.5, 10]]
    data["robots"] = [
        {"name": f"a{k}", "start": p, "goal": p, "anchor": True} for k, p in enumerate(ring)
    ] + [r for r in data["robots"] if not r.get("anchor")]
    scn = Scenario.from_dict(data)
    traj = _traj(scn, 3)
    ts = evaluate(scn, traj, trials=400, seed=1).timesteps
    assert (ts["n_localized"] == 400).all()
    ratio = ts["rms_error"] / ts["crlb"]
    assert ratio.between(0.9, 1.1).all(), ratio.tolist()
    ls = RangeModel("gaussian", 0.05 * math.sqrt(NU / (NU - 2)))
    worse = evaluate(scn, traj, trials=400, seed=1, range_model=ls).timesteps
    np.testing.assert_array_equal(worse["crlb"], ts["crlb"])  # the bound is the noise's
    ls_ratio = worse["rms_error"] / worse["crlb"]
    assert ls_ratio.mean() > 1.08 * ratio.mean(), (ls_ratio.tolist(), ratio.tolist())


def test_the_batched_solver_hands_student_t_to_gtsam(scn):
    traj = _traj(scn, 2)
    with pytest.warns(UserWarning, match="student_t"):
        fast = evaluate(scn, traj, trials=2, seed=3, solver="batched")
    pd.testing.assert_frame_equal(fast.errors, evaluate(scn, traj, trials=2, seed=3).errors)


# ---------------------------------------------------------------------------------------------
# Range logs


def test_range_log_localization_reaches_the_crlb(scn):
    traj = np.transpose(_traj(scn, 12), (1, 0, 2))
    ratios = []
    for seed in (0, 1, 2):
        ranges, anchors, truth = simulate_range_log(scn, traj, seed)
        res = localize_log(scn, ranges, anchors, truth=truth, marginals=False)
        assert res.summary["localized"] == 2 * 12
        ratios.append(res.summary["rmse_over_crlb"])
    assert 0.7 < np.mean(ratios) < 1.3, ratios


def test_cli_simulates_and_localizes_a_student_t_log(tmp_path, scn, capsys):
    plan = tmp_path / "plan"
    plan.mkdir()
    (plan / "scenario.yaml").write_text(scn.to_yaml())
    write_trajectories(plan / "trajectories.csv", scn.robot_names, _traj(scn, 6))
    log = tmp_path / "log"
    assert main(["simulate-ranges", str(plan), "--out", str(log), "--seed", "2"]) == 0
    assert json.loads((log / "summary.json").read_text())["noise"]["nu"] == 4.0
    out = tmp_path / "loc"
    argv = [
        "localize", "--scenario", str(log / "scenario.yaml"), "--ranges", str(log / "ranges.csv"),
        "--anchors", str(log / "anchors.csv"), "--truth", str(log / "truth.csv"),
        "--out", str(out), "-q",
    ]  # fmt: skip
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["range_model"]["model"] == "student_t" and summary["range_model"]["nu"] == 4.0
    assert summary["localized"] == 2 * 6 and summary["rmse_m"] < 0.5
    capsys.readouterr()
    assert main([*argv[:-3], "--out", str(tmp_path / "bad"), "--robust", "huber", "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: estimator.robust: "), err


def test_a_student_t_range_needs_the_matching_gtsam_factor():
    with pytest.raises(InputError):
        RangeModel("student_t", SIGMA)  # nu is required
    noise = gtsam_range_noise(RangeModel("student_t", SIGMA, nu=NU), SIGMA)
    assert isinstance(noise, gtsam.noiseModel.Robust)


def test_the_estimators_nu_is_its_own_and_a_bias_is_treated_as_for_gaussian_ranges(scn):
    traj = _traj(scn, 2)
    matched = evaluate(scn, traj, trials=3, seed=4)
    other = evaluate(scn, traj, trials=3, seed=4, range_model=RangeModel("student_t", 0.2, nu=1.0))
    assert not np.array_equal(matched.errors["error"], other.errors["error"])
    assert other.summary["range_model"]["nu"] == 1.0
    # a biased noise: the matched Monte Carlo estimator solves the nominal law, as for Gaussian
    # ranges (where a known bias is left to an estimator: block)
    data = yaml.safe_load(SCENARIO_YAML)
    for model in ("student_t", "gaussian"):
        data["noise"] = {"model": model, "sigma": 0.2, "bias": 0.5, "nu": NU}
        if model == "gaussian":
            del data["noise"]["nu"]
        biased = Scenario.from_dict(data)
        err = evaluate(biased, traj, trials=3, seed=4).errors["error"]
        assert err.mean() > 0.2  # the 0.5 m bias is not subtracted
