"""Optimality measures of a Fisher information matrix, with numpy only.

E-optimality is lambda_min(F), A-optimality is -trace(F^-1), and the Cramer-Rao bound on the
per-robot RMS error is sqrt(trace(F^-1) / n_nonanchor) (docs/localizability.md). A matrix is
singular by one rule everywhere: lambda_min <= 1e-12 * max(1, lambda_max). The FIM itself is
built in :mod:`lcgp_gtsam.estimation.fim`; these functions take any symmetric PSD matrix.
"""

from __future__ import annotations

import numpy as np

from lcgp_gtsam.errors import InputError

#: F is treated as singular when lambda_min <= SINGULAR_RTOL * max(1, lambda_max).
SINGULAR_RTOL = 1e-12


def _check_square(fim: np.ndarray) -> np.ndarray:
    arr = np.asarray(fim, dtype=float)
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
        raise InputError("F", f"expected a square matrix, got shape {arr.shape}")
    return arr


def is_singular_spectrum(lam_min: np.ndarray, lam_max: np.ndarray) -> np.ndarray:
    """The one singularity rule used everywhere: lambda_min <= 1e-12 * max(1, lambda_max)."""
    return np.asarray(lam_min) <= SINGULAR_RTOL * np.maximum(1.0, np.asarray(lam_max))


def e_optimality(fim: np.ndarray) -> float:
    """E-optimality lambda_min(F); +inf for an empty F (nothing to localize, nothing fails)."""
    arr = _check_square(fim)
    if arr.shape[0] == 0:
        return float("inf")
    return float(np.linalg.eigvalsh(arr)[0])


def spectral_measures(fims: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """lambda_min and trace(F^-1) of a batch (S, D, D) from one batched eigendecomposition.

    trace(F^-1) = sum(1 / lambda_i), +inf where F is singular by the shared rule; an empty F
    (D = 0) has lambda_min = +inf and trace 0. One ``eigvalsh`` serves both measures, and it
    avoids triangular solves, which multithreaded OpenBLAS makes slow for small matrices.
    """
    arr = np.asarray(fims, dtype=float)
    S = arr.shape[0]
    if arr.shape[1] == 0:
        return np.full(S, np.inf), np.zeros(S)
    spectra = np.linalg.eigvalsh(arr)
    singular = is_singular_spectrum(spectra[:, 0], spectra[:, -1])
    safe = np.where(singular[:, None], 1.0, spectra)
    trace_inv = np.where(singular, np.inf, np.sum(1.0 / safe, axis=1))
    return spectra[:, 0], trace_inv


def _trace_inverse(arr: np.ndarray) -> float:
    """trace(F^-1), or +inf when F is singular by the shared rule."""
    return float(spectral_measures(arr[None])[1][0])


def a_optimality(fim: np.ndarray) -> float:
    """A-optimality -trace(F^-1): -inf when F is singular, 0.0 for an empty F."""
    return -_trace_inverse(_check_square(fim))


def crlb(fim: np.ndarray, dimension: int) -> float:
    """Cramer-Rao bound on the per-robot RMS position error: sqrt(trace(F^-1) / n_nonanchor).

    ``dimension`` is d, needed to count the non-anchors (F is (d n) x (d n)). Returns inf when
    F is singular and 0.0 when there are no non-anchors.
    """
    arr = _check_square(fim)
    if dimension not in (2, 3) or arr.shape[0] % dimension:
        raise InputError("dimension", f"must be 2 or 3 and divide F's size {arr.shape[0]}")
    n_na = arr.shape[0] // dimension
    if n_na == 0:
        return 0.0
    return float(np.sqrt(_trace_inverse(arr) / n_na))
