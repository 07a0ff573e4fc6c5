"""GTSAM noise models of range factors from the estimator's :class:`RangeModel`.

One isotropic 1-D Gaussian of the range's sigma, wrapped in ``gtsam.noiseModel.Robust`` with a
``gtsam.noiseModel.mEstimator`` Huber, Cauchy or Tukey kernel when the model asks for one. GTSAM
applies the kernel to the whitened residual (residual / sigma), so the tuning constant is in
units of sigma. The Localizer and the trajectory smoother build their range factors' noise here.
"""

from __future__ import annotations

import math
from typing import Any

import gtsam

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.model.noise import RangeModel

__all__ = ["gtsam_range_noise", "robust_kernel"]

_KERNELS: dict[str, Any] = {
    "huber": gtsam.noiseModel.mEstimator.Huber,
    "cauchy": gtsam.noiseModel.mEstimator.Cauchy,
    "tukey": gtsam.noiseModel.mEstimator.Tukey,
}


def robust_kernel(model: RangeModel) -> Any | None:
    """The ``gtsam.noiseModel.mEstimator`` kernel of ``model`` (None for plain least squares)."""
    k = model.kernel_k
    if k is None:
        return None
    return _KERNELS[model.robust].Create(k)


def gtsam_range_noise(model: RangeModel | None, sigma: float) -> gtsam.noiseModel.Base:
    """The noise model of one range of standard deviation ``sigma`` (metres) under ``model``.

    ``model`` None (or without a kernel) gives ``gtsam.noiseModel.Isotropic.Sigma(1, sigma)``;
    with a kernel, ``gtsam.noiseModel.Robust.Create(kernel, that isotropic model)``.
    """
    s = float(sigma)
    if not (math.isfinite(s) and s > 0):
        raise InputError("sigma", f"must be a positive number, got {sigma!r}")
    base = gtsam.noiseModel.Isotropic.Sigma(1, s)
    kernel = None if model is None else robust_kernel(model)
    if kernel is None:
        return base
    return gtsam.noiseModel.Robust.Create(kernel, base)
