"""The E-optimality test of :class:`~lcgp_gtsam.estimation.lc.IncrementalLCChecker`, compiled.

One call answers a batch of candidate positions for the next robot against a fixed planned
network: does ``lambda_min(F_new) >= beta`` hold? The stages are those of the checker's module
docstring (docs/localizability.md, section 3), run per candidate in compiled code:

1. the candidate's ranges: every planned robot closer than the sensing radius, with
   ``a_j = sqrt(w_j) (x - x_j) / L_j`` (the arithmetic of ``fim_batch``, so that the
   neighbour sets agree bit for bit); a candidate within the coincidence tolerance of a planned
   robot is rejected;
2. Lemma 1: fewer than d ranges -> F_new singular -> reject;
3. Cauchy interlacing: ``A A^T - beta I`` (the candidate's own block) not PSD -> reject;
4. the lower bound that needs no product with M^-1: with ``mu`` at least lambda_max of the
   principal submatrix of M^-1 over the candidate's non-anchor neighbours,
   ``c0 + sum_j a_j a_j^T / (1 + mu |a_j|^2)`` PSD with the safety margin -> accept. Here
   ``mu`` is the largest of the neighbours' ``mu_j``, each at least the absolute row sums of
   robot j's rows of M^-1: a Gershgorin bound of that submatrix (its rows are parts of those
   rows), so a candidate far from the network's weakest part gets a much tighter bound than
   the one of the whole M^-1;
5. the exact Schur test: with ``G = U^T M^-1 U`` over the candidate's own non-anchor
   neighbours (k of them), the Cholesky factor ``L`` of ``I + G`` (positive definite, so the
   factorization cannot fail) carried on through the rows of ``A_n`` gives
   ``L21 = A_n L^-T``, and ``S = A_a A_a^T - beta I + L21 L21^T`` must be PSD. ``L21 L21^T``
   is a sum of squares: nothing cancels, whatever the scale of the weights.

Stage 4 only saves work (an accepted candidate passes stage 5 too); ``screen=False`` skips it.
The PSD tests of 2x2 and 3x3 matrices use all principal minors (exact for semidefiniteness).
"""

from __future__ import annotations

import math

import numpy as np

from lcgp_gtsam._jit import jit
from lcgp_gtsam.estimation.cell_grid import block_of
from lcgp_gtsam.model.noise import fisher_weight


@jit
def _psd(s00: float, s01: float, s02: float, s11: float, s12: float, s22: float, d: int) -> bool:
    """Whether a symmetric 2x2 (d = 2, the s_2 entries ignored) or 3x3 matrix is PSD.

    The entries are first scaled by a power of two near the largest one (exact, so the signs
    of the minors are those of the unscaled matrix), so that the products of the minors can
    neither overflow nor underflow, whatever the units of the ranges and sigma.
    """
    big = max(abs(s00), abs(s01), abs(s11))
    if d == 3:
        big = max(big, abs(s02), abs(s12), abs(s22))
    if big > 0.0 and big < math.inf:
        f = math.ldexp(1.0, -min(max(math.frexp(big)[1], -1000), 1000))
        s00, s01, s02, s11, s12, s22 = s00 * f, s01 * f, s02 * f, s11 * f, s12 * f, s22 * f
    if d == 2:
        return s00 >= 0 and s11 >= 0 and s00 * s11 - s01 * s01 >= 0
    m01 = s00 * s11 - s01 * s01
    m02 = s00 * s22 - s02 * s02
    m12 = s11 * s22 - s12 * s12
    det = s00 * m12 - s01 * (s01 * s22 - s12 * s02) + s02 * (s01 * s12 - s11 * s02)
    return s00 >= 0 and s11 >= 0 and s22 >= 0 and m01 >= 0 and m02 >= 0 and m12 >= 0 and det >= 0


@jit
def e_check(
    cand: np.ndarray,
    planned: np.ndarray,
    n_na: int,
    radius: float,
    law: int,
    sigma: float,
    shape: float,
    coincident_tol: float,
    beta: float,
    minv: np.ndarray,
    mu: np.ndarray,
    margin_rtol: float,
    screen: bool,
    grid: np.ndarray,
    grid_start: np.ndarray,
    grid_items: np.ndarray,
) -> np.ndarray:
    """E test of every candidate (c, d) against the planned network (n, d), non-anchors first.

    ``minv`` is M^-1 = (F_old - beta I)^-1 over the n_na non-anchors (robot-blocked, index
    j * d + p); with ``n_na == 0`` it is unused and S = A A^T - beta I. ``mu[j]`` bounds
    the absolute row sums of non-anchor j's rows of M^-1 from above. ``law, sigma, shape``:
    the range law's arguments of :func:`~lcgp_gtsam.model.noise.fisher_weight`.
    ``grid, grid_start, grid_items``: the :func:`~lcgp_gtsam.estimation.cell_grid.build_grid`
    of ``planned`` for ``radius`` (only the planned robots near a candidate are visited, in
    index order). Returns (c,) booleans.
    """
    c, d = cand.shape
    out = np.zeros(c, dtype=np.bool_)
    radius_sq = radius * radius * (1.0 + 1e-12)
    a = np.empty((n_na, 3))  # the candidate's a_j (rows 0..k-1: non-anchor neighbours)
    nb = np.empty(n_na, dtype=np.int64)  # their non-anchor indices
    aug = np.empty((n_na + 3, n_na + 3))
    for i in range(c):
        # 1. ranges; non-anchor pairs into a[:k], anchors summed into c0 directly
        k = 0
        count = 0
        coincident = False
        c00 = c01 = c02 = c11 = c12 = c22 = 0.0  # A_a A_a^T
        n00 = n01 = n02 = n11 = n12 = n22 = 0.0  # A_n A_n^T
        lo, hi = block_of(cand[i, 0], cand[i, 1], grid, grid_start)
        for t in range(lo, hi):
            j = grid_items[t]
            d0 = cand[i, 0] - planned[j, 0]
            d1 = cand[i, 1] - planned[j, 1]
            sq = d0 * d0 + d1 * d1
            d2 = 0.0
            if d == 3:
                d2 = cand[i, 2] - planned[j, 2]
                sq = sq + d2 * d2
            if not sq < radius_sq:
                continue
            dist = math.sqrt(sq)
            if not dist < radius:
                continue
            count += 1
            if dist < coincident_tol:
                coincident = True
                break
            w = fisher_weight(law, sigma, shape, dist)
            scale = math.sqrt(w) / dist
            a0, a1, a2 = d0 * scale, d1 * scale, d2 * scale
            if j < n_na:
                a[k, 0], a[k, 1], a[k, 2] = a0, a1, a2
                nb[k] = j
                k += 1
                n00 += a0 * a0
                n01 += a0 * a1
                n11 += a1 * a1
                if d == 3:
                    n02 += a0 * a2
                    n12 += a1 * a2
                    n22 += a2 * a2
            else:
                c00 += a0 * a0
                c01 += a0 * a1
                c11 += a1 * a1
                if d == 3:
                    c02 += a0 * a2
                    c12 += a1 * a2
                    c22 += a2 * a2
        # 2. Lemma 1
        if coincident or count < d:
            continue
        c00 -= beta
        c11 -= beta
        if d == 3:
            c22 -= beta
        # 3. interlacing: the candidate's own block must clear beta
        if not _psd(c00 + n00, c01 + n01, c02 + n02, c11 + n11, c12 + n12, c22 + n22, d):
            continue
        if n_na == 0 or k == 0:
            out[i] = True  # S = A A^T - beta I exactly
            continue
        # 4. the bound without M^-1 products
        big = max(abs(c00 + n00), abs(c01 + n01), abs(c11 + n11))
        if d == 3:
            big = max(big, abs(c02 + n02), abs(c12 + n12), abs(c22 + n22))
        margin = margin_rtol * (big + beta)
        if screen:
            mu_near = 0.0
            for q in range(k):
                mu_near = max(mu_near, mu[nb[q]])
            x00 = x01 = x02 = x11 = x12 = x22 = 0.0
            for q in range(k):
                a0, a1, a2 = a[q, 0], a[q, 1], a[q, 2]
                sqn = a0 * a0 + a1 * a1
                if d == 3:
                    sqn += a2 * a2
                f = 1.0 / (1.0 + mu_near * sqn)
                x00 += a0 * a0 * f
                x01 += a0 * a1 * f
                x11 += a1 * a1 * f
                if d == 3:
                    x02 += a0 * a2 * f
                    x12 += a1 * a2 * f
                    x22 += a2 * a2 * f
            if _psd(
                (c00 - margin) + x00,
                c01 + x01,
                c02 + x02,
                (c11 - margin) + x11,
                c12 + x12,
                (c22 - margin) + x22,
                d,
            ):
                out[i] = True
                continue
        # 5. exact Schur test on the candidate's own neighbours
        size = k + d
        for p in range(k):
            jp = nb[p] * d
            for q in range(p + 1):
                jq = nb[q] * d
                g = 0.0
                for u in range(d):
                    row = 0.0
                    for v in range(d):
                        row += minv[jp + u, jq + v] * a[q, v]
                    g += a[p, u] * row
                aug[p, q] = g
            aug[p, p] += 1.0
        for u in range(d):
            for q in range(k):
                aug[k + u, q] = a[q, u]
        # in-place lower Cholesky of I + G (positive definite) and of the rows of A_n below it:
        # [[L, 0], [L21, .]] with L21 = A_n L^-T, so A_n (I + G)^-1 A_n^T = L21 L21^T
        for p in range(k):
            s = aug[p, p]
            for v in range(p):
                s -= aug[p, v] * aug[p, v]
            piv = math.sqrt(s)
            aug[p, p] = piv
            for q in range(p + 1, size):
                s = aug[q, p]
                for v in range(p):
                    s -= aug[q, v] * aug[p, v]
                aug[q, p] = s / piv
        x00 = x01 = x02 = x11 = x12 = x22 = 0.0
        for v in range(k):
            l0, l1 = aug[k, v], aug[k + 1, v]
            x00 += l0 * l0
            x01 += l0 * l1
            x11 += l1 * l1
            if d == 3:
                l2 = aug[k + 2, v]
                x02 += l0 * l2
                x12 += l1 * l2
                x22 += l2 * l2
        # S = A_a A_a^T - beta I + A_n (I + G)^-1 A_n^T: sums of terms, nothing cancels
        out[i] = _psd(c00 + x00, c01 + x01, c02 + x02, c11 + x11, c12 + x12, c22 + x22, d)
    return out
