"""The range information of one timestep at an estimate, and starts from the ranges alone.

:func:`range_information` is the Gauss-Newton information ``J^T W J`` of the non-anchors for a
set of measured pairs at given positions (what ``gtsam.Marginals`` inverts for plain Gaussian
range factors); :func:`undetermined` finds the robots that touch its null space and
:func:`restricted_covariance` inverts it over the others. :func:`multilaterate` places robots
from the ranges alone, the start the snapshot estimators try beside the prediction.
"""

from __future__ import annotations

import math

import numpy as np

from lcgp_gtsam.model.measures import SINGULAR_RTOL

__all__ = [
    "NULL_SPACE_TOLERANCE",
    "circle_intersection",
    "multilaterate",
    "range_information",
    "restricted_covariance",
    "undetermined",
]

#: A robot whose coordinates have more than this weight in the information's null space is
#: not determined by the ranges.
NULL_SPACE_TOLERANCE = 1.0e-6


def range_information(
    positions: np.ndarray, anchors: np.ndarray, pairs: np.ndarray, sigmas: np.ndarray
) -> np.ndarray:
    """(d m, d m) range information of the non-anchors at ``positions`` for these pairs."""
    n, d = positions.shape
    na = np.flatnonzero(~anchors)
    col = np.full(n, -1)
    col[na] = np.arange(na.size)
    info = np.zeros((na.size * d, na.size * d))
    if pairs.shape[0] == 0 or na.size == 0:
        return info
    diff = positions[pairs[:, 0]] - positions[pairs[:, 1]]
    dist = np.linalg.norm(diff, axis=1)
    unit = np.where(dist[:, None] > 0, diff / np.where(dist > 0, dist, 1.0)[:, None], 0.0)
    w = 1.0 / np.asarray(sigmas, dtype=float) ** 2
    outer = w[:, None, None] * unit[:, :, None] * unit[:, None, :]
    blocks = np.zeros((na.size, na.size, d, d))
    ci, cj = col[pairs[:, 0]], col[pairs[:, 1]]
    for a, b, sign in ((ci, ci, 1.0), (cj, cj, 1.0), (ci, cj, -1.0), (cj, ci, -1.0)):
        keep = (a >= 0) & (b >= 0)
        np.add.at(blocks, (a[keep], b[keep]), sign * outer[keep])
    return blocks.transpose(0, 2, 1, 3).reshape(na.size * d, na.size * d)


def undetermined(info: np.ndarray, d: int) -> np.ndarray:
    """(m,) whether each non-anchor touches the null space of ``info`` (m d square)."""
    m = info.shape[0] // d
    if m == 0:
        return np.zeros(0, dtype=bool)
    lam, vec = np.linalg.eigh(info)
    null = lam <= SINGULAR_RTOL * max(1.0, float(lam[-1]))
    if not null.any():
        return np.zeros(m, dtype=bool)
    weight = (vec[:, null] ** 2).sum(axis=1).reshape(m, d).sum(axis=1)
    return np.asarray(weight > NULL_SPACE_TOLERANCE)


def restricted_covariance(info: np.ndarray, keep: np.ndarray, d: int) -> np.ndarray:
    """(m, d, d) covariances of the kept non-anchors from the information restricted to them
    (NaN for the others or when it is singular)."""
    m = keep.shape[0]
    out = np.full((m, d, d), np.nan)
    idx = np.flatnonzero(keep)
    if idx.size == 0:
        return out
    cols = (idx[:, None] * d + np.arange(d)[None, :]).reshape(-1)
    try:
        inv = np.linalg.inv(info[np.ix_(cols, cols)])
    except np.linalg.LinAlgError:
        return out
    for k, i in enumerate(idx.tolist()):
        out[i] = inv[k * d : (k + 1) * d, k * d : (k + 1) * d]
    return out


def multilaterate(
    anchors: np.ndarray, start: np.ndarray, pairs: np.ndarray, ranges: np.ndarray
) -> np.ndarray:
    """A start from the ranges alone: robots placed one by one (most placed neighbours first)
    by linear least-squares multilateration from d + 1 or more placed neighbours, or, from
    exactly d, the circle intersection nearer ``start``; robots that cannot be placed keep
    ``start``. Repeated ranges of a pair are averaged."""
    n, d = start.shape
    pos = start.copy()
    placed = anchors.copy()
    if pairs.shape[0] == 0:
        return pos
    key = np.minimum(pairs[:, 0], pairs[:, 1]) * n + np.maximum(pairs[:, 0], pairs[:, 1])
    uniq, inv = np.unique(key, return_inverse=True)
    mean = np.bincount(inv, weights=ranges) / np.bincount(inv)
    dist = np.full((n, n), np.nan)
    dist[uniq // n, uniq % n] = mean
    dist[uniq % n, uniq // n] = mean
    while not placed.all():
        known = np.isfinite(dist) & placed[None, :]
        count = np.where(placed, -1, known.sum(axis=1))
        i = int(np.argmax(count))
        if count[i] < d:
            break
        nb = np.flatnonzero(known[i])
        p, r = pos[nb], dist[i, nb]
        if nb.size > d:
            a = 2.0 * (p[1:] - p[0])
            rhs = r[0] ** 2 - r[1:] ** 2 + (p[1:] ** 2).sum(axis=1) - (p[0] ** 2).sum()
            x, *_ = np.linalg.lstsq(a, rhs, rcond=None)
        elif d == 2:
            x = circle_intersection(p[0], p[1], r[0], r[1], start[i])
        else:
            break
        if np.all(np.isfinite(x)):
            pos[i] = x
        placed[i] = True
    return pos


def circle_intersection(
    c0: np.ndarray, c1: np.ndarray, r0: float, r1: float, near: np.ndarray
) -> np.ndarray:
    """The intersection of two circles nearer ``near`` (the closest point when they miss)."""
    base = c1 - c0
    gap = float(np.linalg.norm(base))
    if gap == 0:
        return near.copy()
    u = base / gap
    along = (gap**2 + r0**2 - r1**2) / (2 * gap)
    half = math.sqrt(max(r0**2 - along**2, 0.0))
    mid = c0 + along * u
    perp = np.array([-u[1], u[0]])
    a, b = mid + half * perp, mid - half * perp
    return a if np.linalg.norm(a - near) <= np.linalg.norm(b - near) else b
