"""Consistency of estimates with their own covariances: the NEES and its chi-square bounds.

For an estimate x^ of a d-dimensional position x with reported covariance P, the normalized
estimation error squared is ``NEES = e^T P^-1 e`` with ``e = x^ - x``. For a consistent
estimator (unbiased, P its true error covariance, Gaussian errors) it is chi-square with d
degrees of freedom: mean d, and a single value inside ``[chi2_d(0.025), chi2_d(0.975)]`` with
probability 0.95. A mean NEES / d above 1 means overconfident covariances, below 1 too cautious.

:func:`nees` computes the values of many estimates at once; :func:`nees_summary` gives the
mean, ``mean / d``, the 95 % interval of the mean (t-distribution, as in the Monte Carlo
statistics), the interval a consistent estimator's mean of N values falls into with
probability 0.95 (``chi2_{N d}(0.025, 0.975) / N``), and the fraction of the values inside the
per-estimate 95 % bounds.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.stats import chi2
from scipy.stats import t as student_t

__all__ = ["NEES_CONFIDENCE", "chi_square_bounds", "nees", "nees_summary"]

NEES_CONFIDENCE = 0.95


def nees(errors: np.ndarray, covariances: np.ndarray) -> np.ndarray:
    """``e^T P^-1 e`` of (..., d) errors with (..., d, d) covariances (NaN where either is
    missing or P is not positive definite)."""
    e = np.asarray(errors, dtype=float)
    cov = np.asarray(covariances, dtype=float)
    shape = e.shape[:-1]
    d = e.shape[-1]
    flat_e = e.reshape(-1, d)
    flat_c = cov.reshape(-1, d, d)
    out = np.full(flat_e.shape[0], np.nan)
    ok = np.isfinite(flat_e).all(axis=1) & np.isfinite(flat_c).all(axis=(1, 2))
    if ok.any():
        c = flat_c[ok]
        lam = np.linalg.eigvalsh(c)
        pd = lam[:, 0] > 0
        idx = np.flatnonzero(ok)[pd]
        if idx.size:
            sol = np.linalg.solve(flat_c[idx], flat_e[idx][..., None])[..., 0]
            out[idx] = np.einsum("ij,ij->i", flat_e[idx], sol)
    return out.reshape(shape)


def chi_square_bounds(d: int, confidence: float = NEES_CONFIDENCE) -> tuple[float, float]:
    """The two-sided ``confidence`` interval of one chi-square(d) value."""
    lo = (1.0 - confidence) / 2.0
    return float(chi2.ppf(lo, d)), float(chi2.ppf(1.0 - lo, d))


def nees_summary(values: np.ndarray, d: int, confidence: float = NEES_CONFIDENCE) -> dict[str, Any]:
    """Mean NEES, its ratio to d, the interval of the mean, the interval a consistent
    estimator's mean falls into, and the fraction inside the per-estimate bounds (module
    docstring); the finite ``values`` only, counted as ``n``."""
    v = np.asarray(values, dtype=float).reshape(-1)
    v = v[np.isfinite(v)]
    n = int(v.size)
    nan = float("nan")
    if n == 0:
        return {
            "mean": nan,
            "over_d": nan,
            "ci95_low": nan,
            "ci95_high": nan,
            "consistent_low": nan,
            "consistent_high": nan,
            "inside_95": nan,
            "n": 0,
            "d": int(d),
        }
    mean = float(v.mean())
    if n >= 2:
        half = float(student_t.ppf(0.5 + confidence / 2, n - 1)) * float(v.std(ddof=1))
        half /= math.sqrt(n)
    else:
        half = nan
    lo = (1.0 - confidence) / 2.0
    low, high = chi_square_bounds(d, confidence)
    return {
        "mean": mean,
        "over_d": mean / d,
        "ci95_low": mean - half,
        "ci95_high": mean + half,
        "consistent_low": float(chi2.ppf(lo, n * d)) / n,
        "consistent_high": float(chi2.ppf(1.0 - lo, n * d)) / n,
        "inside_95": float(np.mean((v >= low) & (v <= high))),
        "n": n,
        "d": int(d),
    }
