"""MAP localization of a range-only network from its true positions (docs/localizability.md, 4).

``localize`` is the one-call form of :class:`~lcgp_gtsam.estimation.localizer.Localizer`: from
the true positions it finds the measured pairs, checks that the network is localizable at all
(a singular FIM has no unique MAP estimate: reported as ``unlocalizable`` without solving),
draws noisy ranges when none are given, builds the localizer and solves once. Repeated solves
of one network (the Monte Carlo evaluation) build the ``Localizer`` once instead.
"""

from __future__ import annotations

import gtsam
import numpy as np

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.fim import fim_numpy, is_singular_spectrum
from lcgp_gtsam.estimation.graph import (
    check_anchors,
    check_not_coincident,
    check_positions,
    check_radius,
    measured_pairs,
    pair_distances,
)
from lcgp_gtsam.estimation.localizer import (
    ANCHOR_SIGMA,
    LM_ABSOLUTE_TOLERANCE,
    LM_MAX_ITERATIONS,
    LM_RELATIVE_TOLERANCE,
    LMSettings,
    LocalizationResult,
    LocalizationStatus,
    Localizer,
)
from lcgp_gtsam.model.noise import RangeModel, RangeNoise

__all__ = ["LocalizationResult", "LocalizationStatus", "localize"]


def _initial_positions(
    pos: np.ndarray,
    anchors: np.ndarray,
    init: str | np.ndarray,
    init_sigma: float,
    rng: np.random.Generator | None,
) -> np.ndarray:
    """The LM starting point (n, d); anchors always start at their known positions."""
    if isinstance(init, str):
        if init == "truth":
            return pos
        if init == "perturbed":
            if rng is None:
                raise InputError("rng", "init='perturbed' needs a numpy Generator")
            return pos + rng.normal(0.0, float(init_sigma), pos.shape) * (~anchors)[:, None]
        raise InputError("init", f"expected 'truth', 'perturbed' or an array, got {init!r}")
    start = np.array(init, dtype=float)
    if start.shape != pos.shape or not np.all(np.isfinite(start)):
        raise InputError("init", f"expected a finite array of shape {pos.shape}")
    start[anchors] = pos[anchors]
    return start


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
    max_iterations: int = LM_MAX_ITERATIONS,
    relative_tolerance: float = LM_RELATIVE_TOLERANCE,
    absolute_tolerance: float = LM_ABSOLUTE_TOLERANCE,
    lm_params: LMSettings | gtsam.LevenbergMarquardtParams | None = None,
    pairs: np.ndarray | None = None,
    anchor_sigma: float = ANCHOR_SIGMA,
) -> LocalizationResult:
    """MAP-localize the network at true ``positions`` from noisy ranges.

    Ranges are ``ranges`` (aligned with :func:`measured_pairs`, or with ``pairs`` if given) or,
    when None, drawn with ``noise.sample`` from ``rng`` (a Generator or an int seed; required
    then, so that Monte Carlo runs are reproducible). ``init``: "truth" (the CRB comparison
    setting), "perturbed" (truth + N(0, init_sigma^2) on the non-anchors, from ``rng``, drawn
    after the ranges), or an (n, d) array. ``lm_params`` overrides the three LM arguments.

    A network whose FIM is singular (lambda_min <= 1e-12 max(1, lambda_max)) has no unique
    MAP estimate: it is reported as ``unlocalizable`` with NaN estimates, without solving.
    The result carries the true positions, so ``errors`` and ``rms_error`` are available.
    Coincident robots raise ``InputError``.
    """
    pos = check_positions(positions)
    anc = check_anchors(anchors, pos.shape[0])
    r = check_radius(sensing_radius)
    if isinstance(rng, int | np.integer):
        rng = np.random.default_rng(int(rng))
    if rng is not None and not isinstance(rng, np.random.Generator):
        raise InputError("rng", "must be a numpy Generator, an int seed or None")
    pairs_arr = measured_pairs(pos, r) if pairs is None else np.asarray(pairs, dtype=np.int64)
    lengths = pair_distances(pos, pairs_arr)
    check_not_coincident(pos, pairs_arr, lengths)
    lm = lm_params or LMSettings(max_iterations, relative_tolerance, absolute_tolerance)
    localizer = Localizer(
        anc,
        pos[anc],
        pairs_arr,
        noise.factor_sigma(lengths),
        lm=lm,
        anchor_sigma=anchor_sigma,
        range_model=RangeModel.unless_least_squares(noise),
    )

    fim = fim_numpy(pos, anc, r, noise)
    if fim.shape[0]:
        lam = np.linalg.eigvalsh(fim)
        if is_singular_spectrum(lam[0], lam[-1]):
            est = np.where(anc[:, None], pos, np.nan)
            status = LocalizationStatus.UNLOCALIZABLE
            return LocalizationResult(est, float("nan"), 0, status, anc, truth=pos)

    if ranges is None:
        if rng is None:
            raise InputError("rng", "pass ranges= or a numpy Generator to draw noisy ranges")
        meas = noise.sample(lengths, rng)
    else:
        meas = np.asarray(ranges, dtype=float).reshape(-1)
    start = _initial_positions(pos, anc, init, init_sigma, rng)
    result = localizer.solve(meas, start)
    result.truth = pos
    return result
