"""MAP localization of a range-only network with GTSAM (localizability.md, section 4).

``localize`` is the measurement side of the evaluation: draw (or take) noisy ranges, solve the
factor graph with Levenberg-Marquardt, report per-robot errors. The Monte Carlo evaluation calls
it tens of thousands of times, so it does the minimum per call: one neighbour search, one FIM
eigen-check, one graph, one LM run.

Anchors are held by tight priors (``anchor_sigma``, default 1e-6 m) rather than removed as
constants: GTSAM's point-to-point ``RangeFactor2/3`` needs both ends to be variables, and a prior
1e6 times tighter than any range moves an anchor by a negligible ~1e-12 m. The reported anchor
estimates are their known positions exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import gtsam
import numpy as np

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.fim import fim_numpy, is_singular_spectrum
from lcgp_gtsam.estimation.graph import (
    build_range_graph,
    check_anchors,
    check_not_coincident,
    check_positions,
    check_radius,
    measured_pairs,
    norm_last,
    pair_distances,
)
from lcgp_gtsam.model.noise import RangeNoise


class LocalizationStatus(StrEnum):
    """Outcome of one MAP solve."""

    CONVERGED = "converged"  # LM stopped on its error tolerances
    MAX_ITERATIONS = "max_iterations"  # LM used every allowed iteration
    UNLOCALIZABLE = "unlocalizable"  # singular FIM / indeterminant linear system: no unique MAP
    FAILED = "failed"  # GTSAM raised another error or returned non-finite values


@dataclass
class LocalizationResult:
    """Estimates and errors of one solve.

    ``estimates`` (n, d): anchors at their known positions, NaN rows for the non-anchors when
    the network is unlocalizable or the solve failed. ``errors`` (n,): Euclidean error of each
    robot against the truth (0 for anchors, NaN when not estimated). ``final_error``: the
    graph's nonlinear error (0.5 * sum of squared whitened residuals) at the estimate.
    """

    estimates: np.ndarray
    errors: np.ndarray
    final_error: float
    iterations: int
    status: LocalizationStatus
    anchors: np.ndarray

    @property
    def localized(self) -> bool:
        """Whether the solve produced estimates (converged or ran out of iterations)."""
        return self.status in (LocalizationStatus.CONVERGED, LocalizationStatus.MAX_ITERATIONS)

    @property
    def rms_error(self) -> float:
        """RMS Euclidean error over the non-anchors (NaN when not localized, 0 if none)."""
        err = self.errors[~self.anchors]
        return float(np.sqrt(np.mean(err * err))) if err.size else 0.0


#: Defaults of ``localize``, shared with the Monte Carlo evaluation's batched solver.
MAX_ITERATIONS = 100
RELATIVE_TOLERANCE = 1e-5
ABSOLUTE_TOLERANCE = 1e-5
ANCHOR_SIGMA = 1e-6


def make_lm_params(
    max_iterations: int = MAX_ITERATIONS,
    relative_tolerance: float = RELATIVE_TOLERANCE,
    absolute_tolerance: float = ABSOLUTE_TOLERANCE,
) -> gtsam.LevenbergMarquardtParams:
    """The Levenberg-Marquardt settings ``localize`` uses."""
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(int(max_iterations))
    params.setRelativeErrorTol(float(relative_tolerance))
    params.setAbsoluteErrorTol(float(absolute_tolerance))
    return params


def _initial_positions(
    pos: np.ndarray,
    anchors: np.ndarray,
    init: str | np.ndarray,
    init_sigma: float,
    rng: np.random.Generator | None,
) -> np.ndarray:
    """The LM starting point; anchors always start at their known positions."""
    if isinstance(init, str):
        if init == "truth":
            return pos
        if init == "perturbed":
            if rng is None:
                raise InputError("rng", "init='perturbed' needs a numpy Generator")
            start = pos + rng.normal(0.0, float(init_sigma), pos.shape) * (~anchors)[:, None]
            return start
        raise InputError("init", f"expected 'truth', 'perturbed' or an array, got {init!r}")
    start = np.array(init, dtype=float)
    if start.shape != pos.shape or not np.all(np.isfinite(start)):
        raise InputError("init", f"expected a finite array of shape {pos.shape}")
    start[anchors] = pos[anchors]
    return start


def _unsolved(
    pos: np.ndarray, anchors: np.ndarray, status: LocalizationStatus, iterations: int = 0
) -> LocalizationResult:
    est = np.where(anchors[:, None], pos, np.nan)
    err = np.where(anchors, 0.0, np.nan)
    return LocalizationResult(est, err, float("nan"), iterations, status, anchors)


def localize(
    positions: np.ndarray,
    anchors: np.ndarray,
    sensing_radius: float,
    noise: RangeNoise,
    *,
    ranges: np.ndarray | None = None,
    rng: np.random.Generator | int | None = None,
    init: str | np.ndarray = "truth",
    init_sigma: float = 0.5,
    max_iterations: int = MAX_ITERATIONS,
    relative_tolerance: float = RELATIVE_TOLERANCE,
    absolute_tolerance: float = ABSOLUTE_TOLERANCE,
    lm_params: gtsam.LevenbergMarquardtParams | None = None,
    pairs: np.ndarray | None = None,
    anchor_sigma: float = ANCHOR_SIGMA,
) -> LocalizationResult:
    """MAP-localize the network at true ``positions`` from noisy ranges.

    Ranges are ``ranges`` (aligned with :func:`measured_pairs`, or with ``pairs`` if given) or,
    when None, drawn with ``noise.sample`` from ``rng`` (a Generator or an int seed; required
    then, so that Monte Carlo runs are reproducible). ``init``: "truth" (the CRB comparison
    setting), "perturbed" (truth + N(0, init_sigma^2) on the non-anchors, from ``rng``), or an
    (n, d) array. ``lm_params`` overrides the three tolerance arguments.

    A network whose FIM is singular (lambda_min <= 1e-12 max(1, lambda_max)) has no unique
    MAP estimate: it is reported as ``unlocalizable`` with NaN estimates, without solving, as
    is a GTSAM ``IndeterminantLinearSystemException``. Coincident robots raise ``InputError``.
    """
    pos = check_positions(positions)
    n = pos.shape[0]
    anc = check_anchors(anchors, n)
    r = check_radius(sensing_radius)
    if isinstance(rng, int | np.integer):
        rng = np.random.default_rng(int(rng))
    if rng is not None and not isinstance(rng, np.random.Generator):
        raise InputError("rng", "must be a numpy Generator, an int seed or None")
    pairs_arr = measured_pairs(pos, r) if pairs is None else np.asarray(pairs, dtype=np.int64)
    lengths = pair_distances(pos, pairs_arr)
    check_not_coincident(pos, pairs_arr, lengths)

    fim = fim_numpy(pos, anc, r, noise)
    if fim.shape[0]:
        lam = np.linalg.eigvalsh(fim)
        if is_singular_spectrum(lam[0], lam[-1]):
            return _unsolved(pos, anc, LocalizationStatus.UNLOCALIZABLE)

    if ranges is None:
        if rng is None:
            raise InputError("rng", "pass ranges= or a numpy Generator to draw noisy ranges")
        meas = noise.sample(lengths, rng)
    else:
        meas = np.asarray(ranges, dtype=float).reshape(-1)
    start = _initial_positions(pos, anc, init, init_sigma, rng)
    rg = build_range_graph(
        pos, anc, r, noise, ranges=meas, pairs=pairs_arr, anchor_sigma=anchor_sigma
    )
    params = lm_params or make_lm_params(max_iterations, relative_tolerance, absolute_tolerance)
    limit = params.getMaxIterations()
    try:
        optimizer = gtsam.LevenbergMarquardtOptimizer(rg.graph, rg.values(start), params)
        result = optimizer.optimize()
    except RuntimeError as exc:  # GTSAM's exceptions arrive as RuntimeError
        if "ndeterminant" in str(exc):
            return _unsolved(pos, anc, LocalizationStatus.UNLOCALIZABLE)
        return _unsolved(pos, anc, LocalizationStatus.FAILED)
    est = rg.positions_from(result)
    final_error = float(optimizer.error())
    iterations = int(optimizer.iterations())
    if not (np.all(np.isfinite(est)) and np.isfinite(final_error)):
        return _unsolved(pos, anc, LocalizationStatus.FAILED, iterations)
    est[anc] = pos[anc]
    errors = norm_last(est - pos)
    status = (
        LocalizationStatus.MAX_ITERATIONS if iterations >= limit else LocalizationStatus.CONVERGED
    )
    return LocalizationResult(est, errors, final_error, iterations, status, anc)
