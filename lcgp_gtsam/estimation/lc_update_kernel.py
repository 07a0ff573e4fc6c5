"""Compiled helpers of the M^-1 update of :class:`~lcgp_gtsam.estimation.lc.IncrementalLCChecker`.

The update (docs/localizability.md, section 3, "Updating M^-1 as robots join") needs, besides
one matrix product, three things that do not need the dense F_old of the planned network:

* a Gershgorin upper bound on lambda_max(F_old) (the largest absolute row sum of F_old);
* the product F_old y for the residual of the updated inverse;
* the signed and absolute row sums of the updated M^-1 (the residual's y, the margin
  certificate and the per-robot bounds of the bound stage).

F_old is a sum of one ``w u u^T`` term per measured pair, so the first two are one pass over
the pairs (``O(non-anchors * n)`` distance tests, ``O(pairs)`` arithmetic) instead of the ``O(m^2)``
assembly and product of the dense matrix; the third is one pass over M^-1 with no temporary
array. The per-pair arithmetic is that of the FIM assembly (``fim_kernel.assemble_fim``).
"""

from __future__ import annotations

import math

import numpy as np

from lcgp_gtsam._jit import jit
from lcgp_gtsam.estimation.cell_grid import block_of
from lcgp_gtsam.model.noise import fisher_weight


@jit
def fim_rows(
    pos: np.ndarray,
    col: np.ndarray,
    radius: float,
    law: int,
    sigma: float,
    shape: float,
    coincident_tol: float,
    y: np.ndarray,
    grid: np.ndarray,
    grid_start: np.ndarray,
    grid_items: np.ndarray,
) -> tuple[float, np.ndarray, int, int]:
    """(bound, F y, i, j) for the FIM F of positions (n, d) whose non-anchors have block
    ``col[i] >= 0`` (-1 for anchors).

    ``bound`` is the largest absolute row sum of F (>= lambda_max(F)); ``F y`` is computed
    when ``y`` has one entry per row of F (else an empty array is returned). (i, j) is the
    first measured pair closer than ``coincident_tol`` (the results are then incomplete), or
    (-1, -1). ``grid, grid_start, grid_items``: the
    :func:`~lcgp_gtsam.estimation.cell_grid.build_grid` of ``pos`` for ``radius``.
    """
    n, d = pos.shape
    k = 0
    for i in range(n):
        if col[i] >= 0:
            k += 1
    m = k * d
    do_y = y.shape[0] == m
    fy = np.zeros(m if do_y else 0)
    absrow = np.zeros(m)
    diag = np.zeros((k, 3, 3))
    # each measured pair once, from its first non-anchor end, the second end among the robots
    # of the grid cells around the first (in index order)
    for i in range(n):
        ci = col[i]
        if ci < 0:
            continue
        lo, hi = block_of(pos[i, 0], pos[i, 1], grid, grid_start)
        for t in range(lo, hi):
            j = grid_items[t]
            cj = col[j]
            if j == i or (cj >= 0 and j < i):
                continue
            d0 = pos[i, 0] - pos[j, 0]
            d1 = pos[i, 1] - pos[j, 1]
            d2 = 0.0
            sq = d0 * d0 + d1 * d1
            if d == 3:
                d2 = pos[i, 2] - pos[j, 2]
                sq = sq + d2 * d2
            dist = math.sqrt(sq)
            if not dist < radius:
                continue
            if dist < coincident_tol:
                return 0.0, fy, i, j
            w = fisher_weight(law, sigma, shape, dist)
            scale = math.sqrt(w) / dist
            a0, a1, a2 = d0 * scale, d1 * scale, d2 * scale
            for end in range(2):
                c = ci if end == 0 else cj
                if c < 0:
                    continue
                diag[c, 0, 0] += a0 * a0
                diag[c, 0, 1] += a0 * a1
                diag[c, 1, 1] += a1 * a1
                if d == 3:
                    diag[c, 0, 2] += a0 * a2
                    diag[c, 1, 2] += a1 * a2
                    diag[c, 2, 2] += a2 * a2
            if ci >= 0 and cj >= 0:
                # off-diagonal blocks -a a^T, (i, j) and (j, i)
                ab0 = abs(a0)
                ab1 = abs(a1)
                ab2 = abs(a2)
                tot = ab0 + ab1 + ab2
                for end in range(2):
                    c = ci if end == 0 else cj
                    o = cj if end == 0 else ci
                    absrow[c * d] += ab0 * tot
                    absrow[c * d + 1] += ab1 * tot
                    if d == 3:
                        absrow[c * d + 2] += ab2 * tot
                    if do_y:
                        yo0 = y[o * d]
                        yo1 = y[o * d + 1]
                        yo2 = y[o * d + 2] if d == 3 else 0.0
                        dot = a0 * yo0 + a1 * yo1 + a2 * yo2
                        fy[c * d] -= a0 * dot
                        fy[c * d + 1] -= a1 * dot
                        if d == 3:
                            fy[c * d + 2] -= a2 * dot
    for c in range(k):
        s = diag[c]
        for p in range(d):
            for q in range(p + 1, d):
                s[q, p] = s[p, q]
        for p in range(d):
            row = 0.0
            acc = 0.0
            for q in range(d):
                row += abs(s[p, q])
                if do_y:
                    acc += s[p, q] * y[c * d + q]
            absrow[c * d + p] += row
            if do_y:
                fy[c * d + p] += acc
    bound = 0.0
    for r in range(m):
        if absrow[r] > bound:
            bound = absrow[r]
    return bound, fy, -1, -1


@jit
def row_sums(mat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mat 1, the absolute row sums of mat) in one pass, for a square matrix."""
    m = mat.shape[0]
    y = np.zeros(m)
    absolute = np.zeros(m)
    for i in range(m):
        s = 0.0
        t = 0.0
        for j in range(m):
            v = mat[i, j]
            s += v
            t += abs(v)
        y[i] = s
        absolute[i] = t
    return y, absolute
