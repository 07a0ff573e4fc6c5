"""Odometry simulation: each robot's measured world-frame displacement between timesteps.

A trial's odometry is the true displacement ``x[t+1] - x[t]`` of every non-anchor plus
independent Gaussian noise of ``sigma`` metres per axis per step. The default sigma,
:data:`DEFAULT_ODOMETRY_SIGMA`, is a few percent of the longest roadmap move (the bundled
scenarios' ``max_edge``), the drift range of wheel odometry or visual-inertial odometry over one
step, and below the range noise, so fusing odometry matters without making the ranges useless.
The noise is drawn in the world frame (the smoother's ``BetweenFactorPoint2/3`` takes the
displacement in the world frame): heading errors are not modelled.
"""

from __future__ import annotations

import math

import numpy as np

from lcgp_gtsam.errors import InputError

#: Standard deviation (m) per axis per step of simulated odometry.
DEFAULT_ODOMETRY_SIGMA = 0.1


def check_odometry_sigma(sigma: object) -> float:
    """``sigma`` as a positive finite float, or ``InputError`` naming ``odometry_sigma``."""
    if isinstance(sigma, bool) or not isinstance(sigma, int | float | np.integer | np.floating):
        raise InputError("odometry_sigma", f"must be a number, got {type(sigma).__name__}")
    s = float(sigma)
    if not (math.isfinite(s) and s > 0):
        raise InputError("odometry_sigma", f"must be a positive number, got {sigma!r}")
    return s


def true_displacements(positions: np.ndarray) -> np.ndarray:
    """(T-1, n, d) displacement of every robot from t to t+1 of (T, n, d) positions."""
    pos = np.asarray(positions, dtype=float)
    return pos[1:] - pos[:-1]


def simulate_odometry(
    positions: np.ndarray,
    anchors: np.ndarray,
    sigma: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Noisy odometry (T-1, n, d) of the non-anchors of (T, n, d) true ``positions``.

    One ``rng.standard_normal((T-1, m, d))`` draw for the m non-anchors in index order, times
    ``sigma``, added to the true displacements; anchors' rows are NaN (they know where they are).
    """
    pos = np.asarray(positions, dtype=float)
    T, n, d = pos.shape
    na = np.flatnonzero(~np.asarray(anchors, dtype=bool))
    out = np.full((max(T - 1, 0), n, d), np.nan)
    noise = rng.standard_normal((max(T - 1, 0), na.shape[0], d)) * float(sigma)
    out[:, na] = true_displacements(pos)[:, na] + noise
    return out
