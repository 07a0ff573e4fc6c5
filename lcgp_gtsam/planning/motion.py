"""Inter-robot collisions along a timestep's motion, not only at the timesteps.

During one timestep every robot moves at constant velocity along a straight segment (a roadmap
edge, or no motion for a wait). Two robots collide when, at any instant of that step, their
centres are closer than twice the robot radius. With both motions linear in time the relative
position is linear too, so the closest approach has a closed form. This one check covers vertex
conflicts, edge swaps and crossing segments.
"""

from __future__ import annotations

import numpy as np


def closest_approach(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """Minimum distance over s in [0, 1] between a0 + s (a1 - a0) and b0 + s (b1 - b0).

    Float arrays broadcast against each other over their leading axes; the last axis is the
    coordinate axis.
    """
    p = a0 - b0
    v = (a1 - a0) - (b1 - b0)
    vv = (v * v).sum(-1)
    pv = (p * v).sum(-1)
    moving = vv > 0
    s = np.zeros_like(vv)
    np.divide(-pv, vv, out=s, where=moving)
    np.clip(s, 0.0, 1.0, out=s)
    closest = p + s[..., None] * v
    return np.sqrt((closest * closest).sum(-1))


def motions_clear(
    start: np.ndarray,
    ends: np.ndarray,
    others_from: np.ndarray,
    others_to: np.ndarray,
    min_separation: float,
) -> np.ndarray:
    """For one robot leaving ``start`` toward each of ``ends`` (k, d), whether every such move
    keeps ``min_separation`` from all other robots moving others_from[j] -> others_to[j]."""
    if len(others_from) == 0:
        return np.ones(len(ends), dtype=bool)
    dist = closest_approach(
        start[None, None, :], ends[:, None, :], others_from[None, :, :], others_to[None, :, :]
    )
    return np.all(dist >= min_separation, axis=1)
