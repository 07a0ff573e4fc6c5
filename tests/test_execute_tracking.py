"""The tracking controller of closed-loop execution, against its own control law and against
the deviation model of :mod:`lcgp_gtsam.model.tracking`; the Wilson interval of fractions."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.stats

from lcgp_gtsam import execute, fim_gtsam
from lcgp_gtsam.model.tracking import best_tracking_gain, tracking_variance_profile
from lcgp_gtsam.montecarlo.metrics import fraction_ci, nonnegative_ci, wilson_interval
from tests.test_execute import safe_plan, tiny_scenario


def test_tracking_commands_the_planned_step_plus_gain_times_the_estimated_deviation():
    sc = tiny_scenario(sigma=0.25)
    plan = safe_plan()
    g = 0.3
    res = execute(sc, plan, runs=2, seed=4, controller="tracking", gain=g, motion_noise=0.0)
    assert res.summary["settings"]["gain"] == g
    na = np.flatnonzero(~sc.anchors)
    for rec in res.records:
        p = rec.planned[:, na]
        x, b = rec.true[:, na], rec.belief[:, na]
        command = (p[1:] - p[:-1]) + g * (p[:-1] - b[:-1])
        assert np.linalg.norm(command, axis=2).max() < 2.0  # never clipped here
        np.testing.assert_allclose(x[1:] - x[:-1], command, atol=1e-12)
        assert np.abs(x - p).max() > 0.01  # the estimates are noisy: it does stray


def test_exact_estimates_follow_the_plan_up_to_the_motion_noise():
    sc = tiny_scenario(sigma=1e-5)
    plan = safe_plan()
    res = execute(sc, plan, runs=200, seed=1, controller="tracking", gain=0.5, motion_noise=0.05)
    na = np.flatnonzero(~sc.anchors)
    dev = np.stack([rec.true[:, na] - rec.planned[:, na] for rec in res.records])  # (R, T, m, d)
    # d_{t+1} = (1 - g) d_t + n_t: variance q (1 - (1 - g)^(2t)) / (1 - (1 - g)^2)
    q, a = 0.05**2, 0.25
    t = np.arange(dev.shape[1])
    expected = q * (1 - a**t) / (1 - a)
    measured = dev.var(axis=(0, 2, 3))
    np.testing.assert_allclose(measured[1:], expected[1:], rtol=0.25)
    assert measured[0] == 0.0


@pytest.mark.parametrize("gain", [1.0, 0.35])
def test_deviation_variance_matches_the_tracking_model(gain):
    """Many runs of a two-robot plan: the per-axis deviation variance at every timestep is the
    model's recursion driven by the CRLB variances at the planned positions (GTSAM's FIM)."""
    sc = tiny_scenario(sigma=0.1)
    plan = safe_plan()
    runs = 400
    res = execute(
        sc,
        plan,
        runs=runs,
        seed=11,
        controller="tracking",
        gain=gain,
        motion_noise=0.05,
    )
    anchors = sc.anchors
    na = np.flatnonzero(~anchors)
    inv = [
        np.linalg.inv(fim_gtsam(plan[:, t], anchors, sc.sensing_radius, sc.noise))
        for t in range(plan.shape[1])
    ]
    dev = np.stack([rec.true - rec.planned for rec in res.records])  # (R, T, n, d)
    for k, i in enumerate(na):
        for axis in range(2):
            var_est = np.array([m[2 * k + axis, 2 * k + axis] for m in inv])
            model = tracking_variance_profile(np.sqrt(var_est), gain, 0.05)
            measured = dev[:, :, i, axis].var(axis=0)
            # a sample variance of R runs has a relative standard error of sqrt(2 / R): each
            # timestep within 4 of them, their mean (over T - 1 timesteps, correlated in
            # time) within 4 / sqrt(2) of them
            se = np.sqrt(2.0 / runs)
            np.testing.assert_allclose(measured[1:], model[1:], rtol=4 * se)
            assert np.mean(measured[1:] / model[1:]) == pytest.approx(1.0, abs=4 * se / np.sqrt(2))


def test_default_gain_is_the_best_gain_of_the_median_crlb_sigma():
    sc = tiny_scenario(sigma=0.25)
    plan = safe_plan()
    res = execute(sc, plan, runs=1, controller="tracking", motion_noise=0.05)
    cfg = res.summary["settings"]
    sigmas = []
    for t in range(plan.shape[1]):
        inv = np.linalg.inv(fim_gtsam(plan[:, t], sc.anchors, sc.sensing_radius, sc.noise))
        for k in range(2):
            sigmas.append(np.sqrt(np.trace(inv[2 * k : 2 * k + 2, 2 * k : 2 * k + 2]) / 2))
    assert cfg["gain_sigma"] == pytest.approx(float(np.median(sigmas)), rel=1e-6)
    assert cfg["gain"] == pytest.approx(best_tracking_gain(float(np.median(sigmas)), 0.05))
    assert 0 < cfg["gain"] < 1
    isam = execute(sc, plan, runs=1, controller="tracking", estimator="isam2")
    assert isam.summary["settings"]["gain"] == 1.0
    waypoint = execute(sc, plan, runs=1)
    assert waypoint.summary["settings"]["gain"] is None


def test_wilson_interval_hand_values():
    low, high = wilson_interval(0.0, 100)
    assert low == 0.0 and high == pytest.approx(1.96**2 / (100 + 1.96**2), rel=1e-3)
    low, high = wilson_interval(0.5, 10)
    assert (low, high) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson_interval(1.0, 20)[1] == 1.0
    ci = fraction_ci(np.array([1.0] * 9 + [0.0]))
    assert 0.0 <= ci["ci95_low"] < 0.9 < ci["ci95_high"] <= 1.0
    with pytest.raises(ValueError):
        fraction_ci(np.array([0.5, 1.5]))


def test_a_count_interval_stops_at_zero_and_keeps_its_upper_end():
    # one collision in 100 runs: the t-interval 0.01 -+ t_{0.975,99} * 0.1 / 10 reaches below 0
    values = np.array([0.0] * 99 + [1.0])
    half = scipy.stats.t.ppf(0.975, 99) * np.std(values, ddof=1) / 10
    ci = nonnegative_ci(values)
    assert 0.01 - half < 0.0
    assert ci["ci95_low"] == 0.0 and ci["ci95_high"] == pytest.approx(0.01 + half)
    wide = nonnegative_ci(np.array([4.0, 5.0, 6.0]))  # far from 0: the plain t-interval
    assert wide["ci95_low"] == pytest.approx(5.0 - scipy.stats.t.ppf(0.975, 2) / np.sqrt(3))
    with pytest.raises(ValueError):
        nonnegative_ci(np.array([1.0, -0.5]))


def test_execution_summary_gives_fractions_wilson_intervals():
    sc = tiny_scenario(sigma=1e-4)
    res = execute(sc, safe_plan(), runs=3, motion_noise=0.0)
    st = res.summary["statistics"]["safe"]
    assert st["mean"] == 1.0 and st["ci95_high"] == 1.0
    assert st["ci95_low"] == pytest.approx(wilson_interval(1.0, 3)[0])
    assert st["ci95_low"] < 0.5  # three runs say little, unlike a zero-width t-interval


def test_a_risk_plan_for_the_tracking_controller_is_executed_at_the_gain_it_assumes(tmp_path):
    """A plan made with a risk bound for the tracking controller records the gain its margins
    assume; execute (API and CLI) uses that gain unless one is given."""
    import json

    from lcgp_gtsam import plan as make_plan
    from lcgp_gtsam.cli.main import main
    from lcgp_gtsam.io.plan_dir import write_plan

    sc = tiny_scenario(sigma=0.05)
    planned = make_plan(sc, "lcgp", risk=0.01, controller="tracking")
    assumed = planned.info["risk"]["gain"]
    own = execute(sc, planned.trajectories, runs=1, controller="tracking")
    assert own.summary["settings"]["gain"] != pytest.approx(assumed)  # the plan-free default
    res = execute(sc, planned, runs=1, controller="tracking")
    assert res.summary["settings"]["gain"] == pytest.approx(assumed)
    given = execute(sc, planned, runs=1, controller="tracking", gain=0.4)
    assert given.summary["settings"]["gain"] == 0.4
    write_plan(tmp_path / "plan", planned)
    out = tmp_path / "ex"
    argv = ["execute", str(tmp_path / "plan"), "--runs", "1", "--controller", "tracking"]
    assert main([*argv, "--out", str(out), "-q"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["settings"]["gain"] == pytest.approx(assumed)
