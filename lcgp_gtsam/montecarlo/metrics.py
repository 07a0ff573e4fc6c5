"""Localization metrics of a Monte Carlo evaluation, as pure array functions.

Definitions (one trial k, evaluated timesteps t, non-anchor set NA with m = |NA|, n robots):

- per-robot error ``err_{k,t,i} = ||x^_{k,t,i} - x_{t,i}||`` (Euclidean, metres);
- timestep error, honest variant: ``e_{k,t} = (1/m) sum_{i in NA} err_{k,t,i}``;
  paper variant: ``e_{k,t} = (1/n) sum_{i in NA} err_{k,t,i}`` (anchors count with error 0);
- ``ALE_k = mean_t e_{k,t}`` and ``MLE_k = max_t e_{k,t}``, both over the *localized* timesteps
  of the trial only. A timestep whose FIM is singular, or whose solve GTSAM reported as
  indeterminant or failed, has no estimate: it is counted, never averaged in as a huge number;
- ``availability_k = (1/S) #{t : e_{k,t} defined}``, the fraction of the trial's S evaluated
  timesteps that were localized (F_t non-singular and the solve succeeded); per timestep the
  fraction of trials that localized it. With a penalty p (``unlocalizable=("penalty", p)``) a
  timestep without an estimate enters ALE, MLE and the per-timestep statistics as
  ``e_{k,t} = p`` instead of being left out;
- ``AD = (1/n) sum_i sum_t ||x_{t+1,i} - x_{t,i}||``, the mean path length per robot (all robots,
  anchors too, as in the paper's Table I); it does not depend on the trial;
- ``CRLB_t = sqrt(trace(F_t^-1) / m)``, the Cramer-Rao lower bound on the per-robot RMS position
  error at t (``inf`` when F_t is singular); ``RMS_t = sqrt(mean_{k,i} err_{k,t,i}^2)`` over the
  trials that localized t is the empirical quantity it bounds.

- ``NEES_{k,t,i} = e^T P^-1 e`` with e the robot's error and P the covariance the estimator
  reports for it (snapshot: the inverse range information at the estimate); per timestep its
  mean over trials and robots divided by d (1 for a consistent estimator), overall with
  :func:`lcgp_gtsam.estimation.consistency.nees_summary`;
- an RMS error far below the bound (:func:`below_crlb`) is flagged: no estimator reaches it,
  one that never left its start at the truth does.

Across trials every statistic is reported as mean, sample standard deviation (ddof = 1) and a
95 % confidence interval of the mean from the t-distribution, mean +- t_{0.975, N-1} s / sqrt(N);
a fraction (availability, the share of safe runs) gets the Wilson score interval instead
(:func:`fraction_ci`), which never leaves [0, 1] and keeps its width at 0 or N successes.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.stats

CONFIDENCE = 0.95


def mean_std_ci(values: np.ndarray, confidence: float = CONFIDENCE) -> dict[str, Any]:
    """Mean, sample std and t-distribution confidence interval of the finite ``values``.

    NaN entries (trials without any estimate) are left out and the count that remains is
    returned as ``n``. With fewer than two values std and the interval are NaN, because one
    sample says nothing about spread; a constant sample gets a zero-width interval.
    """
    v = np.asarray(values, dtype=float).reshape(-1)
    v = v[np.isfinite(v)]
    n = int(v.size)
    if n == 0:
        nan = float("nan")
        return {"mean": nan, "std": nan, "ci95_low": nan, "ci95_high": nan, "n": 0}
    if np.all(v == v[0]):  # exact, instead of a rounding-noise spread (AD is the same in all)
        c = float(v[0])
        spread = 0.0 if n >= 2 else float("nan")
        return {
            "mean": c,
            "std": spread,
            "ci95_low": c if n >= 2 else float("nan"),
            "ci95_high": c if n >= 2 else float("nan"),
            "n": n,
        }
    mean = float(np.mean(v))
    if n < 2:
        nan = float("nan")
        return {"mean": mean, "std": nan, "ci95_low": nan, "ci95_high": nan, "n": n}
    std = float(np.std(v, ddof=1))
    half = float(scipy.stats.t.ppf(0.5 + confidence / 2, n - 1)) * std / math.sqrt(n)
    return {"mean": mean, "std": std, "ci95_low": mean - half, "ci95_high": mean + half, "n": n}


def nonnegative_ci(values: np.ndarray, confidence: float = CONFIDENCE) -> dict[str, Any]:
    """:func:`mean_std_ci` of values that cannot be negative (counts, distances), with the
    interval cut at 0: the mean of such values is not below 0, so intersecting the t-interval
    with [0, inf) keeps its coverage. Raises ``ValueError`` for a negative finite value."""
    v = np.asarray(values, dtype=float).reshape(-1)
    if np.any(v[np.isfinite(v)] < 0.0):
        raise ValueError("nonnegative_ci needs values >= 0")
    out = mean_std_ci(v, confidence)
    if math.isfinite(out["ci95_low"]):
        out["ci95_low"] = max(0.0, out["ci95_low"])
    return out


def wilson_interval(p: float, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval of a proportion ``p`` observed in ``n`` trials:

        (p + z^2 / 2n -+ z sqrt(p (1 - p) / n + z^2 / 4n^2)) / (1 + z^2 / n),

    z the standard normal quantile of the confidence level. Always inside [0, 1].
    """
    if n <= 0:
        return float("nan"), float("nan")
    z = float(scipy.stats.norm.ppf(0.5 + confidence / 2))
    z2n = z * z / n
    centre = (p + z2n / 2) / (1 + z2n)
    half = z * math.sqrt(max(p * (1 - p), 0.0) / n + z2n / (4 * n)) / (1 + z2n)
    low = 0.0 if p <= 0.0 else max(0.0, centre - half)
    high = 1.0 if p >= 1.0 else min(1.0, centre + half)
    return low, high


def fraction_ci(values: np.ndarray, confidence: float = CONFIDENCE) -> dict[str, Any]:
    """:func:`mean_std_ci` of per-trial values in [0, 1] (0/1 outcomes or fractions), with the
    Wilson score interval of their mean over the ``n`` finite values.

    For 0/1 outcomes this is the Wilson interval of the binomial proportion. For fractions in
    [0, 1] (e.g. each trial's share of localized timesteps) it is conservative: a variable in
    [0, 1] with mean p has variance at most p (1 - p), the Bernoulli variance the interval
    assumes. Raises ``ValueError`` for a finite value outside [0, 1].
    """
    out = mean_std_ci(values, confidence)
    v = np.asarray(values, dtype=float).reshape(-1)
    v = v[np.isfinite(v)]
    if v.size and (v.min() < 0.0 or v.max() > 1.0):
        raise ValueError("fraction_ci needs values in [0, 1]")
    if out["n"] >= 1:
        out["ci95_low"], out["ci95_high"] = wilson_interval(out["mean"], out["n"], confidence)
    return out


def ci_half_width(values: np.ndarray, axis: int = 0, confidence: float = CONFIDENCE) -> np.ndarray:
    """Half-width of the t confidence interval of the mean along ``axis``, ignoring NaN.

    Vectorized companion of :func:`mean_std_ci` for the per-timestep table (NaN where fewer
    than two finite values exist).
    """
    v = np.asarray(values, dtype=float)
    n = np.sum(np.isfinite(v), axis=axis)
    std = nan_std(v, axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        tq = np.where(n >= 2, scipy.stats.t.ppf(0.5 + confidence / 2, np.maximum(n - 1, 1)), np.nan)
        return tq * std / np.sqrt(n)


def nan_mean(v: np.ndarray, axis: int) -> np.ndarray:
    """Mean over finite entries along ``axis``; NaN (without a warning) where there are none."""
    finite = np.isfinite(v)
    n = finite.sum(axis=axis)
    s = np.where(finite, v, 0.0).sum(axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, s / np.maximum(n, 1), np.nan)


def nan_std(v: np.ndarray, axis: int) -> np.ndarray:
    """Sample std (ddof = 1) over finite entries along ``axis``; NaN below two entries."""
    finite = np.isfinite(v)
    n = finite.sum(axis=axis)
    mean = nan_mean(v, axis)
    dev = np.where(finite, v - np.expand_dims(mean, axis), 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n >= 2, np.sqrt((dev * dev).sum(axis=axis) / np.maximum(n - 1, 1)), np.nan)


def nan_max(v: np.ndarray, axis: int) -> np.ndarray:
    """Max over finite entries along ``axis``; NaN where there are none."""
    finite = np.isfinite(v)
    m = np.where(finite, v, -np.inf).max(axis=axis)
    return np.where(finite.any(axis=axis), m, np.nan)


def robot_errors(estimates: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Euclidean errors ``||x^ - x||`` over the last axis (NaN where the estimate is NaN)."""
    diff = np.asarray(estimates, dtype=float) - np.asarray(truth, dtype=float)
    return np.sqrt(np.sum(diff * diff, axis=-1))


def timestep_errors(errors: np.ndarray, n_robots: int | None = None) -> np.ndarray:
    """``e_{k,t}`` from (N, S, m) non-anchor errors: NaN where the timestep was not localized.

    ``n_robots=None`` is the honest variant (divide by m, the non-anchors); an integer n is the
    paper's variant (divide by all n robots, the anchors' zero errors included).
    """
    err = np.asarray(errors, dtype=float)
    m = err.shape[-1]
    total = err.sum(axis=-1)  # NaN propagates from an unlocalized timestep
    return total / float(m if n_robots is None else n_robots)


def trial_metrics(e: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-trial ALE, MLE and localized-timestep count from (N, S) timestep errors.

    Only finite ``e`` enter (unlocalizable timesteps are excluded); a trial with no localized
    timestep gets NaN for both, and is left out of the across-trial statistics.
    """
    return nan_mean(e, axis=1), nan_max(e, axis=1), np.isfinite(e).sum(axis=1)


def availability(localized: np.ndarray, axis: int) -> np.ndarray:
    """Fraction of True entries of the (N, S) ``localized`` mask along ``axis`` (0: per
    timestep over trials, 1: per trial over timesteps)."""
    mask = np.asarray(localized, dtype=bool)
    return mask.sum(axis=axis) / float(max(1, mask.shape[axis]))


def penalised(e: np.ndarray, penalty: float) -> np.ndarray:
    """(N, S) timestep errors with every missing (NaN) entry scored as ``penalty`` metres."""
    v = np.asarray(e, dtype=float)
    return np.where(np.isfinite(v), v, float(penalty))


def path_lengths(trajectories: np.ndarray) -> np.ndarray:
    """Length of each robot's polyline through its (T, d) waypoints: (n, T, d) -> (n,)."""
    steps = np.diff(np.asarray(trajectories, dtype=float), axis=1)
    return np.sqrt(np.sum(steps * steps, axis=2)).sum(axis=1)


def average_distance(trajectories: np.ndarray) -> float:
    """AD: total path length divided by the number of robots (the paper's Table I column)."""
    return float(path_lengths(trajectories).mean())


def rms_per_timestep(errors: np.ndarray) -> np.ndarray:
    """``RMS_t``: root mean square over trials and non-anchors of (N, S, m) errors, NaN-aware."""
    err = np.asarray(errors, dtype=float)
    sq = (err * err).reshape(err.shape[0], err.shape[1], -1).transpose(1, 0, 2)
    return np.sqrt(nan_mean(sq.reshape(sq.shape[0], -1), axis=1))


def snapshot_nees(
    estimates: np.ndarray,
    positions: np.ndarray,
    anchors: np.ndarray,
    steps: np.ndarray,
    offsets: np.ndarray,
    pairs: np.ndarray,
    sigmas: np.ndarray,
) -> np.ndarray:
    """(N, S, m) NEES ``e^T P^-1 e`` of the snapshot estimates (N, S, m, d), P the inverse of
    the range information at the estimate (the marginal covariance ``gtsam.Marginals`` gives
    for Gaussian range factors, the anchors at their true positions ``positions`` (T, n, d));
    NaN where not localized or the information is singular. Timestep ``steps[s]``'s pairs and
    sigmas are ``pairs/sigmas[offsets[t]:offsets[t + 1]]``."""
    from lcgp_gtsam.estimation.consistency import nees
    from lcgp_gtsam.estimation.range_information import range_information

    est = np.asarray(estimates, dtype=float)
    N, S, m, d = est.shape
    out = np.full((N, S, m), np.nan)
    na = np.flatnonzero(~anchors)
    for s, t in enumerate(np.asarray(steps).tolist()):
        a, b = int(offsets[t]), int(offsets[t + 1])
        p, sig = pairs[a:b], sigmas[a:b]
        truth = positions[t]
        for k in range(N):
            x = est[k, s]
            if not np.all(np.isfinite(x)):
                continue
            full = truth.copy()
            full[na] = x
            info = range_information(full, anchors, p, sig)
            try:
                cov = np.linalg.inv(info)
            except np.linalg.LinAlgError:
                continue
            blocks = np.stack([cov[i * d : (i + 1) * d, i * d : (i + 1) * d] for i in range(m)])
            out[k, s] = nees(x - truth[na], blocks)
    return out


#: An RMS error below this fraction of the RMS Cramer-Rao bound is flagged whatever the count.
BELOW_CRLB_RATIO = 0.5
#: ... and only when chance explains it with probability below this (chi-square of the count).
BELOW_CRLB_PROBABILITY = 1.0e-6


def below_crlb(rms_error: float, crlb_rms: float, count: int, d: int) -> bool:
    """Whether an RMS error over ``count`` d-dimensional estimates lies implausibly far below
    the RMS Cramer-Rao bound: ``(rms / crlb)^2`` below both :data:`BELOW_CRLB_RATIO` squared
    and ``chi2_{count d}(BELOW_CRLB_PROBABILITY) / (count d)``, the value an efficient unbiased
    estimator's mean squared error ratio reaches with that probability. Such a result is no
    achievement: the estimator did not estimate (it stayed at a start at the truth)."""
    if not (math.isfinite(rms_error) and math.isfinite(crlb_rms)) or crlb_rms <= 0 or count <= 0:
        return False
    dof = count * d
    chance = float(scipy.stats.chi2.ppf(BELOW_CRLB_PROBABILITY, dof)) / dof
    return bool((rms_error / crlb_rms) ** 2 < min(BELOW_CRLB_RATIO**2, chance))
