"""The tracking controller's default gain for a plan.

The gain that minimises the steady deviation from the plan depends on how noisy the estimates
are (:func:`lcgp_gtsam.model.tracking.best_tracking_gain`). The default takes one typical
per-axis estimation sigma of the plan: the median, over the non-anchors and the timesteps of
the plan, of ``sqrt(trace(C_i,t) / d)``, with ``C_i,t`` robot i's block of the CRLB of the
planned network at timestep t (:func:`lcgp_gtsam.estimation.predicted_covariance.crlb_blocks`,
the snapshot estimator's bound; timesteps whose network is singular are left out).

For the ``isam2`` estimator the default gain is 1. The tracking model assumes estimation errors
that are independent from one timestep to the next, which a filter fusing odometry does not
have: its errors are correlated in time, so a gain below 1 averages them down less than the
model says. With gain 1 the deviation is ``-e_t + n_t`` whatever the correlation, and the
filter itself already averages the ranges of past timesteps.

A plan made with a risk bound for the tracking controller records the gain its margins assume
(:func:`planned_gain`); executing it with the tracking controller uses that gain unless one
is given, so that the team moves as the margins were computed for.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lcgp_gtsam.estimation.predicted_covariance import crlb_blocks
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.model.tracking import best_tracking_gain


def typical_estimate_sigma(scenario: Scenario, trajectories: np.ndarray) -> float:
    """Median per-axis CRLB sigma (m) of the non-anchors along (n, T, d) ``trajectories``
    (NaN when no timestep's network is localizable)."""
    traj = np.asarray(trajectories, dtype=float)
    anchors = scenario.anchors
    na = np.flatnonzero(~anchors)
    d = traj.shape[2]
    values: list[np.ndarray] = []
    for t in range(traj.shape[1]):
        blocks = crlb_blocks(traj[:, t], anchors, scenario.sensing_radius, scenario.noise)[na]
        per_axis = np.trace(blocks, axis1=1, axis2=2) / d
        if np.all(np.isfinite(per_axis)):
            values.append(np.sqrt(np.maximum(per_axis, 0.0)))
    if not values:
        return float("nan")
    return float(np.median(np.concatenate(values)))


def default_gain(
    scenario: Scenario, trajectories: np.ndarray, estimator: str, motion_noise: float
) -> tuple[float, float | None]:
    """(the tracking gain, the typical sigma it was chosen for; None when not from a sigma).

    snapshot: :func:`best_tracking_gain` of :func:`typical_estimate_sigma` and the motion
    noise (1 when the plan is never localizable or the motion is exact: the model's best gain
    then tends to 0, i.e. no feedback at all); isam2: 1 (see the module docstring).
    """
    if estimator != "snapshot":
        return 1.0, None
    sigma = typical_estimate_sigma(scenario, trajectories)
    if not np.isfinite(sigma) or motion_noise <= 0.0:
        return 1.0, sigma if np.isfinite(sigma) else None
    return best_tracking_gain(sigma, motion_noise), sigma


def planned_gain(risk: Any) -> float | None:
    """The tracking gain a risk plan's margins assume (a plan's ``info["risk"]``, plan.json's
    ``risk``: its ``controller`` "tracking" and its ``gain`` in (0, 1]), else None."""
    if not isinstance(risk, dict) or risk.get("controller") != "tracking":
        return None
    gain = risk.get("gain")
    if isinstance(gain, bool) or not isinstance(gain, int | float):
        return None
    return float(gain) if 0.0 < gain <= 1.0 else None
