"""The localizability constraint (LC) and a fast exact check for adding one robot.

The planner asks, thousands of times per timestep, "if the next robot stood at x, would the
network still satisfy the LC?". :class:`IncrementalLCChecker` answers that for a whole batch of
candidate positions at once, exactly, without eigen-decomposing each candidate's FIM
(docs/localizability.md, section 3):

E-optimality (lambda_min(F_new) >= beta), with M = F_old - beta I positive definite::

    lambda_min(F_new) >= beta  <=>  S = A_a A_a^T + A_n (I_k + G)^-1 A_n^T - beta I  is PSD,
    G = U^T M^-1 U  (k x k, k = number of non-anchor neighbors).

Per candidate the pipeline is (all stages vectorized over candidates, every stage exact):

1. Lemma 1: fewer than d neighbors -> F_new singular -> reject.
2. Cauchy interlacing: lambda_min(F_new) <= lambda_min(A A^T) (the candidate's own diagonal
   block), so A A^T - beta I not PSD -> reject.
3a. A lower bound needing no product with M^-1: U's columns (a_j in robot j's block) are
   disjoint, so U^T U = D = diag(|a_j|^2) and G <= mu D for any mu >= lambda_max(M^-1) (here
   its Gershgorin bound, kept from the setup). Inversion is operator monotone, so
   (I + G)^-1 >= (I + mu D)^-1 and S >= A_a A_a^T - beta I + sum_j a_j a_j^T / (1 + mu |a_j|^2):
   O(k) per candidate. In a large, well-conditioned network this alone accepts most of the
   candidates that reach it (benchmarks/README.md).
3b. Rigorous lower bounds on S accept most clearly-good candidates without any k x k solve. For
   every t in (0, 1], (I + G)^-1 >= (2t - t^2) I - t^2 G (the tangent line of the convex
   1 / (1 + g) at g = 1/t - 1 lies below it, and G is symmetric PSD), hence
   S >= A_a A_a^T - beta I + (2t - t^2) A_n A_n^T - t^2 A_n G A_n^T, where
   A_n G A_n^T = V^T M^-1 V (V = U A_n^T, m x d) costs one GEMM for the whole batch. A bound
   that is PSD with a safety margin accepts the candidate.
4. The rest get the exact Schur test: one batched Cholesky of [[I + G, A_n^T], [A_n, C]]
   (padded, exactly, to the non-anchors that neighbor any candidate of the batch) whose
   trailing block yields A_n (I + G)^-1 A_n^T.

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
from scipy.linalg import lapack

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.fim import (
    fim_numpy,
    is_singular_spectrum,
)
from lcgp_gtsam.estimation.graph import (
    COINCIDENT_TOLERANCE,
    check_anchors,
    check_positions,
    check_radius,
)
from lcgp_gtsam.model.constraints import LocalizabilityConstraint
from lcgp_gtsam.model.noise import RangeNoise

#: The interpolation parameters t of the lower-bound family of stage 3 (t = 1 is I - G).
_BOUND_TS = np.array([1.0, 0.7, 0.5, 0.35, 0.2])
#: A lower bound must clear zero by this (relative to the scale of A A^T) to accept.
_BOUND_MARGIN_RTOL = 1e-9
#: Candidates per chunk of the exact Schur stage (bounds the gathered (d, d, c, k, k) blocks).
_EXACT_CHUNK = 32
#: A batch, or a chunk, shares one system over the union of its candidates' neighbors unless
#: that costs this many times more than per-candidate systems: the factor is the cost of
#: gathering M^-1's blocks per candidate relative to a shared system of the same size.
_GATHER_OVERHEAD = 2.0
#: Candidates per chunk in the full-F_new fallback (bounds the (c, D, D) memory).
_FULL_CHUNK = 1024


#: OpenBLAS runs a GEMM multithreaded above m * n * k = 4 * 65536; when the other cores are
#: busy its threads wait on each other, which costs more than the product itself. Products
#: split into blocks below that size stay single-threaded (benchmarks/README.md compares).
_SINGLE_THREAD_GEMM_FLOPS = 4 * 65536


def _rowwise_gemm(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``x @ y`` for a tall ``x``, in row chunks small enough for single-threaded OpenBLAS."""
    rows = max(1, _SINGLE_THREAD_GEMM_FLOPS // max(1, y.shape[0] * y.shape[1]))
    if x.shape[0] <= rows:
        return x @ y
    out = np.empty((x.shape[0], y.shape[1]))
    for start in range(0, x.shape[0], rows):
        np.matmul(x[start : start + rows], y, out=out[start : start + rows])
    return out


def _min_eig_small(s: np.ndarray) -> np.ndarray:
    """lambda_min of a stack of 2x2 (closed form) or 3x3 symmetric matrices."""
    if s.shape[-1] == 2:
        half_tr = 0.5 * (s[..., 0, 0] + s[..., 1, 1])
        half_diff = 0.5 * (s[..., 0, 0] - s[..., 1, 1])
        return half_tr - np.hypot(half_diff, s[..., 0, 1])
    return np.linalg.eigvalsh(s)[..., 0]


def _psd_small(s: np.ndarray) -> np.ndarray:
    """PSD test of a stack of 2x2 or 3x3 symmetric matrices: all principal minors >= 0.

    Sylvester's criterion over *all* principal minors is exact for semidefiniteness and needs
    no eigen-decomposition, which matters when it runs on every candidate.
    """
    s00, s11 = s[..., 0, 0], s[..., 1, 1]
    s01 = s[..., 0, 1]
    if s.shape[-1] == 2:
        return (s00 >= 0) & (s11 >= 0) & (s00 * s11 - s01 * s01 >= 0)
    s22, s02, s12 = s[..., 2, 2], s[..., 0, 2], s[..., 1, 2]
    m01 = s00 * s11 - s01 * s01
    m02 = s00 * s22 - s02 * s02
    m12 = s11 * s22 - s12 * s12
    det = s00 * m12 - s01 * (s01 * s22 - s12 * s02) + s02 * (s01 * s12 - s11 * s02)
    return (s00 >= 0) & (s11 >= 0) & (s22 >= 0) & (m01 >= 0) & (m02 >= 0) & (m12 >= 0) & (det >= 0)


#: The entries (p, q), p <= q, of a symmetric d x d matrix, in the order ``_symmetric`` reads.
_UPPER = {d: [(p, q) for p in range(d) for q in range(p, d)] for d in (2, 3)}


def _symmetric(entries: np.ndarray, d: int) -> np.ndarray:
    """(c, d, d) symmetric matrices from their upper entries (len(_UPPER[d]), c)."""
    out = np.empty((entries.shape[1], d, d))
    for e, (p, q) in enumerate(_UPPER[d]):
        out[:, p, q] = entries[e]
        if q != p:
            out[:, q, p] = entries[e]
    return out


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
    the pairs only; ``dense`` builds the (component-major) arrays of a subset for the matrix
    stages. Component-major storage keeps every per-component operation on contiguous memory.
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

    def dense(
        self, idx: np.ndarray | None = None, columns: int | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(comp (d, c', k), neighbors (c', k)) for candidates ``idx`` (default: all) and the
        first ``columns`` planned robots (default: all); zero / False off the pairs."""
        k = self.n_planned if columns is None else columns
        rows, cols, vals = self.rows, self.cols, self.vals
        if columns is not None and columns < self.n_planned:
            keep = cols < columns
            rows, cols, vals = rows[keep], cols[keep], vals[:, keep]
        if idx is None:
            c = self.size
        else:
            c = len(idx)
            where = np.full(self.size, -1, dtype=np.intp)
            where[idx] = np.arange(c)
            rows = where[rows]
            keep = rows >= 0
            rows, cols, vals = rows[keep], cols[keep], vals[:, keep]
        comp = np.zeros((vals.shape[0], c, k))
        comp[:, rows, cols] = vals
        neighbors = np.zeros((c, k), dtype=bool)
        neighbors[rows, cols] = True
        return comp, neighbors

    @property
    def comp(self) -> np.ndarray:
        """The a_j of every candidate and planned robot, (d, c, n_planned)."""
        return self.dense()[0]

    @property
    def neighbors(self) -> np.ndarray:
        return self.dense()[1]

    @property
    def a(self) -> np.ndarray:
        """The a_j in (c, n_planned, d) layout (for the matrix stages)."""
        return self.comp.transpose(1, 2, 0)


class IncrementalLCChecker:
    """Exact LC check of one more (non-anchor) robot against a fixed planned network.

    Build one per (timestep, planned set); the O(m^3) work (F_old, its inverses) happens here
    once, and :meth:`check` costs a few small vectorized operations per candidate.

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
    ) -> None:
        pos = np.asarray(planned_positions, dtype=float)
        if pos.ndim == 2 and pos.shape[0] == 0:
            if pos.shape[1] not in (2, 3):
                raise InputError("planned_positions", "dimension must be 2 or 3")
        else:
            pos = check_positions(pos, "planned_positions")
        n, d = pos.shape
        anchors = check_anchors(planned_anchors, n, "planned_anchors")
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
        self._sorted_t = np.ascontiguousarray(
            pos[np.concatenate([na, np.flatnonzero(anchors)])].T
        )  # (d, n)
        self.fim_old = (
            fim_numpy(pos, anchors, self.sensing_radius, noise) if n_na else np.zeros((0, 0))
        )
        # Upper bound on lambda_max(F_old) (Gershgorin: largest absolute row sum), so that the
        # margin tests below need one Cholesky each instead of an eigendecomposition.
        self._lambda_max_bound = float(np.abs(self.fim_old).sum(axis=1).max()) if m else 0.0

        # E bound: M^-1 with M = F_old - beta I, only when M is safely positive definite:
        # lambda_min(F_old) - beta > fallback_rtol * max(lambda_max, beta), tested (with the
        # bound for lambda_max, so never more permissive) by a Cholesky of the shifted matrix.
        self._beta = float(constraint.e_bound) if constraint.e_active else 0.0  # type: ignore[arg-type]
        self._minv_pq: np.ndarray | None = None
        self._minv_cm: np.ndarray | None = None
        self._minv_flat = np.zeros((d, d, 0))
        self._mu = math.inf
        self.e_fallback = False
        if constraint.e_active and m:
            margin = fallback_rtol * max(self._lambda_max_bound, self._beta)
            minv = self._spd_inverse(self.fim_old - self._beta * np.eye(m), margin)
            if minv is None:
                self.e_fallback = True
            else:
                self._minv_pq = self._component_blocks(minv, n_na, d)
                self._minv_flat = self._minv_pq.reshape(d, d, n_na * n_na)
                # Component-major layout (index p * n_na + j) for the bound stage's GEMM.
                self._minv_cm = np.ascontiguousarray(
                    self._minv_pq.transpose(0, 2, 1, 3).reshape(m, m)
                )
                # mu >= lambda_max(M^-1) (Gershgorin), widened against the rounding of the
                # computed inverse, for stage 3a
                self._mu = float(np.abs(minv).sum(axis=1).max()) * (1.0 + 1e-6)

        # A bound (and the A value): F_old^-1 and F_old^-2 for the Woodbury route, prepared
        # lazily so that E-only checkers (the common case) do not pay for them.
        self._finv_pq: np.ndarray | None = None
        self._finv2_pq: np.ndarray | None = None
        self._tr_finv = 0.0
        self._a_ready = False
        self._a_fallback = False
        if constraint.a_active:
            self._prepare_a()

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
    def a_fallback(self) -> bool:
        """Whether A values come from the full F_new spectrum (F_old singular/ill-conditioned)."""
        self._prepare_a()
        return self._a_fallback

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
        diff = cand.T[:, :, None] - self._sorted_t[:, None, :]  # (d, c, n): x - x_j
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
        scale = np.sqrt(self.noise.weight(safe)) / safe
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

    # ------------------------------------------------------------------ E bound
    def _e_ok(self, geo: _Geometry) -> np.ndarray:
        """E test lambda_min(F_new) >= beta for candidates that passed the Lemma 1 filter."""
        if self.e_fallback:
            return self._full_spectra(geo.a)[:, 0] >= self._beta
        d, c = self.dimension, geo.size
        n_na, beta = self._n_na, self._beta
        eye = np.eye(d)
        rows, vals = geo.rows, geo.vals
        anchor_pair = geo.cols >= n_na
        # per pair a_p a_q for the entries p <= q; n1 = A_n A_n^T and c0 = A_a A_a^T - beta I
        # summed over the pairs in one bincount (entry, candidate, anchor or not)
        upper = _UPPER[d]
        prods = np.empty((len(upper), rows.shape[0]))
        for e, (p, q) in enumerate(upper):
            np.multiply(vals[p], vals[q], out=prods[e])
        key = 2 * rows + anchor_pair
        keys = (key[None, :] + (2 * c) * np.arange(len(upper))[:, None]).reshape(-1)
        sums = np.bincount(keys, prods.reshape(-1), minlength=2 * c * len(upper))
        sums = sums.reshape(len(upper), c, 2)
        n1 = _symmetric(sums[:, :, 0], d)
        c0 = _symmetric(sums[:, :, 1], d)
        c0 -= beta * eye
        prod = {pq: prods[e] for e, pq in enumerate(upper)}
        prod.update({(q, p): prods[e] for e, (p, q) in enumerate(upper)})
        # Stage 2 (interlacing): the candidate's own block must already clear beta.
        ok = _psd_small(c0 + n1)
        if self._minv_cm is None:  # no planned non-anchors: S = A A^T - beta I exactly
            return ok
        todo = np.flatnonzero(ok)
        if todo.size == 0:
            return ok
        if not self.screen:
            an, mask_n = geo.dense(todo, n_na)
            ok[todo] = self._e_exact(an, mask_n, n1[todo], c0[todo])
            return ok
        margin = _BOUND_MARGIN_RTOL * (np.abs(c0 + n1).max(axis=(1, 2)) + beta)
        # Stage 3a: S >= c0 + sum_j a_j a_j^T / (1 + mu |a_j|^2), no M^-1 product needed.
        na_pair = np.flatnonzero(~anchor_pair)
        pn = prods[:, na_pair]  # (entries, pairs with a non-anchor)
        sq_norm = pn[0].copy()
        for e, (p, q) in enumerate(upper):
            if e and p == q:
                sq_norm += pn[e]
        pn *= 1.0 / (1.0 + self._mu * sq_norm)
        keys = (rows[na_pair][None, :] + c * np.arange(len(upper))[:, None]).reshape(-1)
        x = np.bincount(keys, pn.reshape(-1), minlength=c * len(upper)).reshape(len(upper), c)
        lb = c0 - margin[:, None, None] * eye
        lb += _symmetric(x, d)
        todo = todo[~_psd_small(lb[todo])]
        if todo.size == 0:
            return ok
        ct = todo.size
        n1, c0, margin = n1[todo], c0[todo], margin[todo]
        an, mask_n = geo.dense(todo, n_na)  # (d, ct, n_na)
        # Stage 3b: rigorous lower bounds. V = U A_n^T; column r has block j equal to a_j a_jr,
        # stored component-major (index p * n_na + j) to match self._minv_cm.
        v = np.empty((d, ct, d, n_na))
        for p in range(d):
            for r in range(p, d):
                np.multiply(an[p], an[r], out=v[r, :, p, :])
                if r != p:
                    v[p, :, r, :] = v[r, :, p, :]
        v = v.reshape(d, ct, d * n_na)
        w = _rowwise_gemm(v.reshape(d * ct, -1), self._minv_cm).reshape(d, ct, -1)
        n2 = np.empty((ct, d, d))  # A_n G A_n^T = V^T M^-1 V
        for r in range(d):
            for s in range(r, d):
                n2[:, r, s] = n2[:, s, r] = np.einsum("cm,cm->c", v[r], w[s])
        ts = _BOUND_TS[:, None, None, None]
        bounds = (c0 - margin[:, None, None] * eye)[None] + (2 * ts - ts * ts) * n1[None]
        bounds -= (ts * ts) * n2[None]
        accepted = np.any(_psd_small(bounds), axis=0)
        rest = np.flatnonzero(~accepted)
        if rest.size:
            ok[todo[rest]] = self._e_exact(an[:, rest], mask_n[rest], n1[rest], c0[rest])
        return ok

    def _e_exact(
        self, an: np.ndarray, mask_n: np.ndarray, n1: np.ndarray, c0: np.ndarray
    ) -> np.ndarray:
        """Stage 4: the exact Schur test, one batched Cholesky per chunk of candidates.

        ``an`` (d, c, n_na) are the non-anchor a_j by component. The trailing d x d block of
        the Cholesky factor of [[I + G, A_n^T], [A_n, C]] gives C - A_n (I + G)^-1 A_n^T; with
        C = A_n A_n^T + I the matrix is positive definite (as (I + G)^-1 <= I), so the
        factorization cannot fail, and S = c0 + C - (that block).

        Candidates are chunked in order of their neighbor count. A chunk's systems are built
        on the union of its candidates' non-anchor neighbors with M^-1's blocks shared (small
        networks), or, when that union is much larger than the candidates' own neighbor sets
        (large networks, batches spread over a large area), on each candidate's own neighbors
        with M^-1's blocks gathered per candidate, so the systems stay as small as the sensing
        graph's degree. Either way a padded slot has a_j = 0: it adds an identity row and
        column to I + G and changes nothing else (padding is exact).
        """
        d, c = an.shape[0], an.shape[1]
        counts = mask_n.sum(axis=1)
        cols = self._union_columns(mask_n)
        if self._share(cols, counts, an.shape[0]):  # small networks: the whole batch at once
            return self._e_exact_shared(an, n1, c0, cols)
        out = np.empty(c, dtype=bool)
        order = np.argsort(counts, kind="stable")
        for s in range(0, c, _EXACT_CHUNK):
            sel = order[s : s + _EXACT_CHUNK]
            own = mask_n[sel]
            cols = self._union_columns(own)
            if self._share(cols, counts[sel], an.shape[0]):
                out[sel] = self._e_exact_shared(an[:, sel], n1[sel], c0[sel], cols)
                continue
            k = int(counts[sel[-1]])
            # each candidate's neighbor columns first (stable: in index order), then padding
            # by non-neighbor columns, whose a_j are zero
            idx = np.argsort(~own, axis=1, kind="stable")[:, :k]  # (cs, k)
            a_own = np.take_along_axis(an[:, sel], idx[None], axis=2)  # (d, cs, k)
            # one flat take of M^-1's (j, l) blocks: far cheaper than a 2-D fancy index
            flat = (idx[:, :, None] * self._n_na + idx[:, None, :]).reshape(-1)
            blocks = np.take(self._minv_flat, flat, axis=2).reshape(d, d, len(sel), k, k)
            out[sel] = self._e_exact_block(a_own, n1[sel], c0[sel], blocks)
        return out

    @staticmethod
    def _share(cols: np.ndarray, counts: np.ndarray, d: int) -> bool:
        """Whether one system over the union ``cols`` beats per-candidate systems (cost model:
        a Cholesky per candidate, cubic in its size; gathering costs _GATHER_OVERHEAD)."""
        own_cost = float(np.mean((counts.astype(float) + d) ** 3)) if len(counts) else 0.0
        return float(len(cols) + d) ** 3 <= _GATHER_OVERHEAD * own_cost

    def _e_exact_shared(
        self, an: np.ndarray, n1: np.ndarray, c0: np.ndarray, cols: np.ndarray
    ) -> np.ndarray:
        """The exact test with one system over the neighbor union ``cols`` for all candidates
        (M^-1's blocks shared), in cache-sized chunks."""
        if len(cols) == 0:
            return _psd_small(c0)
        blocks = self._sub_blocks(self._minv_pq, cols)  # type: ignore[arg-type]
        an = an[:, :, cols]
        out = np.empty(an.shape[1], dtype=bool)
        step = self._chunk(len(cols))
        for s in range(0, an.shape[1], step):
            sl = slice(s, s + step)
            out[sl] = self._e_exact_block(an[:, sl], n1[sl], c0[sl], blocks)
        return out

    def _e_exact_block(
        self, an: np.ndarray, n1: np.ndarray, c0: np.ndarray, blocks: np.ndarray
    ) -> np.ndarray:
        """:meth:`_e_exact` on one cache-sized chunk (``an``, ``blocks`` restricted to k)."""
        d, c, k = an.shape
        aug = np.empty((c, k + d, k + d))
        aug[:, :k, :k] = self._grams(an, blocks)[0]
        aug[:, np.arange(k), np.arange(k)] += 1.0
        for p in range(d):
            aug[:, :k, k + p] = an[p]
            aug[:, k + p, :k] = an[p]
        cap = n1 + np.eye(d)
        aug[:, k:, k:] = cap
        chol = np.linalg.cholesky(aug)
        tail = chol[:, k:, k:]
        x = cap - tail @ tail.transpose(0, 2, 1)  # = A_n (I + G)^-1 A_n^T
        return _psd_small(c0 + x)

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
        geo = self._geometry(self._candidates(candidates))
        ok = ~geo.coincident
        if self.constraint.is_trivial:
            return ok
        # Lemma 1: fewer than d neighbors -> F_new singular -> both bounds fail.
        ok &= geo.counts() >= self.dimension
        if self.constraint.e_active:
            idx = np.flatnonzero(ok)
            if idx.size:
                ok[idx] = self._e_ok(geo if idx.size == geo.size else geo.take(idx))
        if self.constraint.a_active:
            idx = np.flatnonzero(ok)
            if idx.size:
                ok[idx] = self._a_values(geo.take(idx)) >= self.constraint.a_bound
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
