"""Estimator settings that make the problem numerically degenerate, refused before solving.

An odometry sigma many orders of magnitude below the ranges' sigma weights the odometry
factors by ``(sigma_range / sigma_odometry)^2`` more than the ranges: the Gauss-Newton system
is then so badly conditioned that Levenberg-Marquardt cannot take a step (it stops at its
start after no iteration, and a start at the truth reports a zero error). Below
:data:`MIN_ODOMETRY_SIGMA_RATIO` times the range sigma such a setting is an input error.
"""

from __future__ import annotations

import math

import numpy as np

from lcgp_gtsam.errors import InputError

__all__ = ["MIN_ODOMETRY_SIGMA_RATIO", "check_odometry_sigma_scale"]

#: Smallest odometry sigma, as a fraction of the smallest range sigma (a condition number of
#: the weights' ratio squared, 1e8, that double precision solves reliably).
MIN_ODOMETRY_SIGMA_RATIO = 1.0e-4


def check_odometry_sigma_scale(
    odometry_sigma: float | np.ndarray, range_sigmas: np.ndarray, fld: str = "odometry_sigma"
) -> None:
    """``InputError`` naming ``fld`` when the smallest odometry sigma is below
    :data:`MIN_ODOMETRY_SIGMA_RATIO` times the smallest of the (finite, positive) range
    sigmas."""
    odo = np.asarray(odometry_sigma, dtype=float)
    odo = odo[np.isfinite(odo)]
    sig = np.asarray(range_sigmas, dtype=float).reshape(-1)
    sig = sig[np.isfinite(sig) & (sig > 0)]
    if odo.size == 0 or sig.size == 0:
        return
    smallest, scale = float(odo.min()), float(sig.min())
    floor = MIN_ODOMETRY_SIGMA_RATIO * scale
    if smallest < floor and not math.isclose(smallest, floor):
        raise InputError(
            fld,
            f"{smallest:g} m is below {MIN_ODOMETRY_SIGMA_RATIO:g} x the range sigma "
            f"({scale:g} m): the problem is numerically degenerate (the solver cannot move "
            f"from its start); use at least {floor:g} m",
        )
