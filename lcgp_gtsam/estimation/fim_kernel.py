"""The FIM of one range-only network, assembled in compiled code.

The arithmetic is that of the vectorized assembly it replaces, operation for operation, so the
matrix is the same bit for bit: per measured pair (non-anchor i, any robot j != i, in index
order) ``a = (x_i - x_j) * (sqrt(w) / L)`` with ``L`` the component-by-component norm
(:func:`lcgp_gtsam.estimation.graph.norm_last`), ``-a a^T`` in the off-diagonal block (i, j)
when j is a non-anchor, and the diagonal block (i, i) the running sum of ``a a^T`` over the
neighbours j in index order.
"""

from __future__ import annotations

import math

import numpy as np

from lcgp_gtsam._jit import jit
from lcgp_gtsam.model.noise import fisher_weight


@jit
def assemble_fim(
    pos: np.ndarray,
    col: np.ndarray,
    radius: float,
    law: int,
    sigma: float,
    shape: float,
    coincident_tol: float,
) -> tuple[np.ndarray, int, int]:
    """(F, i, j) for positions (n, d) whose non-anchors have block ``col[i] >= 0`` (-1 for
    anchors), each range weighted by ``fisher_weight(law, sigma, shape, L)``
    (:attr:`~lcgp_gtsam.model.noise.RangeNoise.fisher_args`). (i, j) is the first measured
    pair closer than ``coincident_tol`` (F is then incomplete), or (-1, -1)."""
    n, d = pos.shape
    k = 0
    for i in range(n):
        if col[i] >= 0:
            k += 1
    fim = np.zeros((k * d, k * d))
    for i in range(n):
        ci = col[i]
        if ci < 0:
            continue
        ri = ci * d
        s00 = s01 = s02 = s10 = s11 = s12 = s20 = s21 = s22 = 0.0
        for j in range(n):
            if j == i:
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
                return fim, i, j
            w = fisher_weight(law, sigma, shape, dist)
            scale = math.sqrt(w) / dist
            a0, a1, a2 = d0 * scale, d1 * scale, d2 * scale
            w00, w01, w11 = a0 * a0, a0 * a1, a1 * a1
            w10 = a1 * a0
            s00 += w00
            s01 += w01
            s10 += w10
            s11 += w11
            w02 = w12 = w20 = w21 = w22 = 0.0
            if d == 3:
                w02, w12, w22 = a0 * a2, a1 * a2, a2 * a2
                w20, w21 = a2 * a0, a2 * a1
                s02 += w02
                s12 += w12
                s20 += w20
                s21 += w21
                s22 += w22
            cj = col[j]
            if cj >= 0:
                rj = cj * d
                fim[ri, rj] = -w00
                fim[ri, rj + 1] = -w01
                fim[ri + 1, rj] = -w10
                fim[ri + 1, rj + 1] = -w11
                if d == 3:
                    fim[ri, rj + 2] = -w02
                    fim[ri + 1, rj + 2] = -w12
                    fim[ri + 2, rj] = -w20
                    fim[ri + 2, rj + 1] = -w21
                    fim[ri + 2, rj + 2] = -w22
        fim[ri, ri] = s00
        fim[ri, ri + 1] = s01
        fim[ri + 1, ri] = s10
        fim[ri + 1, ri + 1] = s11
        if d == 3:
            fim[ri, ri + 2] = s02
            fim[ri + 1, ri + 2] = s12
            fim[ri + 2, ri] = s20
            fim[ri + 2, ri + 1] = s21
            fim[ri + 2, ri + 2] = s22
    return fim, -1, -1
