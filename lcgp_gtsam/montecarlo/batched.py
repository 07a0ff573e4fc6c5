"""Levenberg-Marquardt on a stack of range-only MAP problems at once, in numpy.

The Monte Carlo evaluation solves the same small problem thousands of times: one per trial and
timestep, each a few dozen ranges between at most a few dozen robots. :func:`solve_range_batch`
solves a whole stack of them together, with the iteration GTSAM's ``LevenbergMarquardtOptimizer``
runs for the graph the :class:`~lcgp_gtsam.estimation.localizer.Localizer` builds (one range
factor per measured pair, whitened by its sigma), so that both give the same estimates:

* per problem the dense normal equations ``(J^T J + lambda I) delta = -J^T r`` of its unknown
  positions (the anchors are known; GTSAM holds them by priors so tight that they do not move
  within double precision of the unknowns' steps), one Cholesky factorization per problem on
  the whole stack. The factored matrix is augmented by the right-hand side as its last row
  (and +inf in the corner), so the factorization also does the forward substitution; one
  backward substitution across the stack gives the step;
* GTSAM's damping schedule with its default ``LevenbergMarquardtParams``: lambda starts at
  :data:`LAMBDA_INITIAL`, a step is accepted when the model fidelity (actual over linearized
  cost change) exceeds :data:`MIN_MODEL_FIDELITY` and then lambda is divided by
  :data:`LAMBDA_FACTOR`; otherwise lambda is multiplied by it and the step retried, unless the
  cost change is below ``relative_tolerance`` times the error (the iteration ends without a
  step) or lambda reached :data:`LAMBDA_UPPER_BOUND` (GTSAM gives up; the iteration ends
  without a step). A factorization that fails counts as a rejected step, as GTSAM catches its
  indeterminate-system exception there;
* GTSAM's stopping rule, checked after every iteration: stop when the error decrease is at most
  ``absolute_tolerance``, or at most ``relative_tolerance`` times the previous error, or the
  error is 0, or ``max_iterations`` accepted steps were made. The iteration count is GTSAM's
  too: the number of accepted steps.

Every problem runs its own LM; the stack only shares the numpy calls, and the arithmetic of a
problem does not depend on which other problems are in its stack, so results do not depend on
how problems are grouped. Problems of different structure share a stack by padding: pairs with
weight 0 at the end of a problem's ranges contribute exact zeros to its sums, so the padding
width does not change its results either. Pure numpy; no GTSAM here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

#: GTSAM's ``LevenbergMarquardtParams`` defaults that this solver reproduces.
LAMBDA_INITIAL = 1e-5
LAMBDA_FACTOR = 10.0
LAMBDA_UPPER_BOUND = 1e5
LAMBDA_LOWER_BOUND = 0.0
MIN_MODEL_FIDELITY = 1e-3
#: GTSAM's ``Point2/3`` norm Jacobian below this distance (it uses a vector of ones there).
_NORM_EPS = 1e-10
#: The machine epsilon GTSAM compares the linearized cost change with.
_EPS = float(np.finfo(float).eps)


@dataclass
class BatchSolution:
    """Outcome of :func:`solve_range_batch` for B problems.

    ``estimates`` (B, m, d) unknown positions; ``iterations`` (B,) accepted LM steps;
    ``final_error`` (B,) 0.5 * sum of squared whitened residuals at the estimate. A problem
    whose estimate or error is not finite failed; one with ``iterations >= max_iterations`` ran
    out of iterations.
    """

    estimates: np.ndarray
    iterations: np.ndarray
    final_error: np.ndarray

    @property
    def finite(self) -> np.ndarray:
        """(B,) whether the estimate and the final error are finite."""
        est = self.estimates.reshape(self.estimates.shape[0], -1)
        return np.isfinite(est).all(axis=1) & np.isfinite(self.final_error)


class _Structures:
    """The G structures of a batch: per structure one sparse matrix that maps the per-range
    products of a problem to its augmented normal matrix (see :func:`_augmented`)."""

    def __init__(self, pairs: np.ndarray, weights: np.ndarray, unknown: np.ndarray, n: int, d: int):
        G, K = weights.shape
        m = unknown.shape[0]
        D = m * d
        self.K, self.d, self.D = K, d, D
        A = D + 1  # side of the augmented matrix
        var_of = np.full(n, -1, dtype=np.int64)
        var_of[unknown] = np.arange(m)
        p = np.arange(d)
        # the products of one range: (w u_p)(w u_q) for p >= q, then (w u_p) r
        self.sym = [(a, b) for a in range(d) for b in range(a + 1)]
        c = len(self.sym) + d
        sym_of = np.zeros((d, d), dtype=np.int64)
        for k, (a, b) in enumerate(self.sym):
            sym_of[a, b] = sym_of[b, a] = k
        self.maps: list[sparse.csr_array] = []
        for s in range(G):
            vi, vj = var_of[pairs[s, :, 0]], var_of[pairs[s, :, 1]]
            live = weights[s] != 0
            ok_i, ok_j = (vi >= 0) & live, (vj >= 0) & live
            hi, lo = np.maximum(vi, vj), np.minimum(vi, vj)
            # H: blocks (i, i) +, (j, j) +, (hi, lo) - of J^T J; only the lower triangle
            rows_b = np.stack([vi, vj, hi], axis=1)[..., None, None]  # (K, 3, 1, 1)
            cols_b = np.stack([vi, vj, lo], axis=1)[..., None, None]
            both = ok_i & ok_j
            sign = np.stack([ok_i, ok_j, both], axis=1) * np.array([1.0, 1.0, -1.0])
            r_h = np.broadcast_to(rows_b * d + p[:, None], (K, 3, d, d))
            c_h = np.broadcast_to(cols_b * d + p, (K, 3, d, d))
            out_h = r_h * A + c_h
            src_h = np.broadcast_to(
                (np.arange(K)[:, None, None] * c + sym_of).reshape(K, 1, d, d), out_h.shape
            )
            val_h = np.broadcast_to(sign[..., None, None], out_h.shape) * (r_h >= c_h)
            # the right-hand side -g in the last row: +w r u at i, -w r u at j
            out_g = D * A + np.stack([vi, vj], axis=1)[..., None] * d + p  # (K, 2, d)
            src_g = np.broadcast_to(
                (np.arange(K)[:, None] * c + len(self.sym) + p)[:, None], out_g.shape
            )
            val_g = np.broadcast_to(
                np.stack([1.0 * ok_i, -1.0 * ok_j], axis=1)[..., None], out_g.shape
            )
            keep_h, keep_g = val_h != 0, val_g != 0
            rows = np.concatenate([out_h[keep_h], out_g[keep_g]])
            cols = np.concatenate([src_h[keep_h], src_g[keep_g]])
            vals = np.concatenate([val_h[keep_h], val_g[keep_g]])
            self.maps.append(sparse.csr_array((vals, (rows, cols)), shape=(A * A, K * c)))

    def augmented(
        self, group: np.ndarray, w: np.ndarray, res: np.ndarray, u: np.ndarray
    ) -> np.ndarray:
        """The augmented normal matrices (b, D + 1, D + 1) of problems with structures
        ``group`` (sorted), weights ``w`` and whitened residuals ``res`` (K, b) and unit vectors
        ``u`` (d, K, b): H = J^T J in the lower triangle of the leading D x D block (the upper
        triangle is 0), -J^T r in the last row, +inf in the corner. Its Cholesky factor holds
        L with L L^T = H (once damped) and, in its last row, the solution y of L y = -J^T r."""
        b, D, d = group.shape[0], self.D, self.d
        K = res.shape[0]
        ns = len(self.sym)
        # the per-range products laid out (K, ns + d, b): the sparse maps act on axis 0
        per_range = np.empty((K, ns + d, b))
        wu = w * u  # rows of the whitened Jacobian
        for k, (p, q) in enumerate(self.sym):
            np.multiply(wu[p], wu[q], out=per_range[:, k])
        for p in range(d):
            np.multiply(wu[p], res, out=per_range[:, ns + p])
        prods = per_range.reshape(K * (ns + d), b)
        out = np.empty(((D + 1) * (D + 1), b))
        cuts = np.flatnonzero(np.diff(group)) + 1
        starts, ends = np.concatenate([[0], cuts]), np.concatenate([cuts, [b]])
        for lo, hi in zip(starts.tolist(), ends.tolist(), strict=True):
            out[:, lo:hi] = self.maps[int(group[lo])] @ prods[:, lo:hi]
        # a view (LAPACK copies every matrix into its own buffer anyway)
        aug = out.T.reshape(b, D + 1, D + 1)
        aug[:, D, D] = np.inf
        return aug


def _sum_ranges(a: np.ndarray) -> np.ndarray:
    """Sum over axis 0 of a (K, b) array, in range order for every column: a running sum,
    so that a column's sum does not depend on the other columns (numpy's reductions change
    their summation order with the array's shape)."""
    if not a.shape[0]:
        return np.zeros(a.shape[1:])
    return np.cumsum(a, axis=0)[-1]


def _norms(diff: np.ndarray) -> np.ndarray:
    """Euclidean norms over axis 0 (the d coordinates), element by element."""
    sq = diff[0] * diff[0]
    for p in range(1, diff.shape[0]):
        sq = sq + diff[p] * diff[p]
    return np.sqrt(sq)


def _residuals(
    P: np.ndarray, fi: np.ndarray, fj: np.ndarray, w: np.ndarray, z: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Whitened residuals (K, b) and unit vectors j - i (d, K, b) of the ranges between
    columns ``fi``/``fj`` (K, b) of the positions P (d, rows)."""
    diff = np.take(P, fj, axis=1) - np.take(P, fi, axis=1)  # (d, K, b)
    r = _norms(diff)
    near = r <= _NORM_EPS
    u = diff / np.where(near, 1.0, r)
    if near.any():
        u[:, near] = 1.0
    return w * (r - z), u


def _error(
    P: np.ndarray, fi: np.ndarray, fj: np.ndarray, w: np.ndarray, z: np.ndarray
) -> np.ndarray:
    """0.5 * sum of squared whitened residuals (b,), summed over the K ranges in order."""
    diff = np.take(P, fj, axis=1) - np.take(P, fi, axis=1)
    res = w * (_norms(diff) - z)
    return 0.5 * _sum_ranges(res * res)


def _cholesky(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower Cholesky factors of a stack (lower triangles read) and which ones exist."""
    try:
        return np.linalg.cholesky(A), np.ones(A.shape[0], dtype=bool)
    except np.linalg.LinAlgError:
        pass
    L = np.zeros_like(A)
    ok = np.zeros(A.shape[0], dtype=bool)
    for k in range(A.shape[0]):
        try:
            L[k] = np.linalg.cholesky(A[k])
            ok[k] = True
        except np.linalg.LinAlgError:
            continue
    return L, ok


def _damped_steps(
    aug: np.ndarray, diag: np.ndarray, lam: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Steps delta (b, D) with (H + lam I) delta = -g for a stack of augmented normal matrices
    (:meth:`_Structures.augmented`, their diagonal set here to ``diag + lam``), and which
    systems could be factored (the steps of the others are not finite)."""
    D = diag.shape[1]
    idx = np.arange(D)
    aug[:, idx, idx] = diag + lam[:, None]
    L, ok = _cholesky(aug)
    # L^T delta = y (the last row of L), column by column: once delta_i is known, remove it
    # from the rows above
    x = L[:, D, :D].copy()
    with np.errstate(invalid="ignore", divide="ignore"):
        for i in range(D - 1, -1, -1):
            x[:, i] /= L[:, i, i]
            if i:
                x[:, :i] -= L[:, i, :i] * x[:, i : i + 1]
    return x, ok


#: When at least this fraction of the running problems needs a new linearization, all of
#: them are linearized (exactly the same numbers for the others); below it only those.
_FULL_RELINEARIZATION = 0.5


def solve_range_batch(
    known: np.ndarray,
    unknown: np.ndarray,
    pairs: np.ndarray,
    weights: np.ndarray,
    group: np.ndarray,
    ranges: np.ndarray,
    start: np.ndarray,
    *,
    max_iterations: int,
    relative_tolerance: float,
    absolute_tolerance: float,
) -> BatchSolution:
    """Levenberg-Marquardt MAP estimates of B range-only problems (see the module docstring).

    The problems are built from G structures (e.g. the timesteps of a plan): ``known``
    (G, n, d) positions whose anchor rows are used (the other rows are ignored), ``pairs``
    (G, K, 2) the robots of each range and ``weights`` (G, K) one over its sigma (0: padding,
    ignored). ``unknown`` (m,) the robots to estimate, the same in every problem. Problem b has
    structure ``group[b]`` (non-decreasing), measured ``ranges[b]`` (K,) and starts at
    ``start[b]`` (m, d). The three LM settings are those of GTSAM's ``LevenbergMarquardtParams``.
    """
    known = np.asarray(known, dtype=float)
    unknown = np.asarray(unknown, dtype=np.int64)
    pairs = np.asarray(pairs, dtype=np.int64)
    weights = np.asarray(weights, dtype=float)
    group = np.asarray(group, dtype=np.int64)
    if group.size and np.any(np.diff(group) < 0):
        raise ValueError("group must be non-decreasing (problems sorted by structure)")
    B, m = group.shape[0], unknown.shape[0]
    _, n, d = known.shape
    D = m * d
    structures = _Structures(pairs, weights, unknown, n, d)
    # positions of every problem as columns of P (d, B * n): anchors known, unknowns current
    start_pos = known[group].copy()
    start_pos[:, unknown] = np.asarray(start, dtype=float).reshape(B, m, d)
    P = np.ascontiguousarray(start_pos.reshape(B * n, d).T)
    trial = P.copy()  # positions of the steps being tried
    base = np.arange(B, dtype=np.int64)[:, None] * n
    out_x = np.full((B, m, d), np.nan)
    out_iters = np.zeros(B, dtype=np.int64)
    out_E = np.full(B, np.nan)
    # the state of the problems still running (per-range arrays (K, b)), compacted whenever
    # some finish; the linearization (aug, diag, res, unit, old_lin) only while it is reused
    ids = np.arange(B)
    cols = base + unknown  # (b, m) columns of each problem's unknowns in P
    fi = np.ascontiguousarray((base + pairs[group, :, 0]).T)
    fj = np.ascontiguousarray((base + pairs[group, :, 1]).T)
    w = np.ascontiguousarray(weights[group].T)
    z = np.ascontiguousarray(np.asarray(ranges, dtype=float).T)
    grp = group
    x = P[:, cols].transpose(1, 2, 0)  # (b, m, d)
    E = _error(P, fi, fj, w, z)
    lam = np.full(B, LAMBDA_INITIAL)
    iters = np.zeros(B, dtype=np.int64)
    E_before = E.copy()
    aug = np.zeros((B, D + 1, D + 1))
    diag = np.zeros((B, D))
    old_lin = np.zeros(B)
    res = np.zeros(z.shape)
    unit = np.zeros((d, *z.shape))
    relinearize = np.ones(B, dtype=bool)
    finished = (E <= 0.0) | (max_iterations <= 0) | (m == 0)
    idx = np.arange(D)
    while True:
        if finished.any():
            f = ids[finished]
            out_x[f], out_iters[f], out_E[f] = x[finished], iters[finished], E[finished]
            keep = ~finished
            ids, cols, grp, x, E, lam, iters, E_before, relinearize = (
                a[keep] for a in (ids, cols, grp, x, E, lam, iters, E_before, relinearize)
            )
            fi, fj, w, z = (a[:, keep] for a in (fi, fj, w, z))
            if np.count_nonzero(relinearize) < _FULL_RELINEARIZATION * ids.size:
                aug, diag, old_lin = aug[keep], diag[keep], old_lin[keep]
                res, unit = res[:, keep], unit[:, :, keep]
        if not ids.size:
            break
        n_lin = int(np.count_nonzero(relinearize))
        if n_lin >= _FULL_RELINEARIZATION * ids.size:
            # all of them: the problems that retry a step are linearized again at the same
            # point, which reproduces their linearization exactly (and costs less than picking)
            res, unit = _residuals(P, fi, fj, w, z)
            aug = structures.augmented(grp, w, res, unit)
            diag = aug[:, idx, idx].copy()
            old_lin = 0.5 * _sum_ranges(res * res)
            E_before = E.copy()
        elif n_lin:
            lin = np.flatnonzero(relinearize)
            r_lin, u_lin = _residuals(P, fi[:, lin], fj[:, lin], w[:, lin], z[:, lin])
            res[:, lin], unit[:, :, lin] = r_lin, u_lin
            aug_lin = structures.augmented(grp[lin], w[:, lin], r_lin, u_lin)
            aug[lin] = aug_lin
            diag[lin] = aug_lin[:, idx, idx]
            old_lin[lin] = 0.5 * _sum_ranges(r_lin * r_lin)
            E_before[lin] = E[lin]
        relinearize[:] = False
        # one GTSAM tryLambda for every running problem
        flat_delta, solved = _damped_steps(aug, diag, lam)
        if not solved.all():
            flat_delta[~solved] = 0.0
        delta = flat_delta.reshape(-1, m, d)
        jd = w * _along_ranges(unit, delta, fi, fj, cols, ids, n)
        new_r = res + jd
        lin_change = old_lin - 0.5 * _sum_ranges(new_r * new_r)
        valid = solved & (lin_change >= 0)
        x_new = x + delta
        E_new = np.full(ids.size, np.inf)
        if valid.all():
            trial[:, cols] = x_new.transpose(2, 0, 1)
            E_new = _error(trial, fi, fj, w, z)
        elif valid.any():
            trial[:, cols[valid]] = x_new[valid].transpose(2, 0, 1)
            E_new[valid] = _error(trial, fi[:, valid], fj[:, valid], w[:, valid], z[:, valid])
        cost_change = E - E_new
        measurable = valid & (lin_change > _EPS * old_lin)
        with np.errstate(invalid="ignore", divide="ignore"):
            fidelity = np.where(measurable, cost_change / np.where(measurable, lin_change, 1), 0)
        success = measurable & (fidelity > MIN_MODEL_FIDELITY)
        small = valid & (np.abs(cost_change) < relative_tolerance * E)
        # accepted steps
        x[success] = x_new[success]
        P[:, cols[success]] = x_new[success].transpose(2, 0, 1)
        E[success] = E_new[success]
        lam[success] = np.maximum(LAMBDA_LOWER_BOUND, lam[success] / LAMBDA_FACTOR)
        iters[success] += 1
        # rejected steps: try again with a larger lambda unless the cost change is negligible
        grow = ~success & ~small
        lam[grow] *= LAMBDA_FACTOR
        ended = success | small | (grow & (lam >= LAMBDA_UPPER_BOUND))
        undo = valid & ~success
        if undo.any():
            trial[:, cols[undo]] = P[:, cols[undo]]
        # end of an LM iteration: GTSAM's stopping rule
        decrease = E_before - E
        with np.errstate(invalid="ignore", divide="ignore"):
            relative = decrease / E_before
        converged = (
            (E <= 0.0)
            | ((relative_tolerance != 0) & (relative <= relative_tolerance))
            | (decrease <= absolute_tolerance)
        )
        more = (iters < max_iterations) & ~converged & np.isfinite(E_before)
        relinearize = ended & more
        finished = ended & ~more
    return BatchSolution(estimates=out_x, iterations=out_iters, final_error=out_E)


def _along_ranges(
    unit: np.ndarray,
    delta: np.ndarray,
    fi: np.ndarray,
    fj: np.ndarray,
    cols: np.ndarray,
    ids: np.ndarray,
    n: int,
) -> np.ndarray:
    """(K, b) component along each range's unit vector (d, K, b) of the step of robot j minus
    the step of robot i (anchors do not move), for steps ``delta`` (b, m, d) of the problems
    ``ids`` whose columns in the position array are ``fi``/``fj`` (K, b) and ``cols`` (b, m)."""
    b, _, d = delta.shape
    shift = (np.arange(b) - ids) * n  # from columns of P to columns of a (d, b * n) array
    step = np.zeros((d, b * n))
    step[:, cols + shift[:, None]] = delta.transpose(2, 0, 1)
    dd = np.take(step, fj + shift, axis=1) - np.take(step, fi + shift, axis=1)
    out = unit[0] * dd[0]
    for p in range(1, d):
        out = out + unit[p] * dd[p]
    return out
