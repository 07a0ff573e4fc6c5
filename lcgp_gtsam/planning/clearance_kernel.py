"""The compiled closed-form distance of straight segments to disc obstacles.

For each segment p0 -> p1 and disc (centre c, radius r): with v = p1 - p0 and w = c - p0, the
closest point of the segment to c is p0 + f v, f = clip((w . v) / (v . v), 0, 1) (f = 0 for a
point), and the gap is |w - f v| - r. A segment's distance is its least gap over the discs,
0 when negative (it touches or enters one). The operations are those of the numpy formula,
in the same order, so the kernel gives the same bits.
"""

from __future__ import annotations

import numpy as np

from lcgp_gtsam._jit import jit


@jit
def disc_segment_distance(
    a: np.ndarray, b: np.ndarray, centres: np.ndarray, radii: np.ndarray
) -> np.ndarray:
    """Distance (m,) of each segment a[k] -> b[k] ((m, 2) each) to the nearest disc (inf
    without discs)."""
    m = a.shape[0]
    out = np.full(m, np.inf)
    for k in range(m):
        v0 = b[k, 0] - a[k, 0]
        v1 = b[k, 1] - a[k, 1]
        vv = v0 * v0 + v1 * v1
        best = np.inf
        for j in range(centres.shape[0]):
            w0 = centres[j, 0] - a[k, 0]
            w1 = centres[j, 1] - a[k, 1]
            f = 0.0
            if vv > 0:
                f = (w0 * v0 + w1 * v1) / vv
                f = min(max(f, 0.0), 1.0)
            d0 = w0 - f * v0
            d1 = w1 - f * v1
            gap = np.sqrt(d0 * d0 + d1 * d1) - radii[j]
            if gap < best:
                best = gap
        if centres.shape[0]:
            out[k] = max(best, 0.0)
    return out
