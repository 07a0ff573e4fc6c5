"""The tracking deviation model against a direct simulation of the closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.model.tracking import (
    best_tracking_gain,
    steady_tracking_variance,
    tracking_variance_profile,
)


def _simulate(sigma: np.ndarray, gain: float, motion: float, runs: int, seed: int) -> np.ndarray:
    """Per-timestep variance of x - p over many simulated robots that track a zig-zag plan."""
    rng = np.random.default_rng(seed)
    t_len = sigma.shape[0]
    plan = np.cumsum(rng.uniform(-1.0, 1.0, size=t_len))
    x = np.full(runs, plan[0])
    dev = np.empty((t_len, runs))
    for t in range(t_len):
        dev[t] = x - plan[t]
        if t == t_len - 1:
            break
        estimate = x + rng.standard_normal(runs) * sigma[t]
        command = (plan[t + 1] - plan[t]) + gain * (plan[t] - estimate)
        x = x + command + rng.standard_normal(runs) * motion
    return dev.var(axis=1)


@pytest.mark.parametrize("gain", [1.0, 0.5, 0.15])
def test_the_variance_profile_matches_a_simulated_team(gain: float) -> None:
    sigma = np.concatenate([np.full(10, 0.3), np.full(10, 0.6), np.full(10, 0.1)])
    model = tracking_variance_profile(sigma, gain, 0.05)
    measured = _simulate(sigma, gain, 0.05, runs=200_000, seed=7)
    np.testing.assert_allclose(measured[1:], model[1:], rtol=0.02)
    assert model[0] == 0.0


def test_the_profile_settles_at_the_steady_variance() -> None:
    v = tracking_variance_profile(np.full(400, 0.3), 0.2, 0.05)
    assert v[-1] == pytest.approx(steady_tracking_variance(0.3, 0.2, 0.05), rel=1e-9)


def test_gain_one_is_the_waypoint_controller() -> None:
    assert steady_tracking_variance(0.3, 1.0, 0.05) == pytest.approx(0.3**2 + 0.05**2)


def test_the_best_gain_minimises_the_steady_variance() -> None:
    grid = np.linspace(1e-3, 1.0, 20_001)
    values = [steady_tracking_variance(0.3, g, 0.05) for g in grid]
    brute = grid[int(np.argmin(values))]
    best = best_tracking_gain(0.3, 0.05)
    assert best == pytest.approx(brute, abs=1e-4)
    assert steady_tracking_variance(0.3, best, 0.05) < steady_tracking_variance(0.3, 1.0, 0.05)
    assert best_tracking_gain(0.0, 0.05) == 1.0
    assert 0.999 < best_tracking_gain(0.01, 0.5) < 1.0


@pytest.mark.parametrize("gain", [0.0, -0.1, 1.5, float("nan")])
def test_a_gain_outside_the_unit_interval_is_refused(gain: float) -> None:
    with pytest.raises(InputError, match=r"^gain: "):
        steady_tracking_variance(0.3, gain, 0.05)


def test_noisy_estimates_without_motion_noise_have_no_best_gain() -> None:
    with pytest.raises(InputError, match=r"^motion_sigma: "):
        best_tracking_gain(0.3, 0.0)
