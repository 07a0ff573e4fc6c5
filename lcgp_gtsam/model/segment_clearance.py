"""Distance of straight segments to disc obstacles, compiled.

A closed-loop run has a few thousand robot steps and a scenario up to a few hundred discs;
the (segment, disc) distance matrix in numpy is mostly temporary arrays. The loop here keeps
one running minimum per segment, with the arithmetic of
:func:`~lcgp_gtsam.execution.run_measures.obstacle_clearance`'s definition: the distance from the
disc's centre to the segment's closest point (the projection parameter clipped to [0, 1]; a
segment of zero length is its start point), minus the radius.
"""

from __future__ import annotations

import math

import numpy as np

from lcgp_gtsam._jit import jit


@jit
def circle_clearance(pa: np.ndarray, pb: np.ndarray, circles: np.ndarray) -> np.ndarray:
    """(K,) smallest distance of each segment ``pa[k] -> pb[k]`` (K, 2) to the discs
    ``circles`` (C, 3) rows (x, y, radius); +inf without discs."""
    K = pa.shape[0]
    out = np.full(K, np.inf)
    for k in range(K):
        ax, ay = pa[k, 0], pa[k, 1]
        abx, aby = pb[k, 0] - ax, pb[k, 1] - ay
        den = abx * abx + aby * aby
        best = np.inf
        for c in range(circles.shape[0]):
            acx, acy = circles[c, 0] - ax, circles[c, 1] - ay
            s = 0.0
            if den > 0.0:
                s = (acx * abx + acy * aby) / den
                s = min(max(s, 0.0), 1.0)
            dx, dy = acx - s * abx, acy - s * aby
            gap = math.sqrt(dx * dx + dy * dy) - circles[c, 2]
            if gap < best:
                best = gap
        out[k] = best
    return out
