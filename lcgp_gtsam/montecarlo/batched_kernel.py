"""GTSAM's Levenberg-Marquardt on range-only MAP problems, one problem at a time, compiled.

:func:`lm_solve` runs the iteration of :mod:`lcgp_gtsam.montecarlo.batched` (its module
docstring states the semantics) on one problem; the two drivers loop it over many:
:func:`solve_padded` over problems given as padded structures, :func:`solve_trials` over the
(trial, timestep, ensemble member) solves of Monte Carlo trials, where a "previous" start
chains a trial's timesteps. Per LM try and problem:

* the linearization at the current estimate: per range, in range order, the whitened residual
  ``w (|x_j - x_i| - z)`` and the unit vector ``(x_j - x_i) / |x_j - x_i|`` (GTSAM's vector of
  ones below :data:`NORM_EPS`), accumulated into the upper triangle of the dense normal matrix
  ``J^T J`` of the unknowns and the right-hand side ``-J^T r`` (anchors are known and add
  nothing). A range of weight 0 is skipped (padding);
* the damped system ``(J^T J + lambda I) delta = -J^T r``: an in-place Cholesky factorization
  ``U^T U`` (row-oriented, so that the updates run along contiguous rows) of the matrix with
  the right-hand side as an extra column, which gives the forward substitution with the factor;
  then the backward substitution. A pivot that is not positive (or NaN) is a failed
  factorization: a rejected step;
* the linearized and the actual error of the step, GTSAM's acceptance test and its lambda
  update and stopping rule.

The array indices of the normal-matrix loops are unsigned (``np.uint64``): numba then compiles
no negative-index handling into them, which lets LLVM vectorize the factorization's row updates.

A problem's arithmetic depends only on its own data, so results do not depend on which other
problems a call solves or in which order. No GTSAM here.
"""

from __future__ import annotations

import math

import numpy as np

from lcgp_gtsam._jit import jit

#: GTSAM's ``LevenbergMarquardtParams`` defaults that the solver reproduces.
LAMBDA_INITIAL = 1e-5
LAMBDA_FACTOR = 10.0
LAMBDA_UPPER_BOUND = 1e5
LAMBDA_LOWER_BOUND = 0.0
MIN_MODEL_FIDELITY = 1e-3
#: GTSAM's ``Point2/3`` norm Jacobian below this distance (it uses a vector of ones there).
NORM_EPS = 1e-10
#: The machine epsilon GTSAM compares the linearized cost change with.
EPS = float(np.finfo(float).eps)


@jit
def _error(pos: np.ndarray, pairs: np.ndarray, weights: np.ndarray, ranges: np.ndarray) -> float:
    """0.5 * sum of squared whitened residuals at positions ``pos`` (n, d), in range order."""
    d = pos.shape[1]
    total = 0.0
    for k in range(pairs.shape[0]):
        w = weights[k]
        if w == 0.0:
            continue
        i, j = pairs[k, 0], pairs[k, 1]
        diff = pos[j, 0] - pos[i, 0]
        sq = diff * diff
        for p in range(1, d):
            diff = pos[j, p] - pos[i, p]
            sq = sq + diff * diff
        res = w * (math.sqrt(sq) - ranges[k])
        total += res * res
    return 0.5 * total


@jit
def _linearize(
    pos: np.ndarray,
    var_of: np.ndarray,
    pairs: np.ndarray,
    weights: np.ndarray,
    ranges: np.ndarray,
    normal: np.ndarray,
    res: np.ndarray,
    unit: np.ndarray,
) -> float:
    """The normal equations at ``pos`` (n, d), d = 2 or 3: ``normal`` (D, D + 1) gets the
    upper triangle of J^T J and, as its last column, -J^T r (every entry summed over the ranges
    in range order); ``res`` (K,) the whitened residuals, ``unit`` (K, d) the unit vectors
    j - i. Returns 0.5 * sum res^2."""
    d = pos.shape[1]
    D = normal.shape[0]
    W = np.uint64(D + 1)
    for a in range(np.uint64(D)):
        for b in range(a, W):
            normal[a, b] = 0.0
    rhs = np.uint64(D)
    one, two = np.uint64(1), np.uint64(2)
    total = 0.0
    for k in range(pairs.shape[0]):
        w = weights[k]
        if w == 0.0:
            res[k] = 0.0
            continue
        i, j = pairs[k, 0], pairs[k, 1]
        x0 = pos[j, 0] - pos[i, 0]
        x1 = pos[j, 1] - pos[i, 1]
        x2 = pos[j, 2] - pos[i, 2] if d == 3 else 0.0
        sq = x0 * x0
        sq = sq + x1 * x1
        if d == 3:
            sq = sq + x2 * x2
        r = math.sqrt(sq)
        if r <= NORM_EPS:
            u0 = u1 = u2 = 1.0
        else:
            u0, u1, u2 = x0 / r, x1 / r, x2 / r
        unit[k, 0] = u0
        unit[k, 1] = u1
        if d == 3:
            unit[k, 2] = u2
        rk = w * (r - ranges[k])
        res[k] = rk
        total += rk * rk
        # the products of the whitened Jacobian row (w u) of this range
        w0, w1, w2 = w * u0, w * u1, w * u2
        p00, p10, p11 = w0 * w0, w1 * w0, w1 * w1
        p20, p21, p22 = w2 * w0, w2 * w1, w2 * w2
        g0, g1, g2 = w0 * rk, w1 * rk, w2 * rk
        vi, vj = var_of[i], var_of[j]
        for side in range(2):  # the blocks (i, i) and (j, j): + (w u)(w u)^T
            v = vi if side == 0 else vj
            if v < 0:
                continue
            o = np.uint64(v * d)
            normal[o, o] += p00
            normal[o, o + one] += p10
            normal[o + one, o + one] += p11
            if d == 3:
                normal[o, o + two] += p20
                normal[o + one, o + two] += p21
                normal[o + two, o + two] += p22
            if side == 0:  # -J^T r: + w r u at i, - w r u at j
                normal[o, rhs] += g0
                normal[o + one, rhs] += g1
                if d == 3:
                    normal[o + two, rhs] += g2
            else:
                normal[o, rhs] -= g0
                normal[o + one, rhs] -= g1
                if d == 3:
                    normal[o + two, rhs] -= g2
        if vi >= 0 and vj >= 0:  # the block (min, max): - (w u)(w u)^T
            lo, hi = np.uint64(min(vi, vj) * d), np.uint64(max(vi, vj) * d)
            normal[lo, hi] -= p00
            normal[lo, hi + one] -= p10
            normal[lo + one, hi] -= p10
            normal[lo + one, hi + one] -= p11
            if d == 3:
                normal[lo, hi + two] -= p20
                normal[lo + one, hi + two] -= p21
                normal[lo + two, hi] -= p20
                normal[lo + two, hi + one] -= p21
                normal[lo + two, hi + two] -= p22
    return 0.5 * total


@jit
def _damped_step(normal: np.ndarray, lam: float, factor: np.ndarray, delta: np.ndarray) -> bool:
    """delta (D,) with (J^T J + lam I) delta = -J^T r from ``normal`` (:func:`_linearize`),
    factored in ``factor`` (D, D + 1); False when the factorization fails (delta undefined).

    Row i of the factor U (U^T U = J^T J + lam I, the last column the forward substitution
    y with U^T y = -J^T r) is its row of the matrix minus ``U[j, i] * U[j, i:]`` for every
    earlier row j in order, then divided by the square root of its pivot. Four earlier rows
    are taken per pass over row i (the same subtractions in the same order, fewer passes)."""
    D = normal.shape[0]
    W = np.uint64(D + 1)
    one, two, three, four = np.uint64(1), np.uint64(2), np.uint64(3), np.uint64(4)
    for i in range(np.uint64(D)):
        for b in range(i, W):
            factor[i, b] = normal[i, b]
        factor[i, i] = normal[i, i] + lam
        j = np.uint64(0)
        while j + four <= i:
            f0, f1 = factor[j, i], factor[j + one, i]
            f2, f3 = factor[j + two, i], factor[j + three, i]
            for b in range(i, W):
                x = factor[i, b]
                x = x - f0 * factor[j, b]
                x = x - f1 * factor[j + one, b]
                x = x - f2 * factor[j + two, b]
                x = x - f3 * factor[j + three, b]
                factor[i, b] = x
            j += four
        while j < i:
            f0 = factor[j, i]
            for b in range(i, W):
                factor[i, b] = factor[i, b] - f0 * factor[j, b]
            j += one
        pivot = factor[i, i]
        if not pivot > 0.0:
            return False
        uii = math.sqrt(pivot)
        factor[i, i] = uii
        for b in range(i + one, W):
            factor[i, b] = factor[i, b] / uii
    # U delta = y, from the last unknown up
    for i in range(D - 1, -1, -1):
        s = factor[i, D]
        for b in range(D - 1, i, -1):
            s -= factor[i, b] * delta[b]
        delta[i] = s / factor[i, i]
    return True


@jit
def lm_solve(
    pos: np.ndarray,
    unknown: np.ndarray,
    var_of: np.ndarray,
    pairs: np.ndarray,
    weights: np.ndarray,
    ranges: np.ndarray,
    max_iterations: int,
    relative_tolerance: float,
    absolute_tolerance: float,
    work: np.ndarray,
    trial: np.ndarray,
    res: np.ndarray,
    unit: np.ndarray,
) -> tuple[int, float]:
    """GTSAM's LM on one problem, in place: ``pos`` (n, d) holds the anchors' known positions
    and the unknowns' start (rows ``unknown``, ``var_of`` the inverse map, -1 for anchors), and
    gets the estimate. ``pairs`` (K, 2), ``weights`` (K,) 1/sigma (0: ignored), ``ranges``
    (K,). ``work`` (2 D + 1, D + 1), ``trial`` (n, d), ``res`` (K,) and ``unit`` (K, d) are
    scratch. Returns (accepted steps, final error)."""
    d = pos.shape[1]
    m = unknown.shape[0]
    D = m * d
    normal = work[:D]
    factor = work[D : 2 * D]
    delta = work[2 * D]
    E = _error(pos, pairs, weights, ranges)
    iterations = 0
    if E <= 0.0 or max_iterations <= 0 or m == 0:
        return iterations, E
    lam = LAMBDA_INITIAL
    for a in range(pos.shape[0]):
        for p in range(d):
            trial[a, p] = pos[a, p]
    while True:
        old_lin = _linearize(pos, var_of, pairs, weights, ranges, normal, res, unit)
        E_before = E
        while True:  # GTSAM's tryLambda until a step is accepted or the iteration ends
            solved = _damped_step(normal, lam, factor, delta)
            lin_change = -math.inf
            if solved:
                new_lin = 0.0
                for k in range(pairs.shape[0]):
                    w = weights[k]
                    if w == 0.0:
                        continue
                    # the step of j minus the step of i along the unit vector (anchors: 0)
                    oi, oj = var_of[pairs[k, 0]] * d, var_of[pairs[k, 1]] * d
                    along = 0.0
                    for p in range(d):
                        si = delta[oi + p] if oi >= 0 else 0.0
                        sj = delta[oj + p] if oj >= 0 else 0.0
                        along = unit[k, 0] * (sj - si) if p == 0 else along + unit[k, p] * (sj - si)
                    r = res[k] + w * along
                    new_lin += r * r
                lin_change = old_lin - 0.5 * new_lin
            valid = solved and lin_change >= 0
            E_new = math.inf
            if valid:
                for a in range(m):
                    for p in range(d):
                        trial[unknown[a], p] = pos[unknown[a], p] + delta[a * d + p]
                E_new = _error(trial, pairs, weights, ranges)
            cost_change = E - E_new
            measurable = valid and lin_change > EPS * old_lin
            fidelity = cost_change / lin_change if measurable else 0.0
            success = measurable and fidelity > MIN_MODEL_FIDELITY
            small = valid and abs(cost_change) < relative_tolerance * E
            if success:
                for a in range(m):
                    for p in range(d):
                        pos[unknown[a], p] = trial[unknown[a], p]
                E = E_new
                lam = max(LAMBDA_LOWER_BOUND, lam / LAMBDA_FACTOR)
                iterations += 1
            grow = not success and not small
            if grow:
                lam *= LAMBDA_FACTOR
            if success or small or (grow and lam >= LAMBDA_UPPER_BOUND):
                break
        # end of an LM iteration: GTSAM's stopping rule
        decrease = E_before - E
        relative = decrease / E_before
        converged = (
            E <= 0.0
            or (relative_tolerance != 0 and relative <= relative_tolerance)
            or decrease <= absolute_tolerance
        )
        if iterations >= max_iterations or converged or not math.isfinite(E_before):
            return iterations, E


@jit
def _scratch(n: int, m: int, d: int, K: int) -> tuple[np.ndarray, ...]:
    """The scratch arrays of :func:`lm_solve`: work, trial, res, unit, and the position array."""
    D = m * d
    return (
        np.zeros((2 * D + 1, D + 1)),
        np.zeros((n, d)),
        np.zeros(K),
        np.zeros((K, d)),
        np.zeros((n, d)),
    )


@jit
def _inverse(unknown: np.ndarray, n: int) -> np.ndarray:
    """(n,) the index of each robot among the unknowns, -1 for the anchors."""
    var_of = np.full(n, -1, dtype=np.int64)
    for a in range(unknown.shape[0]):
        var_of[unknown[a]] = a
    return var_of


@jit
def _all_finite(pos: np.ndarray, unknown: np.ndarray, E: float) -> bool:
    """Whether the error E and the unknowns' rows of ``pos`` are finite."""
    if not math.isfinite(E):
        return False
    for a in range(unknown.shape[0]):
        for p in range(pos.shape[1]):
            if not math.isfinite(pos[unknown[a], p]):
                return False
    return True


@jit
def solve_padded(
    known: np.ndarray,
    unknown: np.ndarray,
    pairs: np.ndarray,
    weights: np.ndarray,
    group: np.ndarray,
    ranges: np.ndarray,
    start: np.ndarray,
    max_iterations: int,
    relative_tolerance: float,
    absolute_tolerance: float,
    out_x: np.ndarray,
    out_iterations: np.ndarray,
    out_error: np.ndarray,
) -> None:
    """Problem b: structure ``group[b]`` of ``known`` (G, n, d), ``pairs`` (G, K, 2),
    ``weights`` (G, K); ``ranges[b]`` (K,), start ``start[b]`` (m, d). Fills ``out_x`` (B, m,
    d), ``out_iterations`` (B,) and ``out_error`` (B,)."""
    _, n, d = known.shape
    m = unknown.shape[0]
    var_of = _inverse(unknown, n)
    work, trial, res, unit, pos = _scratch(n, m, d, pairs.shape[1])
    for b in range(group.shape[0]):
        g = group[b]
        pos[:] = known[g]
        for a in range(m):
            pos[unknown[a]] = start[b, a]
        it, E = lm_solve(
            pos,
            unknown,
            var_of,
            pairs[g],
            weights[g],
            ranges[b],
            max_iterations,
            relative_tolerance,
            absolute_tolerance,
            work,
            trial,
            res,
            unit,
        )
        for a in range(m):
            out_x[b, a] = pos[unknown[a]]
        out_iterations[b] = it
        out_error[b] = E


@jit
def solve_trials(
    positions: np.ndarray,
    unknown: np.ndarray,
    pairs: np.ndarray,
    weights: np.ndarray,
    offsets: np.ndarray,
    steps: np.ndarray,
    z: np.ndarray,
    perturb: np.ndarray,
    previous: bool,
    max_iterations: int,
    relative_tolerance: float,
    absolute_tolerance: float,
    out_mean: np.ndarray,
    out_iterations: np.ndarray,
    out_ok: np.ndarray,
) -> None:
    """The solves of N trials at timesteps ``steps`` (G,), each by an ensemble of E members.

    ``positions`` (T, n, d) true positions (the anchors' known ones, the truth start);
    ``pairs`` (P, 2) and ``weights`` (P,) the measured pairs of all timesteps, timestep t at
    ``offsets[t]:offsets[t + 1]``; ``z`` (N, E, P) the noisy ranges. Start of member s of trial
    k at timestep t: the truth, plus ``perturb[k, s, t]`` when ``perturb`` (N, E, T, m, d) is
    not empty; with ``previous`` instead the trial's latest mean estimate (the truth where it
    has none yet). Fills per solve ``out_iterations`` and ``out_ok`` (N, G, E) (estimate and
    error finite), and per trial and timestep ``out_mean`` (N, G, m, d): the mean of the
    member estimates that are ok, summed in member order, NaN when none is."""
    _, n, d = positions.shape
    m = unknown.shape[0]
    N, G, ens = out_iterations.shape
    var_of = _inverse(unknown, n)
    K = 0
    for g in range(G):
        K = max(K, offsets[steps[g] + 1] - offsets[steps[g]])
    work, trial, res, unit, pos = _scratch(n, m, d, K)
    last = np.full((m, d), np.nan)
    start = np.empty((m, d))
    total = np.empty((m, d))
    perturbed = perturb.shape[0] > 0
    for k in range(N):
        last[:] = np.nan
        for g in range(G):
            t = steps[g]
            lo, hi = offsets[t], offsets[t + 1]
            for a in range(m):
                for p in range(d):
                    start[a, p] = positions[t, unknown[a], p]
                    if previous and not math.isnan(last[a, p]):
                        start[a, p] = last[a, p]
            good = 0
            for s in range(ens):
                pos[:] = positions[t]
                for a in range(m):
                    for p in range(d):
                        v = start[a, p]
                        if perturbed:
                            v = v + perturb[k, s, t, a, p]
                        pos[unknown[a], p] = v
                it, E = lm_solve(
                    pos,
                    unknown,
                    var_of,
                    pairs[lo:hi],
                    weights[lo:hi],
                    z[k, s, lo:hi],
                    max_iterations,
                    relative_tolerance,
                    absolute_tolerance,
                    work,
                    trial,
                    res,
                    unit,
                )
                out_iterations[k, g, s] = it
                ok = _all_finite(pos, unknown, E)
                out_ok[k, g, s] = ok
                for a in range(m):
                    for p in range(d):
                        v = pos[unknown[a], p] if ok else 0.0
                        total[a, p] = v if s == 0 else total[a, p] + v
                if ok:
                    good += 1
            for a in range(m):
                for p in range(d):
                    out_mean[k, g, a, p] = total[a, p] / good if good else np.nan
            if good:
                last[:] = out_mean[k, g]
