"""How far a robot that tracks its plan from noisy estimates strays from it.

A non-anchor robot follows planned positions ``p_t``. At timestep t it knows its position only
through an estimate ``x_t + e_t``, and it commands the planned displacement plus a correction
toward the plan, proportional to the estimated deviation:

    u_t = (p_{t+1} - p_t) + g (p_t - (x_t + e_t)),     x_{t+1} = x_t + u_t + n_t,

with gain ``0 < g <= 1`` and motion noise ``n_t``. The deviation ``d_t = x_t - p_t`` then obeys

    d_{t+1} = (1 - g) d_t - g e_t + n_t.

Per axis, with estimation errors of variance ``s_t^2`` that are independent from one timestep
to the next (a snapshot estimator solves every timestep from fresh ranges) and motion noise of
variance ``q``, the deviation's variance follows

    v_{t+1} = (1 - g)^2 v_t + g^2 s_t^2 + q,

and settles, for a constant ``s``, at ``v = (g^2 s^2 + q) / (g (2 - g))``. The gain ``g = 1``
is the waypoint controller (command the step from the estimate to the next waypoint): the
robot then strays by a full estimation error, ``v = s^2 + q``. A smaller gain averages the
estimation errors of several timesteps at the price of letting motion noise drift longer; the
steady variance is least at the positive root of ``s^2 g^2 + q g - q = 0``.

Estimation errors that are correlated in time (a filter or smoother fusing odometry) break the
independence assumption, and the recursion then underestimates the deviation for ``g < 1``.
With ``g = 1`` it holds whatever the correlation: ``d_{t+1} = -e_t + n_t``, so
``v_{t+1} = s_t^2 + q``.
"""

from __future__ import annotations

import math

import numpy as np

from lcgp_gtsam.errors import InputError


def _check_gain(gain: float) -> float:
    g = float(gain)
    if not math.isfinite(g) or not 0.0 < g <= 1.0:
        raise InputError("gain", f"must be in (0, 1], got {gain!r}")
    return g


def _check_variance(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0.0:
        raise InputError(name, f"must be a finite number >= 0, got {value!r}")
    return v


def steady_tracking_variance(estimate_sigma: float, gain: float, motion_sigma: float) -> float:
    """Per-axis variance of the deviation from the plan once it has settled (m^2)."""
    g = _check_gain(gain)
    s2 = _check_variance("estimate_sigma", estimate_sigma) ** 2
    q = _check_variance("motion_sigma", motion_sigma) ** 2
    return (g * g * s2 + q) / (g * (2.0 - g))


def tracking_variance_profile(
    estimate_sigma: np.ndarray | list[float],
    gain: float,
    motion_sigma: float,
    initial_variance: float = 0.0,
) -> np.ndarray:
    """Per-axis deviation variance at every timestep along a plan (m^2).

    ``estimate_sigma[t]`` is the per-axis estimation sigma at timestep t; the result ``v`` has
    the same length, with ``v[0] = initial_variance`` and ``v[t+1]`` from the recursion of the
    module docstring driven by ``estimate_sigma[t]``.
    """
    g = _check_gain(gain)
    q = _check_variance("motion_sigma", motion_sigma) ** 2
    s = np.asarray(estimate_sigma, dtype=float)
    if s.ndim != 1 or not np.all(np.isfinite(s)) or np.any(s < 0):
        raise InputError("estimate_sigma", "must be a 1-D array of finite numbers >= 0")
    v = np.empty(s.shape[0], dtype=float)
    if v.shape[0] == 0:
        return v
    v[0] = _check_variance("initial_variance", initial_variance)
    a = (1.0 - g) ** 2
    for t in range(v.shape[0] - 1):
        v[t + 1] = a * v[t] + g * g * s[t] * s[t] + q
    return v


def best_tracking_gain(estimate_sigma: float, motion_sigma: float) -> float:
    """The gain in (0, 1] with the least steady deviation variance.

    The positive root of ``s^2 g^2 + q g - q = 0`` (1 when the estimates are exact).
    """
    s2 = _check_variance("estimate_sigma", estimate_sigma) ** 2
    q = _check_variance("motion_sigma", motion_sigma) ** 2
    if s2 == 0.0:
        return 1.0
    if q == 0.0:
        raise InputError(
            "motion_sigma", "must be > 0 when the estimates are noisy (the best gain tends to 0)"
        )
    g = (-q + math.sqrt(q * q + 4.0 * s2 * q)) / (2.0 * s2)
    return min(1.0, g)
