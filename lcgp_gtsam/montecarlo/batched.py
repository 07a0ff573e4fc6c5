"""Levenberg-Marquardt on many range-only MAP problems, in compiled code.

The Monte Carlo evaluation solves the same small problem thousands of times: one per trial and
timestep, each a few dozen ranges between at most a few dozen robots. :func:`solve_range_batch`
and :func:`solve_range_trials` solve many of them in one call of
:mod:`lcgp_gtsam.montecarlo.batched_kernel`, each problem by the iteration GTSAM's
``LevenbergMarquardtOptimizer`` runs for the graph the
:class:`~lcgp_gtsam.estimation.localizer.Localizer` builds (one range factor per measured
pair, whitened by its sigma), so that both give the same estimates:

* per problem the dense normal equations ``(J^T J + lambda I) delta = -J^T r`` of its unknown
  positions (the anchors are known; GTSAM holds them by priors so tight that they do not move
  within double precision of the unknowns' steps), solved by a Cholesky factorization;
* GTSAM's damping schedule with its default ``LevenbergMarquardtParams`` (the constants of
  :mod:`~lcgp_gtsam.montecarlo.batched_kernel`): lambda starts at ``LAMBDA_INITIAL``
  (1e-5), a step is accepted when the model fidelity (actual over linearized cost change)
  exceeds ``MIN_MODEL_FIDELITY`` (1e-3) and then lambda is divided by ``LAMBDA_FACTOR`` (10);
  otherwise lambda is multiplied by it and the step retried, unless the cost change is below
  ``relative_tolerance`` times the error (the iteration ends without a step) or lambda reached
  ``LAMBDA_UPPER_BOUND`` (1e5; GTSAM gives up, the iteration ends without a step). A step
  whose linearized cost change is negative, and a factorization that fails (a pivot that is
  not positive), count as rejected steps, as GTSAM catches its indeterminate-system exception
  there;
* GTSAM's stopping rule, checked after every iteration: stop when the error decrease is at most
  ``absolute_tolerance``, or at most ``relative_tolerance`` times the previous error, or the
  error is 0, or ``max_iterations`` accepted steps were made. The iteration count is GTSAM's
  too: the number of accepted steps.

Every problem runs its own LM on its own data, so results do not depend on how problems are
grouped into calls, nor on their order. Ranges of weight 0 are ignored, so padding a problem's
ranges does not change its results either. No GTSAM here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lcgp_gtsam.montecarlo.batched_kernel import solve_padded, solve_trials


def _check_indices(name: str, index: np.ndarray, size: int) -> None:
    """ValueError unless every entry of ``index`` is in [0, size) (the compiled code does
    not check its indexing)."""
    if index.size and (index.min() < 0 or index.max() >= size):
        raise ValueError(f"{name}: index outside [0, {size})")


def _check_dimension(d: int) -> None:
    """ValueError unless positions are 2-D or 3-D (what the kernel handles)."""
    if d not in (2, 3):
        raise ValueError(f"positions must be 2-D or 3-D, got dimension {d}")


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
    structure ``group[b]``, measured ``ranges[b]`` (K,) and starts at ``start[b]`` (m, d). The
    three LM settings are those of GTSAM's ``LevenbergMarquardtParams``.
    """
    known = np.ascontiguousarray(known, dtype=float)
    unknown = np.ascontiguousarray(unknown, dtype=np.int64)
    pairs = np.ascontiguousarray(pairs, dtype=np.int64)
    weights = np.ascontiguousarray(weights, dtype=float)
    group = np.ascontiguousarray(group, dtype=np.int64)
    B, m, d = group.shape[0], unknown.shape[0], known.shape[2]
    ranges = np.ascontiguousarray(ranges, dtype=float).reshape(B, pairs.shape[1])
    start = np.ascontiguousarray(start, dtype=float).reshape(B, m, d)
    _check_dimension(d)
    if weights.shape != pairs.shape[:2]:
        raise ValueError(f"weights: shape {weights.shape}, pairs {pairs.shape}")
    _check_indices("group", group, known.shape[0])
    _check_indices("pairs", pairs, known.shape[1])
    _check_indices("unknown", unknown, known.shape[1])
    out_x = np.empty((B, m, d))
    out_iters = np.empty(B, dtype=np.int64)
    out_E = np.empty(B)
    solve_padded(
        known,
        unknown,
        pairs,
        weights,
        group,
        ranges,
        start,
        int(max_iterations),
        float(relative_tolerance),
        float(absolute_tolerance),
        out_x,
        out_iters,
        out_E,
    )
    return BatchSolution(estimates=out_x, iterations=out_iters, final_error=out_E)


@dataclass
class TrialsSolution:
    """Outcome of :func:`solve_range_trials` for N trials, G timesteps, E ensemble members.

    ``mean`` (N, G, m, d): per trial and timestep the mean of the members' finite estimates
    (NaN when none is finite); ``iterations`` (N, G, E) accepted LM steps per solve; ``finite``
    (N, G, E) whether the solve's estimate and final error are finite.
    """

    mean: np.ndarray
    iterations: np.ndarray
    finite: np.ndarray


def solve_range_trials(
    positions: np.ndarray,
    unknown: np.ndarray,
    pairs: np.ndarray,
    weights: np.ndarray,
    offsets: np.ndarray,
    steps: np.ndarray,
    ranges: np.ndarray,
    *,
    perturb: np.ndarray | None,
    previous: bool,
    max_iterations: int,
    relative_tolerance: float,
    absolute_tolerance: float,
) -> TrialsSolution:
    """The MAP solves of Monte Carlo trials (see the module docstring for the LM).

    ``positions`` (T, n, d) the true positions (the anchors' known ones and the truth start);
    ``pairs`` (P, 2) and ``weights`` (P,) one over sigma of the measured pairs of every
    timestep, timestep t at ``offsets[t]:offsets[t + 1]``; ``ranges`` (N, E, P) every trial's
    noisy ranges, E solves (ensemble members) per trial and timestep. The timesteps ``steps``
    (G,) are solved, member s of trial k started at the truth plus ``perturb[k, s, t]`` (N, E,
    T, m, d) if given, or with ``previous`` at the trial's latest mean estimate of an earlier
    timestep of ``steps`` (the truth until it has one); every member of a trial and timestep
    starts at the same point.
    """
    positions = np.ascontiguousarray(positions, dtype=float)
    unknown = np.ascontiguousarray(unknown, dtype=np.int64)
    steps = np.ascontiguousarray(steps, dtype=np.int64)
    ranges = np.ascontiguousarray(ranges, dtype=float)
    N, ens = ranges.shape[:2]
    G, m, d = steps.shape[0], unknown.shape[0], positions.shape[2]
    _check_dimension(d)
    offsets = np.ascontiguousarray(offsets, dtype=np.int64)
    pairs = np.ascontiguousarray(pairs, dtype=np.int64)
    weights = np.ascontiguousarray(weights, dtype=float)
    if weights.shape != pairs.shape[:1]:
        raise ValueError(f"weights: shape {weights.shape}, pairs {pairs.shape}")
    _check_indices("pairs", pairs, positions.shape[1])
    _check_indices("unknown", unknown, positions.shape[1])
    _check_indices("steps", steps, offsets.shape[0] - 1)
    _check_indices("offsets", offsets, min(pairs.shape[0], ranges.shape[2]) + 1)
    if perturb is None:
        perturb = np.zeros((0, 0, 0, 0, 0))
    elif perturb.shape != (N, ens, positions.shape[0], m, d):
        raise ValueError(f"perturb: shape {perturb.shape}, expected (N, E, T, m, d)")
    out_mean = np.empty((N, G, m, d))
    out_iters = np.empty((N, G, ens), dtype=np.int64)
    out_ok = np.empty((N, G, ens), dtype=np.bool_)
    solve_trials(
        positions,
        unknown,
        pairs,
        weights,
        offsets,
        steps,
        ranges,
        np.ascontiguousarray(perturb, dtype=float),
        bool(previous),
        int(max_iterations),
        float(relative_tolerance),
        float(absolute_tolerance),
        out_mean,
        out_iters,
        out_ok,
    )
    return TrialsSolution(mean=out_mean, iterations=out_iters, finite=out_ok)
