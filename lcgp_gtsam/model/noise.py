"""Range noise: how ranges are measured (``RangeNoise``) and what the estimator assumes
(``RangeModel``).

Paper section III: gamma = 1 Gaussian, gamma = 2 log-normal. ``RangeNoise`` answers the three
questions every other module asks of the noise: the Fisher weight of a range of length L, the
first-order standard deviation GTSAM should use for it, and how to draw a noisy measurement.
Beyond the paper's models it can add what real ranging radios do: a constant bias, outliers
(a positive jump with some probability) and non-line-of-sight (NLOS) ranges through obstacles.
The Fisher weights and standard deviations stay those of the nominal model (``model``,
``sigma``): the planner's bound is about the model it was given.

``RangeModel`` is the estimator's side: its model and sigma, a known bias it subtracts, a
robust kernel (Huber, Cauchy, Tukey) and which biases it estimates as unknowns. No GTSAM here;
:mod:`lcgp_gtsam.estimation.range_noise` turns a ``RangeModel`` into GTSAM noise models.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from lcgp_gtsam.errors import InputError

NoiseModelName = Literal["gaussian", "lognormal"]
NOISE_MODELS: tuple[str, ...] = ("gaussian", "lognormal")
RobustKernelName = Literal["none", "huber", "cauchy", "tukey"]
ROBUST_KERNELS: tuple[str, ...] = ("none", "huber", "cauchy", "tukey")
BiasEstimationName = Literal["none", "per_anchor", "per_robot"]
BIAS_ESTIMATIONS: tuple[str, ...] = ("none", "per_anchor", "per_robot")
#: Tuning constant of each robust kernel for 95% asymptotic efficiency under Gaussian noise, in
#: whitened units (residual / sigma): the usual textbook values.
DEFAULT_ROBUST_K: dict[str, float] = {"huber": 1.345, "cauchy": 2.3849, "tukey": 4.6851}
#: Sigma range in which 1 / sigma^2 and sigma^2 are both finite, normal floats (the scenario
#: schema narrows it to the world's size).
SIGMA_RANGE = (1.0e-100, 1.0e100)
#: Largest absolute bias / outlier size accepted, in metres.
MAX_BIAS = 1.0e6
#: Default sigma (m) of the zero-mean Gaussian prior on each estimated bias.
BIAS_PRIOR_SIGMA = 3.0


def _number(value: object, fld: str) -> float:
    """``value`` as a finite float, or ``InputError`` naming ``fld``."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise InputError(fld, f"must be a number, got {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v):
        raise InputError(fld, f"must be finite, got {value!r}")
    return v


def _sigma(value: object, fld: str) -> float:
    v = _number(value, fld)
    if v <= 0:
        raise InputError(fld, f"must be a positive number, got {value!r}")
    low, high = SIGMA_RANGE
    if not low <= v <= high:
        raise InputError(fld, f"must be in [{low:g}, {high:g}], got {value!r}")
    return v


def _bounded(value: object, fld: str, low: float, high: float) -> float:
    v = _number(value, fld)
    if not low <= v <= high:
        raise InputError(fld, f"must be in [{low:g}, {high:g}], got {value!r}")
    return v


def _choice(value: object, fld: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise InputError(fld, f"unknown value {value!r} (use {' or '.join(choices)})")


def _nominal_weight(gamma: int, sigma: float, length: np.ndarray | float) -> np.ndarray:
    length = np.asarray(length, dtype=float)
    if gamma == 1:
        return np.full_like(length, 1.0 / sigma**2)
    return 1.0 / (sigma**2 * length**2)


@dataclass(frozen=True)
class RangeNoise:
    """How ranges are measured: Gaussian (gamma = 1) or log-normal (gamma = 2) noise, plus
    optional bias, outliers and NLOS effects.

    Log-normal ranges are ``r = L * exp(sigma * n)``, ``n ~ N(0, 1)``: ``log r`` is Gaussian with
    standard deviation sigma, so to first order the range has standard deviation ``sigma * L``.
    On top of that, :meth:`sample` adds ``bias`` to every range; with probability
    ``outlier_rate`` a range gets ``+ Uniform(outlier_low, outlier_high)`` metres; a range
    flagged as NLOS (its straight segment crosses an obstacle) is drawn with sigma times
    ``nlos_sigma_scale`` and gets ``+ nlos_bias``. With every extra at its default the draws
    are those of the plain model, number for number, for the same generator.
    """

    model: NoiseModelName = "gaussian"
    sigma: float = 0.25
    bias: float = 0.0
    outlier_rate: float = 0.0
    outlier_low: float = 3.0
    outlier_high: float = 8.0
    nlos_bias: float = 0.0
    nlos_sigma_scale: float = 1.0

    def __post_init__(self) -> None:
        if self.model not in NOISE_MODELS:
            choices = " or ".join(NOISE_MODELS)
            raise InputError("noise.model", f"unknown model {self.model!r} (use {choices})")
        _sigma(self.sigma, "noise.sigma")
        # numpy scalars become Python floats: a float32 sigma would otherwise make every
        # weight float32 while GTSAM and the compiled paths compute in double precision
        numbers = ("sigma", "bias", "outlier_rate", "outlier_low", "outlier_high", "nlos_bias")
        for name in (*numbers, "nlos_sigma_scale"):
            if isinstance(getattr(self, name), np.generic):
                object.__setattr__(self, name, float(getattr(self, name)))
        _bounded(self.bias, "noise.bias", -MAX_BIAS, MAX_BIAS)
        _bounded(self.outlier_rate, "noise.outliers.rate", 0.0, 1.0)
        low = _bounded(self.outlier_low, "noise.outliers.low", -MAX_BIAS, MAX_BIAS)
        high = _bounded(self.outlier_high, "noise.outliers.high", -MAX_BIAS, MAX_BIAS)
        if low > high:
            raise InputError(
                "noise.outliers.low", f"must not exceed outliers.high ({low:g} > {high:g})"
            )
        _bounded(self.nlos_bias, "noise.nlos.bias", -MAX_BIAS, MAX_BIAS)
        scale = _number(self.nlos_sigma_scale, "noise.nlos.sigma_scale")
        if not 0 < scale <= 1e6:
            raise InputError("noise.nlos.sigma_scale", f"must be in (0, 1e6], got {scale!r}")

    @property
    def gamma(self) -> int:
        """The paper's gamma: 1 for Gaussian, 2 for log-normal ranges."""
        return 1 if self.model == "gaussian" else 2

    @property
    def ideal(self) -> bool:
        """Whether this is the paper's plain model (no bias, outliers or NLOS effect)."""
        return (
            self.bias == 0.0
            and self.outlier_rate == 0.0
            and self.nlos_bias == 0.0
            and self.nlos_sigma_scale == 1.0
        )

    @property
    def needs_world(self) -> bool:
        """Whether :meth:`sample` depends on which ranges are NLOS (``blocked``)."""
        return self.nlos_bias != 0.0 or self.nlos_sigma_scale != 1.0

    def weight(self, length: np.ndarray | float) -> np.ndarray:
        """Fisher weight w = 1 / (sigma^2 L^(2 gamma - 2)) of a range of true length L."""
        return _nominal_weight(self.gamma, self.sigma, length)

    def std(self, length: np.ndarray | float) -> np.ndarray:
        """First-order standard deviation of a measured range (sigma, or sigma * L)."""
        return 1.0 / np.sqrt(self.weight(length))

    def sample(
        self,
        length: np.ndarray,
        rng: np.random.Generator,
        *,
        blocked: np.ndarray | None = None,
    ) -> np.ndarray:
        """Draw noisy ranges for true lengths ``length`` with the generator ``rng``.

        ``blocked``: bool mask (broadcastable to ``length``) of the NLOS ranges, computed by
        the caller from the world; None means every range is line of sight. Draw order: the
        normal noise of every range first (so the plain model's draws are unchanged), then,
        only when ``outlier_rate > 0``, one uniform per range deciding the outliers and one
        uniform per range for their size.
        """
        length = np.asarray(length, dtype=float)
        n = rng.standard_normal(length.shape)
        sigma: float | np.ndarray = self.sigma
        nlos: np.ndarray | None = None
        if blocked is not None and self.needs_world:
            nlos = np.broadcast_to(np.asarray(blocked, dtype=bool), length.shape)
            sigma = np.where(nlos, self.sigma * self.nlos_sigma_scale, self.sigma)
        r = length + sigma * n if self.gamma == 1 else length * np.exp(sigma * n)
        if self.bias != 0.0:
            r = r + self.bias
        if nlos is not None and self.nlos_bias != 0.0:
            r = r + np.where(nlos, self.nlos_bias, 0.0)
        if self.outlier_rate > 0.0:
            hit = rng.random(length.shape) < self.outlier_rate
            jump = rng.uniform(self.outlier_low, self.outlier_high, length.shape)
            r = r + np.where(hit, jump, 0.0)
        return r


@dataclass(frozen=True)
class RangeModel:
    """What the estimator assumes of the ranges it is given.

    ``model``/``sigma``: the noise model used to weight each range (Gaussian: sigma metres;
    log-normal: first-order sigma times the measured range). ``bias``: a known constant that is
    subtracted from every measured range. ``robust``: an M-estimator kernel on the whitened
    range residual, with tuning constant ``robust_k`` (None: :data:`DEFAULT_ROBUST_K`).
    ``estimate_bias``: extra unknowns estimated with the positions; ``per_anchor`` gives each
    anchor a bias added to every range it takes part in, ``per_robot`` gives every robot one
    (a range between i and j is then biased by ``b_i + b_j``). Each estimated bias has a
    zero-mean Gaussian prior of ``bias_prior_sigma`` metres (on top of the known ``bias``).
    """

    model: NoiseModelName = "gaussian"
    sigma: float = 0.25
    bias: float = 0.0
    robust: RobustKernelName = "none"
    robust_k: float | None = None
    estimate_bias: BiasEstimationName = "none"
    bias_prior_sigma: float = BIAS_PRIOR_SIGMA

    def __post_init__(self) -> None:
        _choice(self.model, "estimator.model", NOISE_MODELS)
        _sigma(self.sigma, "estimator.sigma")
        _bounded(self.bias, "estimator.bias", -MAX_BIAS, MAX_BIAS)
        _choice(self.robust, "estimator.robust", ROBUST_KERNELS)
        if self.robust_k is not None:
            k = _number(self.robust_k, "estimator.robust_k")
            if not 0 < k <= 1e6:
                raise InputError("estimator.robust_k", f"must be in (0, 1e6], got {k!r}")
        _choice(self.estimate_bias, "estimator.estimate_bias", BIAS_ESTIMATIONS)
        _sigma(self.bias_prior_sigma, "estimator.bias_prior_sigma")

    @classmethod
    def matched(cls, noise: RangeNoise) -> RangeModel:
        """The estimator that knows the simulated model: same model, sigma and bias; no robust
        kernel, no estimated bias (outliers and NLOS effects are not modelled)."""
        return cls(model=noise.model, sigma=noise.sigma, bias=noise.bias)

    @property
    def gamma(self) -> int:
        """1 for Gaussian, 2 for log-normal ranges."""
        return 1 if self.model == "gaussian" else 2

    @property
    def kernel_k(self) -> float | None:
        """The robust kernel's tuning constant (None without a kernel)."""
        if self.robust == "none":
            return None
        return DEFAULT_ROBUST_K[self.robust] if self.robust_k is None else float(self.robust_k)

    @property
    def plain(self) -> bool:
        """Whether this is plain least squares: no kernel, no bias, nothing estimated."""
        return self.robust == "none" and self.bias == 0.0 and self.estimate_bias == "none"

    def std(self, length: np.ndarray | float) -> np.ndarray:
        """Standard deviation the estimator gives a range of length ``length`` (sigma, or
        sigma * length for log-normal ranges)."""
        return 1.0 / np.sqrt(_nominal_weight(self.gamma, self.sigma, length))

    def to_dict(self) -> dict[str, object]:
        """Plain data of the scenario's ``estimator:`` block."""
        out: dict[str, object] = {
            "model": self.model,
            "sigma": self.sigma,
            "bias": self.bias,
            "robust": self.robust,
            "robust_k": self.robust_k,
            "estimate_bias": self.estimate_bias,
        }
        if self.bias_prior_sigma != BIAS_PRIOR_SIGMA:
            out["bias_prior_sigma"] = self.bias_prior_sigma
        return out
