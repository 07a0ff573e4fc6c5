"""The deviation model and the risk certificate against direct simulation of the closed loop.

Every expected value is computed independently: deviations are simulated run by run from
Gaussian estimation errors (independent in time for the snapshot estimator, fully correlated
as the worst case of a filter), the filter's steady state is iterated with the general
covariance recursion, and the certificate is checked against the collision and intrusion
frequency of simulated executions of a plan, with the CRLB of GTSAM's FIM as the estimator's
covariance.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.fim import fim_gtsam
from lcgp_gtsam.estimation.predicted_covariance import filter_covariance_profile
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.model.tracking import tracking_variance_profile
from lcgp_gtsam.model.world import World
from lcgp_gtsam.planning.risk_certificate import certify
from lcgp_gtsam.planning.risk_deviation import DeviationModel, steady_filter_sigma

SIGMA = np.array([0.3, 0.5, 0.2, 0.8, 0.4, 0.3, 0.6, 0.25])


def simulate_worst_axis_std(
    sigma: np.ndarray, gain: float, motion: float, correlated: bool, runs: int, seed: int
) -> np.ndarray:
    """Std of one axis of d_t over simulated robots: d_(t+1) = (1 - g) d_t - g e_t + n_t,
    e_t = sigma_t z_t with z_t fresh per timestep or one z for the whole run."""
    rng = np.random.default_rng(seed)
    z_run = rng.standard_normal(runs)
    d = np.zeros(runs)
    out = np.zeros(len(sigma))
    for t in range(1, len(sigma)):
        z = z_run if correlated else rng.standard_normal(runs)
        d = (1.0 - gain) * d - gain * sigma[t - 1] * z + motion * rng.standard_normal(runs)
        out[t] = d.std()
    return out


@pytest.mark.parametrize("gain", [1.0, 0.4])
def test_snapshot_profile_is_the_simulated_deviation(gain):
    model = DeviationModel("snapshot", "tracking", gain, 0.05)
    bound = model.profile(SIGMA)
    sim = simulate_worst_axis_std(SIGMA, gain, 0.05, False, 40_000, 1)
    np.testing.assert_allclose(bound[1:], sim[1:], rtol=0.03)
    assert bound[0] == 0.0
    np.testing.assert_allclose(bound**2, tracking_variance_profile(SIGMA, gain, 0.05), rtol=1e-12)


@pytest.mark.parametrize("gain", [1.0, 0.4])
def test_isam2_profile_bounds_fully_correlated_errors_and_is_tight_without_motion_noise(gain):
    model = DeviationModel("isam2", "tracking", gain, 0.0)
    bound = model.profile(SIGMA)
    sim = simulate_worst_axis_std(SIGMA, gain, 0.0, True, 40_000, 2)
    # perfectly correlated errors are the worst case of the triangle inequality: equality
    np.testing.assert_allclose(bound[1:], sim[1:], rtol=0.03)
    # with motion noise and correlated errors the bound still holds
    noisy = DeviationModel("isam2", "tracking", gain, 0.1).profile(SIGMA)
    sim = simulate_worst_axis_std(SIGMA, gain, 0.1, True, 40_000, 3)
    assert np.all(noisy[1:] >= sim[1:] * 0.98)
    # and independent errors are below it too (a smaller gain averages them)
    sim = simulate_worst_axis_std(SIGMA, gain, 0.1, False, 40_000, 4)
    assert np.all(noisy[1:] >= sim[1:] * 0.98)


@pytest.mark.parametrize("gain", [1.0, 0.4])
def test_a_plan_from_estimates_bounds_the_deviation_of_a_start_off_by_its_estimation_error(gain):
    # the plan starts at the estimate x_0 + e_0: the true deviation at t = 0 is -e_0, and the
    # tracking controller sees no deviation at t = 0, so d_1 = d_0 + n_0
    rng = np.random.default_rng(5)
    runs = 40_000
    e0 = SIGMA[0] * rng.standard_normal(runs)
    d = -e0
    sim = [d.std()]
    for t in range(1, len(SIGMA)):
        e = -d if t == 1 else SIGMA[t - 1] * rng.standard_normal(runs)
        d = (1.0 - gain) * d - gain * e + 0.05 * rng.standard_normal(runs)
        sim.append(d.std())
    model = DeviationModel("snapshot", "tracking", gain, 0.05, start_sigma=float(SIGMA[0]))
    bound = model.profile(SIGMA)
    assert bound[0] == pytest.approx(SIGMA[0])
    assert np.all(bound >= np.array(sim) * 0.98)
    # starting at the start (no deviation) is bounded by less
    plain = DeviationModel("snapshot", "tracking", gain, 0.05).profile(SIGMA)
    assert np.all(plain <= bound)
    if gain < 1.0:  # the start's deviation fades as (1 - g)^t; the bound is its first step
        assert bound[1] == pytest.approx(math.hypot(gain * SIGMA[0], 0.05) + 0.6 * SIGMA[0])
        assert sim[1] == pytest.approx(math.hypot(SIGMA[0], 0.05), rel=0.03)
    # the search's per-state sigma carries the same term
    np.testing.assert_allclose(
        model.search_sigma(np.array([0.3]), 3),
        DeviationModel("snapshot", "tracking", gain, 0.05).search_sigma(np.array([0.3]), 3)
        + SIGMA[0] * (1.0 - gain) ** 3,
    )
    with pytest.raises(InputError, match="start_sigma"):
        DeviationModel(start_sigma=-0.1)


def test_search_sigma_is_the_profile_of_a_constant_sigma():
    model = DeviationModel("snapshot", "tracking", 0.3, 0.05)
    for t in (0, 1, 2, 7):
        s = np.array([0.2, 0.45])
        expected = [model.profile(np.full(t + 1, v))[t] for v in s]
        np.testing.assert_allclose(model.search_sigma(s, t), expected, rtol=1e-12)
    # a history of another sigma
    s = np.array([0.2])
    seq = np.array([0.6, 0.6, 0.6, 0.2])
    np.testing.assert_allclose(
        model.search_sigma(s, 4, history_sigma=0.6),
        model.profile(np.append(seq, 0.0))[4],
        rtol=1e-12,
    )


def test_steady_filter_sigma_is_the_limit_of_the_filter_recursion():
    for s, odo in ((0.3, 0.1), (1.2, 0.05), (0.1, 0.5)):
        fims = np.repeat(np.eye(2)[None] / s**2, 400, axis=0)
        cov = filter_covariance_profile(fims, odo**2)
        expected = math.sqrt(cov[-1, 0, 0])
        assert steady_filter_sigma(np.array([s]), odo)[0] == pytest.approx(expected, rel=1e-9)
        assert expected < s  # odometry only adds information


def test_a_waypoint_controller_with_another_gain_is_refused():
    with pytest.raises(InputError, match="gain"):
        DeviationModel("snapshot", "waypoint", 0.5)
    with pytest.raises(InputError, match="risk_estimator"):
        DeviationModel("smoother")


# -- the certificate against simulated executions ------------------------------------------


def passing_team() -> tuple[Scenario, np.ndarray]:
    """Three anchors and two non-anchors: n0 passes a disc 0.35 m beyond its radius, n1 passes
    n0 0.3 m beyond 2r; 6 timesteps."""
    sc = Scenario.from_dict(
        {
            "name": "pass",
            "bounds": {"x": [-2, 12], "y": [-6, 6]},
            "robots": [
                {"name": "a0", "start": [0, 3], "goal": [0, 3], "anchor": True},
                {"name": "a1", "start": [10, 3], "goal": [10, 3], "anchor": True},
                {"name": "a2", "start": [5, -4], "goal": [5, -4], "anchor": True},
                {"name": "n0", "start": [0, 0], "goal": [10, 0]},
                {"name": "n1", "start": [10, -0.7], "goal": [0, -0.7]},
            ],
            "obstacles": [{"circle": {"center": [5, 1.55], "radius": 1.0}}],
            "sensing_radius": 12.0,
            "noise": {"model": "gaussian", "sigma": 0.15},
        }
    )
    t = np.linspace(0.0, 1.0, 6)[:, None]
    traj = np.stack(
        [sc.starts[i] + t * (sc.goals[i] - sc.starts[i]) for i in range(len(sc.robots))]
    )
    return sc, traj


def simulated_failure_rate(sc: Scenario, traj: np.ndarray, gain: float, runs: int) -> float:
    """Fraction of runs with a collision or an intrusion at a timestep or along a motion: the
    robots track the plan from estimates with the CRLB of GTSAM's FIM as covariance."""
    rng = np.random.default_rng(7)
    _, T, d = traj.shape
    free = np.flatnonzero(~sc.anchors)
    chol = []
    for t in range(T):
        cov = np.linalg.inv(fim_gtsam(traj[:, t], sc.anchors, sc.sensing_radius, sc.noise))
        chol.append(np.linalg.cholesky(cov))
    r = sc.robot_radius
    centre, radius = np.array([5.0, 1.55]), 1.0
    x = np.repeat(traj[None, :, 0], runs, axis=0)  # (runs, n, d)
    failed = np.zeros(runs, dtype=bool)
    for t in range(T - 1):
        err = (rng.standard_normal((runs, len(free) * d)) @ chol[t].T).reshape(runs, -1, d)
        step = traj[:, t + 1] - traj[:, t]
        new = x + step[None]
        new[:, free] += gain * (traj[None, free, t] - (x[:, free] + err))
        new[:, free] += 0.05 * rng.standard_normal((runs, len(free), d))
        for s in np.linspace(0.0, 1.0, 21):
            p = (1 - s) * x + s * new
            failed |= np.linalg.norm(p[:, 3] - centre, axis=1) < radius + r
            failed |= np.linalg.norm(p[:, 3] - p[:, 4], axis=1) < 2 * r
        x = new
    return float(failed.mean())


@pytest.mark.parametrize("gain", [1.0, 0.5])
def test_certificate_bounds_the_simulated_collision_and_intrusion_rate(gain):
    sc, traj = passing_team()
    controller = "waypoint" if gain == 1.0 else "tracking"
    model = DeviationModel("snapshot", controller, gain, 0.05)
    cert = certify(sc, World.from_scenario(sc), traj, model)
    rate = simulated_failure_rate(sc, traj, gain, 20_000)
    # a plan that fails sometimes, so the bound is tested, and a bound below 1
    assert 0.002 < rate <= cert.total < 1.0
    assert {g["kind"] for g in cert.groups} == {"obstacle", "separation"}
    # the deviation bounds are the profile of GTSAM's worst-axis CRLB sigmas
    sig = np.zeros((5, traj.shape[1]))
    for t in range(traj.shape[1]):
        cov = np.linalg.inv(fim_gtsam(traj[:, t], sc.anchors, sc.sensing_radius, sc.noise))
        for k, i in enumerate((3, 4)):
            sig[i, t] = math.sqrt(np.linalg.eigvalsh(cov[2 * k : 2 * k + 2, 2 * k : 2 * k + 2])[-1])
    expected = model.profile(sig)
    expected[sc.anchors] = 0.0  # anchors know their positions
    np.testing.assert_allclose(cert.deviation, expected, rtol=1e-9, atol=1e-12)
