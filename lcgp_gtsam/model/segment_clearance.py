"""Distance of straight segments to disc obstacles, compiled.

For each segment p0 -> p1 and disc (centre c, radius r): with v = p1 - p0 and w = c - p0, the
closest point of the segment to c is p0 + s v, s = clip((w . v) / (v . v), 0, 1) (s = 0 for a
segment of zero length), and the gap is |w - s v| - r: negative inside the disc, by how deep.
A segment's clearance is its least gap over the discs. The loop keeps one running minimum per
segment instead of the (segment, disc) matrix of temporaries a numpy formula needs. Used by
the risk planner's roadmap clearances and by the clearance of executed steps.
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
