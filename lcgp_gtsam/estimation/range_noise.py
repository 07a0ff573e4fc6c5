"""GTSAM noise models of range factors from the estimator's :class:`RangeModel`.

One isotropic 1-D Gaussian of the range's sigma, wrapped in ``gtsam.noiseModel.Robust`` with a
``gtsam.noiseModel.mEstimator`` Huber, Cauchy or Tukey kernel when the model asks for one. GTSAM
applies the kernel to the whitened residual (residual / sigma), so the tuning constant is in
units of sigma. A range law that is not least squares brings its own loss here instead
(:data:`_LAW_LOSSES`): the negative log-likelihood of its whitened residual, so that LM finds
the maximum-likelihood positions. The Localizer and the trajectory smoother build their range
factors' noise here.

Student-t ranges (scale sigma, ``nu`` degrees of freedom): with ``e = (r - L) / sigma`` the
loss is ``rho(e) = (nu + 1) / 2 * log(1 + e^2 / nu)`` (the t density up to a constant) and the
IRLS weight GTSAM linearizes with is ``rho'(e) / e = (nu + 1) / (nu + e^2)``
(``gtsam.noiseModel.mEstimator.Custom``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, SupportsFloat, SupportsIndex

import gtsam
import numpy as np

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.model.noise import RangeModel

__all__ = ["gtsam_range_noise", "robust_kernel"]

_KERNELS: dict[str, Any] = {
    "huber": gtsam.noiseModel.mEstimator.Huber,
    "cauchy": gtsam.noiseModel.mEstimator.Cauchy,
    "tukey": gtsam.noiseModel.mEstimator.Tukey,
}


def _student_t_loss(model: RangeModel) -> Any:
    """The Student-t negative log-likelihood of the whitened range residual (module docstring)."""
    nu = float(model.nu)  # type: ignore[arg-type]
    c = nu + 1.0

    def weight(e: SupportsFloat | SupportsIndex) -> float:
        x = float(e)
        return c / (nu + x * x)

    def loss(e: SupportsFloat | SupportsIndex) -> float:
        x = float(e)
        return 0.5 * c * math.log1p(x * x / nu)

    return gtsam.noiseModel.mEstimator.Custom(weight, loss)


#: The loss of each range law that is not least squares.
_LAW_LOSSES: dict[str, Callable[[RangeModel], Any]] = {"student_t": _student_t_loss}


def robust_kernel(model: RangeModel) -> Any | None:
    """The ``gtsam.noiseModel.mEstimator`` kernel of ``model``: its law's loss when the law is
    not least squares, else its robust kernel (None for plain least squares)."""
    if not model.least_squares:
        return _LAW_LOSSES[model.model](model)
    k = model.kernel_k
    if k is None:
        return None
    return _KERNELS[model.robust].Create(k)


def gtsam_range_noise(model: RangeModel | None, sigma: float) -> gtsam.noiseModel.Base:
    """The noise model of one range of standard deviation ``sigma`` (metres) under ``model``.

    ``model`` None (or without a kernel) gives ``gtsam.noiseModel.Isotropic.Sigma(1, sigma)``;
    with a kernel (or a law's own loss), ``gtsam.noiseModel.Robust.Create(kernel, that
    isotropic model)``.
    """
    s = float(sigma)
    if not (math.isfinite(s) and s > 0):
        raise InputError("sigma", f"must be a positive number, got {sigma!r}")
    base = gtsam.noiseModel.Isotropic.Sigma(1, s)
    kernel = None if model is None else robust_kernel(model)
    if kernel is None:
        return base
    return gtsam.noiseModel.Robust.Create(kernel, base)


def range_bias_error(z: float, point: str, n_bias: int) -> Any:
    """Error function of a ``gtsam.CustomFactor`` on keys (p_i, p_j, biases...): the range
    residual ``|p_i - p_j| + sum(b) - z`` and its Jacobians (unit vector, minus it, ones)."""
    one = np.ones((1, 1))

    def error(this: Any, values: gtsam.Values, jacobians: list[np.ndarray] | None) -> np.ndarray:
        keys = this.keys()
        at = getattr(values, point)
        diff = at(keys[0]) - at(keys[1])
        dist = float(np.linalg.norm(diff))
        bias = sum(float(values.atVector(keys[2 + b])[0]) for b in range(n_bias))
        if jacobians is not None:
            unit = (diff / dist if dist > 0 else np.zeros_like(diff)).reshape(1, -1)
            jacobians[0] = unit
            jacobians[1] = -unit
            for b in range(n_bias):
                jacobians[2 + b] = one
        return np.array([dist + bias - z])

    return error
