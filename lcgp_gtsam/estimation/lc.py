"""The localizability constraint (LC) and a fast exact check for adding one robot.

The planner asks, thousands of times per timestep, "if the next robot stood at x, would the
network still satisfy the LC?". :class:`IncrementalLCChecker` answers that for a whole batch of
candidate positions at once, exactly, without eigen-decomposing each candidate's FIM
(docs/localizability.md, section 3):

E-optimality (lambda_min(F_new) >= beta), with M = F_old - beta I positive definite::

    lambda_min(F_new) >= beta  <=>  S = A_a A_a^T + A_n (I_k + G)^-1 A_n^T - beta I  is PSD,
    G = U^T M^-1 U  (k x k, k = number of non-anchor neighbors).

Per candidate the pipeline is (every stage exact; compiled, one candidate at a time, in
:mod:`lcgp_gtsam.estimation.lc_kernel`):

1. Lemma 1: fewer than d neighbors -> F_new singular -> reject.
2. Cauchy interlacing: lambda_min(F_new) <= lambda_min(A A^T) (the candidate's own diagonal
   block), so A A^T - beta I not PSD -> reject.
3. A lower bound needing no product with M^-1: U's columns (a_j in robot j's block) are
   disjoint, so U^T U = D = diag(|a_j|^2) and G <= mu D for any mu at least lambda_max of the
   principal submatrix of M^-1 over the candidate's neighbors (here the largest absolute row
   sum of M^-1 over their rows: a Gershgorin bound of that submatrix, from the setup, so that
   the weakest part of a large network does not loosen the bound everywhere). Inversion is
   operator monotone, so
   (I + G)^-1 >= (I + mu D)^-1 and S >= A_a A_a^T - beta I + sum_j a_j a_j^T / (1 + mu |a_j|^2):
   O(k) per candidate. In a large, well-conditioned network this alone accepts most of the
   candidates that reach it.
4. The rest get the exact Schur test over the candidate's own k non-anchor neighbors: with
   the Cholesky factor L of I + G, A_n (I + G)^-1 A_n^T = L21 L21^T, L21 = A_n L^-T.

A-optimality (-trace(F_new^-1) >= alpha) uses the block inverse with P^-1 from the Woodbury
identity on a stored F_old^-1 (doc section 3); see :meth:`IncrementalLCChecker.a_bound`.

Fallbacks (documented behaviour): when F_old's lambda_min is not safely above beta (including a
planned network that itself violates the E bound) the E test is done on the full F_new with a
batched eigvalsh; when F_old is singular or badly conditioned the A value is computed from the
full F_new's spectrum. Both are exact, only slower; note that adding a robot can raise
lambda_min, so a violating F_old does not imply a violating F_new.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack, solve_triangular

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.cell_grid import build_grid
from lcgp_gtsam.estimation.fim import (
    fim_numpy,
    is_singular_spectrum,
)
from lcgp_gtsam.estimation.graph import (
    COINCIDENT_TOLERANCE,
    check_planned_network,
    check_radius,
    norm_last,
)
from lcgp_gtsam.estimation.lc_kernel import e_check
from lcgp_gtsam.estimation.lc_update_kernel import fim_rows, row_sums
from lcgp_gtsam.model.constraints import LocalizabilityConstraint
from lcgp_gtsam.model.noise import RangeNoise

#: A lower bound must clear zero by this (relative to the scale of A A^T) to accept.
_BOUND_MARGIN_RTOL = 1e-9
#: An updated M^-1 (see ``IncrementalLCChecker(previous=...)``) is used when the residual of
#: M y = 1 is below this, relative to ||M|| ||y||: a fresh factorization's backward error is
#: about m * 1e-16, so this allows drift of a few hundred factorizations' worth, no more.
UPDATE_RTOL = 1e-12
#: Consecutive updates of M^-1 before it is factored afresh (bounds the drift).
MAX_UPDATES = 64
#: Candidates per chunk in the full-F_new fallback (bounds the (c, D, D) memory).
_FULL_CHUNK = 1024


def _min_eig_small(s: np.ndarray) -> np.ndarray:
    """lambda_min of a stack of 2x2 (closed form) or 3x3 symmetric matrices."""
    if s.shape[-1] == 2:
        half_tr = 0.5 * (s[..., 0, 0] + s[..., 1, 1])
        half_diff = 0.5 * (s[..., 0, 0] - s[..., 1, 1])
        return half_tr - np.hypot(half_diff, s[..., 0, 1])
    return np.linalg.eigvalsh(s)[..., 0]


def _inv_small(s: np.ndarray) -> np.ndarray:
    """Inverse of a stack of 2x2 (closed form) or 3x3 matrices."""
    if s.shape[-1] == 2:
        det = s[..., 0, 0] * s[..., 1, 1] - s[..., 0, 1] * s[..., 1, 0]
        out = np.empty_like(s)
        out[..., 0, 0] = s[..., 1, 1]
        out[..., 1, 1] = s[..., 0, 0]
        out[..., 0, 1] = -s[..., 0, 1]
        out[..., 1, 0] = -s[..., 1, 0]
        return out / det[..., None, None]
    return np.linalg.inv(s)


@dataclass
class _Geometry:
    """Candidate-to-planned geometry as the list of measured pairs, planned robots sorted
    non-anchors first.

    Pair k joins candidate ``rows[k]`` and planned robot ``cols[k]`` (closer than the sensing
    radius); ``vals[p, k]`` is component p of a_j = sqrt(w_j) (x - x_j) / L_j. A candidate
    typically measures a small fraction of a large planned network, so the cheap stages work on
    the pairs only; ``dense`` builds the (component-major) arrays for the matrix stages of the
    A route and the fallback. Component-major storage keeps every per-component operation on
    contiguous memory.
    """

    rows: np.ndarray  # (P,) candidate of each pair
    cols: np.ndarray  # (P,) planned robot of each pair (sorted order)
    vals: np.ndarray  # (d, P)
    coincident: np.ndarray  # (c,) bool: within COINCIDENT_TOLERANCE of a planned robot
    n_planned: int

    @property
    def size(self) -> int:
        return int(self.coincident.shape[0])

    def counts(self) -> np.ndarray:
        """Planned robots in range of each candidate."""
        return np.bincount(self.rows, minlength=self.size)

    def take(self, idx: np.ndarray) -> _Geometry:
        """The geometry of a subset of the candidates (distinct indices)."""
        where = np.full(self.size, -1, dtype=np.intp)
        where[idx] = np.arange(len(idx))
        new = where[self.rows]
        keep = new >= 0
        return _Geometry(
            new[keep], self.cols[keep], self.vals[:, keep], self.coincident[idx], self.n_planned
        )

    def dense(self) -> tuple[np.ndarray, np.ndarray]:
        """(comp (d, c, n_planned), neighbors (c, n_planned)); zero / False off the pairs."""
        comp = np.zeros((self.vals.shape[0], self.size, self.n_planned))
        comp[:, self.rows, self.cols] = self.vals
        neighbors = np.zeros((self.size, self.n_planned), dtype=bool)
        neighbors[self.rows, self.cols] = True
        return comp, neighbors

    @property
    def comp(self) -> np.ndarray:
        """The a_j of every candidate and planned robot, (d, c, n_planned)."""
        return self.dense()[0]

    @property
    def a(self) -> np.ndarray:
        """The a_j in (c, n_planned, d) layout (for the matrix stages)."""
        return self.comp.transpose(1, 2, 0)


class IncrementalLCChecker:
    """Exact LC check of one more (non-anchor) robot against a fixed planned network.

    Build one per (timestep, planned set); the O(m^3) work (F_old, its inverses) happens here
    once, and :meth:`check` costs a few hundred floating-point operations per candidate.

    Behaviour at the edges: candidates within 1e-9 of a planned robot are rejected (the FIM is
    undefined there); a planned set of anchors only works (F_old is empty); a planned set whose
    own F_old violates the E bound is handled by the exact full-matrix fallback (F_new can
    still satisfy it: a new robot can raise lambda_min); the A route never needs F_old to
    satisfy anything, only to be well conditioned (lambda_min > 1e-7 max(1, lambda_max)),
    else it falls back to F_new's spectrum too.

    ``fallback_rtol``: the Schur route is used only when lambda_min(F_old) - beta exceeds
    ``fallback_rtol * max(lambda_max(F_old), beta)``. ``screen=False`` skips the lower-bound
    stage and sends every candidate that survives stages 1-2 to the exact Schur test (same
    answers, for benchmarking the exact route alone).

    ``previous``: a checker of this same network without its last robot (same radius, noise
    and constraint). Its M^-1 is then updated for the added robot (a rank-k Woodbury update
    for the k non-anchors the robot measures, and a bordering by the robot's own block when it
    is a non-anchor: O(m^2 k) instead of the O(m^3) factorization). The update is used only
    when its residual is at the level of a fresh factorization's and the margin is certified
    from it; otherwise, and every :data:`MAX_UPDATES` updates, M is factored afresh. A
    ``previous`` that does not match is ignored.
    """

    def __init__(
        self,
        planned_positions: np.ndarray,
        planned_anchors: np.ndarray,
        sensing_radius: float,
        noise: RangeNoise,
        constraint: LocalizabilityConstraint,
        *,
        fallback_rtol: float = 1e-9,
        screen: bool = True,
        previous: IncrementalLCChecker | None = None,
    ) -> None:
        pos, anchors = check_planned_network(planned_positions, planned_anchors)
        d = pos.shape[1]
        if not isinstance(constraint, LocalizabilityConstraint):
            raise InputError("constraint", "must be a LocalizabilityConstraint")
        self.positions = pos
        self.anchors = anchors
        self.sensing_radius = check_radius(sensing_radius)
        self.noise = noise
        self.constraint = constraint
        self.dimension = d
        self.screen = bool(screen)
        na = np.flatnonzero(~anchors)
        n_na = na.shape[0]
        self._n_na = n_na
        m = d * n_na
        self._m = m
        # Non-anchors first (in index order, matching F_old's blocks), then the anchors.
        self._planned = np.ascontiguousarray(pos[np.concatenate([na, np.flatnonzero(anchors)])])
        # cell grids for the range queries of the compiled kernels (built when first needed):
        # of the planned robots in the order above, and in their own order
        self._planned_grid: tuple[np.ndarray, ...] | None = None
        self._positions_grid: tuple[np.ndarray, ...] | None = None
        # F_old itself is assembled only when a route needs it (a fresh factorization, the A
        # route, the fallbacks): an updated M^-1 needs none of it.
        self._fim_old: np.ndarray | None = None if n_na else np.zeros((0, 0))
        self._col = np.full(pos.shape[0], -1, dtype=np.int64)
        self._col[na] = np.arange(n_na)
        # Upper bound on lambda_max(F_old) (Gershgorin: largest absolute row sum), so that the
        # margin tests below need one Cholesky each instead of an eigendecomposition; an
        # update of M^-1 gets it from the pass that computes its residual
        self._bound: float | None = None if m else 0.0

        # E bound: M^-1 with M = F_old - beta I, only when M is safely positive definite:
        # lambda_min(F_old) - beta > fallback_rtol * max(lambda_max, beta), tested (with the
        # bound for lambda_max, so never more permissive) by a Cholesky of the shifted matrix.
        self._beta = float(constraint.e_bound) if constraint.e_active else 0.0  # type: ignore[arg-type]
        self._minv = np.zeros((0, 0))  # M^-1, robot-blocked like F_old
        self._generation = 0  # updates of M^-1 since its last factorization
        # per non-anchor, bounds on the absolute row sums of its rows of M^-1 (bound stage)
        self._mu = np.full(n_na, math.inf)
        self.e_fallback = False
        if constraint.e_active and m:
            minv, rowsum = None, None
            if previous is not None and self._extends(previous):
                minv, rowsum = self._extended_inverse(previous, fallback_rtol)
            if minv is None:
                self._generation = 0
                margin = fallback_rtol * max(self._lambda_max_bound, self._beta)
                minv = self._spd_inverse(self.fim_old - self._beta * np.eye(m), margin)
            if minv is None:
                self.e_fallback = True
            else:
                self._minv = minv
                # the absolute row sums of each robot's rows (Gershgorin bounds of the
                # submatrices the bound stage needs), widened against the rounding of the
                # computed inverse
                if rowsum is None:
                    rowsum = np.abs(minv).sum(axis=1)
                self._mu = rowsum.reshape(n_na, d).max(axis=1) * (1.0 + 1e-6)

        # A bound (and the A value): F_old^-1 and F_old^-2 for the Woodbury route, prepared
        # lazily so that E-only checkers (the common case) do not pay for them.
        self._finv_pq: np.ndarray | None = None
        self._finv2_pq: np.ndarray | None = None
        self._tr_finv = 0.0
        self._a_ready = False
        self._a_fallback = False
        if constraint.a_active:
            self._prepare_a()
        elif not self.e_fallback:
            # the E route no longer needs F_old (it is rebuilt if asked for): a planner keeps
            # one checker per timestep, so this halves their memory
            self._fim_old = None
        # coincident planned robots are refused on every route, as by the FIM assembly
        self._bound = self._lambda_max_bound

    @property
    def _lambda_max_bound(self) -> float:
        """Gershgorin upper bound on lambda_max(F_old) (computed once)."""
        if self._bound is None:
            self._bound = self._fim_rows(np.zeros(0))[0]
        return self._bound

    @property
    def fim_old(self) -> np.ndarray:
        """F_old, the FIM of the planned network (non-anchor blocks)."""
        if self._fim_old is None:
            n_na = self._n_na
            self._fim_old = (
                fim_numpy(self.positions, self.anchors, self.sensing_radius, self.noise)
                if n_na
                else np.zeros((0, 0))
            )
        return self._fim_old

    def _prepare_a(self) -> None:
        if self._a_ready:
            return
        self._a_ready = True
        if not self._m:
            return
        # well conditioned: lambda_min > 1e-7 max(1, lambda_max) (with the lambda_max bound)
        finv = self._spd_inverse(self.fim_old, 1e-7 * max(1.0, self._lambda_max_bound))
        if finv is None:
            self._a_fallback = True
            return
        n_na, d = self._n_na, self.dimension
        self._finv_pq = self._component_blocks(finv, n_na, d)
        self._finv2_pq = self._component_blocks(finv @ finv, n_na, d)
        self._tr_finv = float(np.trace(finv))

    @property
    def updates(self) -> int:
        """Updates of M^-1 since it was last factored (0: factored for this network)."""
        return self._generation

    @property
    def a_fallback(self) -> bool:
        """Whether A values come from the full F_new spectrum (F_old singular/ill-conditioned)."""
        self._prepare_a()
        return self._a_fallback

    # ------------------------------------------------------------------ updated M^-1
    def _extends(self, prev: IncrementalLCChecker) -> bool:
        """Whether ``prev`` checks this network minus its last robot, with a usable M^-1."""
        n = self.positions.shape[0]
        return (
            prev.positions.shape[0] == n - 1
            and prev._m > 0
            and not prev.e_fallback
            and prev._generation < MAX_UPDATES
            and prev.dimension == self.dimension
            and prev.sensing_radius == self.sensing_radius
            and prev.noise == self.noise
            and prev._beta == self._beta
            and np.array_equal(prev.anchors, self.anchors[:-1])
            and np.array_equal(prev.positions, self.positions[:-1])
        )

    def _extended_inverse(
        self, prev: IncrementalLCChecker, fallback_rtol: float
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """M^-1 of this network from ``prev``'s and its absolute row sums, or Nones when the
        update is not certified.

        With the new robot x measuring the non-anchors j (a_j as in the FIM assembly), the old
        non-anchor block becomes P = M + U U^T, U's column j being a_j in block j (Woodbury:
        P^-1 = M^-1 - W C^-1 W^T, W = M^-1 U, C = I + U^T W). A non-anchor x adds the border
        [[P, Q], [Q^T, R - beta I]] with Q = -U A_n^T and R = A A^T, whose d x d Schur
        complement is S = A_a A_a^T - beta I + A_n C^-1 A_n^T (as in the candidate test), and
        P^-1 Q = -W C^-1 A_n^T. With C = L L^T, X = W L^-T, B = X L^-1 A_n^T and S = L_S L_S^T:

            M'^-1 = [[M^-1 - X X^T + Y Y^T, B S^-1], [S^-1 B^T, S^-1]],   Y = B L_S^-T,

        one matrix product of M^-1's size; no part of F_old is assembled.
        """
        d, m_old = self.dimension, prev._m
        x = self.positions[-1]
        diff = prev.positions - x  # x_j - x: the FIM assembly's rows are the non-anchors
        dist = norm_last(diff)
        near_all = np.flatnonzero(dist < self.sensing_radius)
        if np.any(dist[near_all] < COINCIDENT_TOLERANCE):
            return None, None
        near_all_na = near_all[~prev.anchors[near_all]]
        near = prev._col[near_all_na]  # block indices of the non-anchor neighbours
        minv = prev._minv
        m_new = self._m
        k = near.size
        length = dist[near_all]
        a_all = diff[near_all] * (np.sqrt(self.noise.fisher_weight(length)) / length)[:, None]
        a = a_all[~prev.anchors[near_all]]  # (k, d)
        if k:
            cols = (near[:, None] * d + np.arange(d)[None, :]).reshape(-1)
            w = np.einsum("mkp,kp->mk", minv[:, cols].reshape(m_old, k, d), a)
            cap = np.einsum("kp,kpl->kl", a, w[cols].reshape(k, d, k))
            cap = 0.5 * (cap + cap.T)
            cap.flat[:: k + 1] += 1.0
            try:
                chol = np.linalg.cholesky(cap)
            except np.linalg.LinAlgError:
                return None, None
            # X = W L^-T, (m_old, k)
            xw = solve_triangular(chol, w.T, lower=True, check_finite=False).T
        else:
            xw = np.zeros((m_old, 0))
        out = np.empty((m_new, m_new))
        top = out[:m_old, :m_old]
        if self.anchors[-1]:
            np.matmul(xw, xw.T, out=top)
            np.subtract(minv, top, out=top)
        else:
            aa = a_all[prev.anchors[near_all]]
            schur = aa.T @ aa - self._beta * np.eye(d)
            if k:
                # L^-1 A_n^T, (k, d)
                l21t = solve_triangular(chol, a, lower=True, check_finite=False)
                schur += l21t.T @ l21t
                border = xw @ l21t  # W C^-1 A_n^T, (m_old, d)
            else:
                border = np.zeros((m_old, d))
            schur = 0.5 * (schur + schur.T)
            try:
                ls = np.linalg.cholesky(schur)
            except np.linalg.LinAlgError:
                return None, None
            yb = solve_triangular(ls, border.T, lower=True, check_finite=False).T  # B L_S^-T
            np.matmul(np.hstack([xw, yb]), np.hstack([xw, -yb]).T, out=top)
            np.subtract(minv, top, out=top)
            sinv = np.linalg.inv(schur)
            off = border @ sinv
            out[:m_old, m_old:] = off
            out[m_old:, :m_old] = off.T
            out[m_old:, m_old:] = sinv
        # accuracy: the residual of M y = 1 at the level of a fresh factorization's
        y, rowsum = row_sums(out)
        self._bound, fy = self._fim_rows(y)
        shifted_norm = self._bound + self._beta  # >= ||M||_inf
        res = (fy - self._beta * y) - 1.0
        if not np.abs(res).max() <= UPDATE_RTOL * shifted_norm * np.abs(y).max():
            return None, None
        # margin certificate, as in _spd_inverse: lambda_min(M) >= 1 / max row sum of M^-1
        margin = fallback_rtol * max(self._bound, self._beta)
        if margin > 0 and not float(rowsum.max()) * margin < 0.5:
            return None, None
        self._generation = prev._generation + 1
        return out, rowsum

    def _fim_rows(self, y: np.ndarray) -> tuple[float, np.ndarray]:
        """(largest absolute row sum of F_old, F_old y) from the measured pairs; ``y`` empty:
        the bound only. Raises ``InputError`` for coincident robots, as the assembly does."""
        if self._positions_grid is None:
            self._positions_grid = build_grid(self.positions, self.sensing_radius)
        bound, fy, i, j = fim_rows(
            self.positions,
            self._col,
            self.sensing_radius,
            *self.noise.fisher_args,
            COINCIDENT_TOLERANCE,
            np.ascontiguousarray(y, dtype=float),
            *self._positions_grid,
        )
        if i >= 0:
            raise InputError(
                "positions",
                f"robots {i} and {j} coincide; a range between them has no defined direction",
            )
        return bound, fy

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _component_blocks(mat: np.ndarray, n: int, d: int) -> np.ndarray:
        """(d n) x (d n) robot-blocked matrix -> (d, d, n, n): [p, q][j, l] = mat[j d + p, l d + q].

        The per-candidate Gram matrices are then sums of d^2 elementwise products of contiguous
        (n, n) slices, with no gather.
        """
        return np.ascontiguousarray(mat.reshape(n, d, n, d).transpose(1, 3, 0, 2))

    @staticmethod
    def _spd_inverse(mat: np.ndarray, margin: float = 0.0) -> np.ndarray | None:
        """Symmetric inverse of an SPD matrix whose smallest eigenvalue exceeds ``margin``,
        or None when it does not.

        One Cholesky factorization (LAPACK potrf) and the inverse from it (potri): about a third
        of the work of a general inverse. It also certifies the margin in almost every case:
        lambda_min(mat) = 1 / lambda_max(inverse) >= 1 / (the inverse's largest absolute row
        sum); only when that certificate is too weak is ``mat - margin I`` factored as well.
        """
        chol, info = lapack.dpotrf(mat, lower=1, clean=1)
        if info != 0:
            return None
        inv, info = lapack.dpotri(chol, lower=1)
        if info != 0:
            return None
        # potri fills the lower triangle; the strict upper one is still the zeros of ``clean``
        inv = inv + inv.T
        inv.flat[:: len(inv) + 1] *= 0.5
        if margin > 0 and not float(np.abs(inv).sum(axis=1).max()) * margin < 0.5:
            try:
                np.linalg.cholesky(mat - margin * np.eye(len(mat)))
            except np.linalg.LinAlgError:
                return None
        return inv

    def _candidates(self, candidates: np.ndarray) -> np.ndarray:
        cand = np.asarray(candidates, dtype=float)
        if cand.ndim == 1:
            cand = cand[None, :]
        if cand.ndim != 2 or cand.shape[1] != self.dimension:
            raise InputError(
                "candidates",
                f"expected a (c, {self.dimension}) array, got shape {np.shape(candidates)}",
            )
        if not np.all(np.isfinite(cand)):
            raise InputError("candidates", "contains NaN or infinite coordinates")
        return cand

    def _geometry(self, cand: np.ndarray) -> _Geometry:
        """Same arithmetic as ``fim_batch`` so the neighbor sets agree bit for bit.

        The squared distances are computed densely; the square root, the neighbor test and
        the a_j only on the pairs within a hair above the radius squared (a superset: a
        correctly rounded square root below the radius has its square below this bound).
        """
        diff = cand.T[:, :, None] - self._planned.T[:, None, :]  # (d, c, n): x - x_j
        sq = diff[0] * diff[0] + diff[1] * diff[1]
        if self.dimension == 3:
            sq = sq + diff[2] * diff[2]
        rows, cols = np.nonzero(sq < self.sensing_radius**2 * (1.0 + 1e-12))
        dist = np.sqrt(sq[rows, cols])
        keep = dist < self.sensing_radius
        rows, cols, dist = rows[keep], cols[keep], dist[keep]
        close = dist < COINCIDENT_TOLERANCE
        coincident = np.zeros(cand.shape[0], dtype=bool)
        coincident[rows[close]] = True
        safe = np.where(close, 1.0, dist)
        scale = np.sqrt(self.noise.fisher_weight(safe)) / safe
        vals = diff[:, rows, cols] * scale[None]
        return _Geometry(rows, cols, vals, coincident, int(sq.shape[1]))

    @staticmethod
    def _union_columns(mask_n: np.ndarray) -> np.ndarray:
        """Non-anchors that neighbor at least one candidate of the batch.

        The k x k systems are padded to this union: a padded slot has a_j = 0, so it adds an
        identity row and column to I + G and changes nothing else (padding is exact). For a
        batch of nearby candidates in a large network the union is much smaller than n.
        """
        return np.flatnonzero(mask_n.any(axis=0))

    @staticmethod
    def _grams(an: np.ndarray, *blocks: np.ndarray) -> list[np.ndarray]:
        """G_jl = a_j^T B_(j,l) a_l per candidate for each B; ``an`` (d, c, k), B (d, d, k, k)
        shared by the candidates or (d, d, c, k, k) per candidate.

        G = sum_p diag(a_p) (sum_q B_pq diag(a_q)): 3 d^2 elementwise operations on contiguous
        (c, k, k) arrays, no gather and no transposes.
        """
        d = an.shape[0]
        out: list[np.ndarray] = []
        for b in blocks:
            gram: np.ndarray | None = None
            shared = b.ndim == 4  # (d, d, k, k) for all candidates, else (d, d, c, k, k)
            for p in range(d):
                row = (b[p, 0][None] if shared else b[p, 0]) * an[0][:, None, :]
                for q in range(1, d):
                    row += (b[p, q][None] if shared else b[p, q]) * an[q][:, None, :]
                row *= an[p][:, :, None]
                gram = row if gram is None else gram + row
            assert gram is not None  # d >= 2
            out.append(gram)
        return out

    @staticmethod
    def _chunk(k: int) -> int:
        """Candidates per chunk so that the (chunk, k, k) work arrays stay in cache (~300 kB)."""
        return int(np.clip(40_000 // (k * k + 1), 16, 4096))

    @staticmethod
    def _sub_blocks(blocks: np.ndarray, cols: np.ndarray) -> np.ndarray:
        if cols.shape[0] == blocks.shape[-1]:
            return blocks
        return blocks[:, :, cols[:, None], cols[None, :]]

    def _full_fim(self, a: np.ndarray) -> np.ndarray:
        """F_new for every candidate (c, m + d, m + d): blockdiag(F_old, 0) + B B^T.

        Column j of B is robot j's range to the candidate: a_j in robot j's block (non-anchors
        only) and -a_j in the candidate's block.
        """
        c, n, d = a.shape
        m, n_na = self._m, self._n_na
        b = np.zeros((c, m + d, n))
        rows = (np.arange(n_na)[:, None] * d + np.arange(d)[None, :]).reshape(-1)
        b[:, rows, np.repeat(np.arange(n_na), d)] = a[:, :n_na, :].reshape(c, -1)
        b[:, m:, :] = -a.transpose(0, 2, 1)
        full = b @ b.transpose(0, 2, 1)
        full[:, :m, :m] += self.fim_old
        return full

    def _full_spectra(self, a: np.ndarray) -> np.ndarray:
        """Eigenvalues of every candidate's full F_new, chunked to bound memory."""
        out = np.empty((a.shape[0], self._m + self.dimension))
        for start in range(0, a.shape[0], _FULL_CHUNK):
            sl = slice(start, start + _FULL_CHUNK)
            out[sl] = np.linalg.eigvalsh(self._full_fim(a[sl]))
        return out

    # ------------------------------------------------------------------ A bound
    def _a_values(self, geo: _Geometry) -> np.ndarray:
        """-trace(F_new^-1) for each candidate (-inf when singular).

        Block inverse of F_new = [[P, Q], [Q^T, R]] with P = F_old + U U^T, Q = -U A_n^T:
        trace(F_new^-1) = trace(P^-1) + trace(S^-1 Y^T K Y) + trace(S^-1), where
        H = U^T F_old^-1 U, K = U^T F_old^-2 U, Y = (I + H)^-1 A_n^T,
        trace(P^-1) = trace(F_old^-1) - trace((I + H)^-1 K) (Woodbury) and
        S = A_a A_a^T + A_n Y is the Schur complement of P.
        """
        d, c = self.dimension, geo.size
        if c == 0:
            return np.zeros(0)
        self._prepare_a()
        comp, neighbors = geo.dense()
        if self._a_fallback:
            lam = self._full_spectra(comp.transpose(1, 2, 0))
            singular = is_singular_spectrum(lam[:, 0], lam[:, -1])
            tr = np.sum(1.0 / np.where(singular[:, None], 1.0, lam), axis=1)
            return np.where(singular, -np.inf, -tr)
        n_na = self._n_na
        aa = comp[:, :, n_na:]
        s_anchor = np.empty((c, d, d))
        for p in range(d):
            for q in range(p, d):
                s_anchor[:, p, q] = s_anchor[:, q, p] = (aa[p] * aa[q]).sum(axis=1)
        if self._m == 0:
            return self._a_block(s_anchor, None, None, None)
        cols = self._union_columns(neighbors[:, :n_na])
        k = cols.shape[0]
        if k == 0:
            return self._a_block(s_anchor, None, None, None)
        an = comp[:, :, cols]
        finv = self._sub_blocks(self._finv_pq, cols)  # type: ignore[arg-type]
        finv2 = self._sub_blocks(self._finv2_pq, cols)  # type: ignore[arg-type]
        out = np.empty(c)
        step = self._chunk(k)
        for s in range(0, c, step):
            sl = slice(s, s + step)
            out[sl] = self._a_block(s_anchor[sl], an[:, sl], finv, finv2)
        return out

    def _a_block(
        self,
        s_anchor: np.ndarray,
        an: np.ndarray | None,
        finv: np.ndarray | None,
        finv2: np.ndarray | None,
    ) -> np.ndarray:
        """:meth:`_a_values` on one chunk; ``an`` None when no non-anchor neighbors exist."""
        c, d, _ = s_anchor.shape
        tr = np.full(c, self._tr_finv)
        schur = s_anchor.copy()
        extra = None
        if an is not None:
            k = an.shape[2]
            a_c = an.transpose(1, 2, 0)  # (c, k, d)
            h, kk = self._grams(an, finv, finv2)  # type: ignore[arg-type]
            h[:, np.arange(k), np.arange(k)] += 1.0
            z = np.linalg.solve(h, np.concatenate([a_c, kk], axis=2))
            y = z[:, :, :d]
            tr -= np.trace(z[:, :, d:], axis1=1, axis2=2)
            schur += a_c.transpose(0, 2, 1) @ y
            extra = y.transpose(0, 2, 1) @ (kk @ y)
        if d == 2:
            lo = _min_eig_small(schur)
            hi = np.trace(schur, axis1=1, axis2=2) - lo
        else:
            lam_s = np.linalg.eigvalsh(schur)
            lo, hi = lam_s[:, 0], lam_s[:, -1]
        singular = is_singular_spectrum(lo, hi)
        sinv = _inv_small(np.where(singular[:, None, None], np.eye(d), schur))
        tr += np.trace(sinv, axis1=1, axis2=2)
        if extra is not None:
            tr += np.einsum("cpq,cqp->c", sinv, extra)
        return np.where(singular | ~np.isfinite(tr), -np.inf, -tr)

    # ------------------------------------------------------------------ public API
    def neighbor_counts(self, candidates: np.ndarray) -> np.ndarray:
        """Number of planned robots (anchors included) in sensing range of each candidate."""
        return self._geometry(self._candidates(candidates)).counts()

    def check(self, candidates: np.ndarray) -> np.ndarray:
        """For each candidate x (c, d): does the planned network plus x satisfy the LC?"""
        cand = self._candidates(candidates)
        con = self.constraint
        if con.e_active and not self.e_fallback:
            # compiled: coincidence, Lemma 1, interlacing, bound and exact Schur stages
            if self._planned_grid is None:
                self._planned_grid = build_grid(self._planned, self.sensing_radius)
            ok = e_check(
                cand,
                self._planned,
                self._n_na,
                self.sensing_radius,
                *self.noise.fisher_args,
                COINCIDENT_TOLERANCE,
                self._beta,
                self._minv,
                self._mu,
                _BOUND_MARGIN_RTOL,
                self.screen,
                *self._planned_grid,
            )
            if con.a_active:
                idx = np.flatnonzero(ok)
                if idx.size:
                    ok[idx] = self._a_values(self._geometry(cand[idx])) >= con.a_bound
            return ok
        geo = self._geometry(cand)
        ok = ~geo.coincident
        if con.is_trivial:
            return ok
        # Lemma 1: fewer than d neighbors -> F_new singular -> both bounds fail.
        ok &= geo.counts() >= self.dimension
        if con.e_active:  # the fallback: lambda_min of every candidate's full F_new
            idx = np.flatnonzero(ok)
            if idx.size:
                ok[idx] = self._full_spectra(geo.take(idx).a)[:, 0] >= self._beta
        if con.a_active:
            idx = np.flatnonzero(ok)
            if idx.size:
                ok[idx] = self._a_values(geo.take(idx)) >= con.a_bound
        return ok

    def lambda_min(self, candidates: np.ndarray) -> np.ndarray:
        """Exact lambda_min of each candidate's F_new (batched eigvalsh; NaN if coincident)."""
        geo = self._geometry(self._candidates(candidates))
        lam = self._full_spectra(geo.a)[:, 0]
        return np.where(geo.coincident, np.nan, lam)

    def a_optimality(self, candidates: np.ndarray) -> np.ndarray:
        """Exact -trace(F_new^-1) of each candidate (Woodbury route; NaN if coincident)."""
        geo = self._geometry(self._candidates(candidates))
        vals = self._a_values(geo)
        return np.where(geo.coincident, np.nan, vals)
