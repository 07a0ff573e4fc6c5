"""Range noise: how ranges are measured (``RangeNoise``) and what the estimator assumes
(``RangeModel``).

Both name a range *law*: a model (``gaussian``, ``lognormal``, ``student_t``), its ``sigma``
and, for Student-t, its degrees of freedom ``nu``. This module is the one place that knows what
each law is. It answers the questions every other module asks of the noise:

* the Fisher weight ``w(L)`` of a range of true length L (the FIM is the sum over measured
  pairs of ``w(L) u u^T``), in one compiled helper, :func:`fisher_weight`, that the compiled
  kernels call and the array methods wrap;
* the sigma of the range factor an estimator builds (:meth:`RangeNoise.factor_sigma`), the
  scale of a measured range (:meth:`RangeModel.scale`) and whether the law is least squares on
  the range (GTSAM's plain range factor) or needs its own robust loss
  (:mod:`lcgp_gtsam.estimation.range_noise` builds it);
* how to draw a noisy range (:meth:`RangeNoise.sample`);
* its scenario block (``to_dict`` / ``from_dict``) and its validation.

The laws (paper section III for the first two):

* ``gaussian``: ``r = L + sigma n``, ``n ~ N(0, 1)``; ``w = 1 / sigma^2`` (the paper's gamma 1);
* ``lognormal``: ``r = L exp(sigma n)``: to first order the range has standard deviation
  ``sigma L``, ``w = 1 / (sigma^2 L^2)`` (gamma 2);
* ``student_t``: ``r = L + sigma t``, ``t`` Student-t with ``nu`` degrees of freedom (scale
  sigma, heavy tails); the Fisher information of a location under it is
  ``w = (nu + 1) / ((nu + 3) sigma^2)``. It is finite for every ``nu > 0``, so the bound holds
  even where the range has no variance (``nu <= 2``) or no mean (``nu <= 1``); large ``nu``
  tends to the Gaussian law.

Beyond the law, ``RangeNoise`` can add what real ranging radios do: a constant bias, outliers
(a positive jump with some probability) and non-line-of-sight (NLOS) ranges through obstacles.
The Fisher weights stay those of the nominal law: the planner's bound is about the model it was
given. ``RangeModel`` is the estimator's side: its law, a known bias it subtracts, a robust
kernel (Huber, Cauchy, Tukey) and which biases it estimates as unknowns. No GTSAM here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np

from lcgp_gtsam._jit import jit
from lcgp_gtsam.errors import InputError

NoiseModelName = Literal["gaussian", "lognormal", "student_t"]
RobustKernelName = Literal["none", "huber", "cauchy", "tukey"]
ROBUST_KERNELS: tuple[str, ...] = ("none", "huber", "cauchy", "tukey")
BiasEstimationName = Literal["none", "per_anchor", "per_robot"]
BIAS_ESTIMATIONS: tuple[str, ...] = ("none", "per_anchor", "per_robot")
#: Tuning constant of each robust kernel for 95% asymptotic efficiency under Gaussian noise, in
#: whitened units (residual / sigma): the usual textbook values.
DEFAULT_ROBUST_K: dict[str, float] = {"huber": 1.345, "cauchy": 2.3849, "tukey": 4.6851}
#: The range of a robust kernel's tuning constant, in sigmas of the whitened residual: below it
#: a kernel rejects (Tukey) or flattens (Huber, Cauchy) nearly every inlier range, so the solve
#: never moves from its start; above it the kernel is plain least squares.
ROBUST_K_RANGE = (0.1, 1.0e6)
#: Sigma range in which 1 / sigma^2 and sigma^2 are both finite, normal floats (the scenario
#: schema narrows it to the world's size).
SIGMA_RANGE = (1.0e-100, 1.0e100)
#: Largest absolute bias / outlier size accepted, in metres.
MAX_BIAS = 1.0e6
#: Largest Student-t degrees of freedom accepted (far beyond it the law is Gaussian).
MAX_NU = 1.0e6
#: Default sigma (m) of the zero-mean Gaussian prior on each estimated bias.
BIAS_PRIOR_SIGMA = 3.0


@dataclass(frozen=True)
class _Law:
    """What one range model is, for the code that does not want to know which one it is."""

    #: The compiled helpers' switch (:func:`fisher_weight`).
    code: int
    #: Whether the range's scale is ``sigma * L`` (sigma relative) rather than sigma metres.
    length_scaled: bool
    #: Whether the likelihood is Gaussian in the range: plain least squares with GTSAM's range
    #: factor; otherwise the factor gets the law's own loss.
    least_squares: bool
    #: Name of the law's shape parameter (a field of both dataclasses), or None.
    shape: str | None = None


_LAWS: dict[str, _Law] = {
    "gaussian": _Law(code=0, length_scaled=False, least_squares=True),
    "lognormal": _Law(code=1, length_scaled=True, least_squares=True),
    "student_t": _Law(code=2, length_scaled=False, least_squares=False, shape="nu"),
}
NOISE_MODELS: tuple[str, ...] = tuple(_LAWS)
_GAUSSIAN, _LOGNORMAL, _STUDENT_T = (_LAWS[m].code for m in NOISE_MODELS)


@jit
def fisher_weight(code: int, sigma: float, shape: float, length: float) -> float:
    """Fisher weight w(L) of one range of true length ``length`` under the law ``code``
    (:attr:`RangeNoise.fisher_args` gives ``code, sigma, shape``).

    The compiled FIM and LC kernels inline it, and numba's cache does not notice a change of
    a callee in another file: after editing this function, empty the kernel cache (README,
    ``NUMBA_CACHE_DIR``) or touch the kernel modules.
    """
    if code == _LOGNORMAL:
        return 1.0 / (sigma**2 * length**2)
    if code == _STUDENT_T:
        return (shape + 1.0) / ((shape + 3.0) * sigma**2)
    return 1.0 / sigma**2


@jit
def fisher_weight_elasticity(code: int, sigma: float, shape: float, length: float) -> float:
    """d log w / d log L of :func:`fisher_weight` (0 when w does not depend on L)."""
    if code == _LOGNORMAL:
        return -2.0
    return 0.0


@jit
def _fisher_weights(
    code: int, sigma: float, shape: float, lengths: np.ndarray, elasticity: bool
) -> np.ndarray:
    out = np.empty(lengths.shape[0])
    for k in range(lengths.shape[0]):
        if elasticity:
            out[k] = fisher_weight_elasticity(code, sigma, shape, lengths[k])
        else:
            out[k] = fisher_weight(code, sigma, shape, lengths[k])
    return out


def _show(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _number(value: object, fld: str) -> float:
    """``value`` as a finite float, or ``InputError`` naming ``fld``."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise InputError(fld, f"expected a number, got {_show(value)}")
    try:
        v = float(value)
    except OverflowError:
        raise InputError(fld, f"too large, got {_show(value)}") from None
    if not math.isfinite(v):
        raise InputError(fld, f"must be finite, got {_show(value)}")
    return v


def _bounded(value: object, fld: str, low: float, high: float) -> float:
    v = _number(value, fld)
    if v < low:
        raise InputError(fld, f"must be at least {low:g}, got {_show(value)}")
    if v > high:
        raise InputError(fld, f"must be at most {high:g}, got {_show(value)}")
    return v


def _positive(value: object, fld: str, high: float) -> float:
    v = _number(value, fld)
    if v <= 0:
        raise InputError(fld, f"must be positive, got {_show(value)}")
    if v > high:
        raise InputError(fld, f"must be at most {high:g}, got {_show(value)}")
    return v


def check_robust_k(value: object, fld: str = "robust_k") -> float:
    """A robust kernel constant (sigmas) inside :data:`ROBUST_K_RANGE`, or ``InputError``."""
    v = _positive(value, fld, math.inf)
    low, high = ROBUST_K_RANGE
    if v < low:
        raise InputError(
            fld,
            f"must be at least {low:g} sigma, got {_show(value)} (a smaller kernel constant "
            "rejects or flattens nearly every range: the solve never leaves its start)",
        )
    if v > high:
        raise InputError(
            fld,
            f"must be at most {high:g} sigmas, got {_show(value)} (a larger one is plain "
            "least squares: use robust none)",
        )
    return v


def _sigma(value: object, fld: str) -> float:
    v = _positive(value, fld, math.inf)
    low, high = SIGMA_RANGE
    if not low <= v <= high:
        raise InputError(fld, f"must be in [{low:g}, {high:g}], got {_show(value)}")
    return v


def _choice(value: object, fld: str, choices: tuple[str, ...], what: str = "value") -> None:
    if not isinstance(value, str) or value not in choices:
        raise InputError(fld, f"unknown {what} {_show(value)} (use {' or '.join(choices)})")


def _floats(obj: object, names: tuple[str, ...]) -> None:
    """Validated numbers become Python floats (a YAML ``1`` is the float ``1.0``, as written
    back; a float32 sigma would otherwise make every weight float32 while GTSAM and the
    compiled paths compute in double precision)."""
    for name in names:
        value = getattr(obj, name)
        if value is not None and not isinstance(value, bool | str):
            object.__setattr__(obj, name, float(value))


class _RangeLaw:
    """The law-dependent methods both dataclasses share (fields ``model``, ``sigma``, ``nu``)."""

    model: str
    sigma: float
    nu: float | None

    def _check_law(self, block: str) -> None:
        _choice(self.model, f"{block}.model", NOISE_MODELS, "model")
        _sigma(self.sigma, f"{block}.sigma")
        shape = _LAWS[self.model].shape
        if shape is None and self.nu is not None:
            takers = " or ".join(m for m, law in _LAWS.items() if law.shape == "nu")
            raise InputError(f"{block}.nu", f"only model {takers} takes nu")
        if shape == "nu":
            if self.nu is None:
                raise InputError(f"{block}.nu", f"required for model {self.model}")
            _positive(self.nu, f"{block}.nu", MAX_NU)
        _floats(self, ("sigma", "nu"))

    def as_fields(self) -> dict[str, Any]:
        """Every field by name (``dataclasses.asdict``), an unset ``nu`` left out: records and
        fingerprints of the laws without a shape parameter keep their layout."""
        out = asdict(self)  # type: ignore[call-overload]
        if self.nu is None:
            del out["nu"]
        return dict(out)

    def __repr__(self) -> str:
        shown = ", ".join(f"{k}={v!r}" for k, v in self.as_fields().items())
        return f"{type(self).__name__}({shown})"

    @property
    def law(self) -> _Law:
        return _LAWS[self.model]

    @property
    def least_squares(self) -> bool:
        """Whether the law is least squares on the range (GTSAM's plain range factor)."""
        return self.law.least_squares

    @property
    def length_scaled(self) -> bool:
        """Whether the range's scale grows with it (log-normal: sigma is relative)."""
        return self.law.length_scaled

    @property
    def fisher_args(self) -> tuple[int, float, float]:
        """(code, sigma, shape): the law's arguments of :func:`fisher_weight`."""
        shape = 0.0 if self.nu is None else float(self.nu)
        return self.law.code, float(self.sigma), shape

    def law_key(self) -> str:
        """A short text naming the law and its parameters (for cache tokens)."""
        key = f"{self.model}|{self.sigma!r}"
        return key if self.nu is None else f"{key}|nu={self.nu!r}"

    def _weights(self, length: np.ndarray | float, elasticity: bool) -> np.ndarray:
        arr = np.asarray(length, dtype=float)
        flat = np.ascontiguousarray(arr.reshape(-1))
        return _fisher_weights(*self.fisher_args, flat, elasticity).reshape(arr.shape)

    def fisher_weight(self, length: np.ndarray | float) -> np.ndarray:
        """Fisher weight w(L) of ranges of true length L (:func:`fisher_weight`)."""
        return self._weights(length, False)

    def fisher_weight_elasticity(self, length: np.ndarray | float) -> np.ndarray:
        """d log w / d log L at each length (:func:`fisher_weight_elasticity`)."""
        return self._weights(length, True)

    def fisher_sigma(self, length: np.ndarray | float) -> np.ndarray:
        """1 / sqrt(w(L)): the sigma of the Gaussian range that carries the same information
        (for the least-squares laws, the range's first-order standard deviation)."""
        return 1.0 / np.sqrt(self.fisher_weight(length))

    def scale(self, length: np.ndarray | float) -> np.ndarray:
        """The scale of a range of length L: ``sigma``, or ``sigma * L`` for a length-scaled
        law (log-normal). Estimators apply it to measured ranges."""
        arr = np.asarray(length, dtype=float)
        if self.length_scaled:
            return self.sigma * arr
        return np.full(arr.shape, float(self.sigma))

    def factor_sigma(self, length: np.ndarray | float) -> np.ndarray:
        """Sigma of the range factor of a range of true length L: for a least-squares law
        :meth:`fisher_sigma`, otherwise the law's scale (its loss whitens by it)."""
        if self.least_squares:
            return self.fisher_sigma(length)
        return self.scale(length)


def _standard_draws(noise: RangeNoise, rng: np.random.Generator, shape: tuple[int, ...]) -> Any:
    """The law's standard noise of every range (scale 1), drawn first by :meth:`sample`."""
    if noise.law.shape == "nu":
        return rng.standard_t(float(noise.nu), shape)  # type: ignore[arg-type]
    return rng.standard_normal(shape)


@dataclass(frozen=True, repr=False)  # the repr leaves an unset nu out
class RangeNoise(_RangeLaw):
    """How ranges are measured: a range law (module docstring) plus optional bias, outliers and
    NLOS effects.

    :meth:`sample` draws the law's noise, then adds ``bias`` to every range; with probability
    ``outlier_rate`` a range gets ``+ Uniform(outlier_low, outlier_high)`` metres; a range
    flagged as NLOS (its straight segment crosses an obstacle) is drawn with sigma times
    ``nlos_sigma_scale`` and gets ``+ nlos_bias``. With every extra at its default the draws
    are those of the plain law, number for number, for the same generator. ``nu``: the
    Student-t degrees of freedom (only for ``student_t``, where it is required).
    """

    model: NoiseModelName = "gaussian"
    sigma: float = 0.25
    bias: float = 0.0
    outlier_rate: float = 0.0
    outlier_low: float = 3.0
    outlier_high: float = 8.0
    nlos_bias: float = 0.0
    nlos_sigma_scale: float = 1.0
    nu: float | None = None

    def __post_init__(self) -> None:
        self._check_law("noise")
        _bounded(self.bias, "noise.bias", -MAX_BIAS, MAX_BIAS)
        _bounded(self.outlier_rate, "noise.outliers.rate", 0.0, 1.0)
        low = _bounded(self.outlier_low, "noise.outliers.low", -MAX_BIAS, MAX_BIAS)
        high = _bounded(self.outlier_high, "noise.outliers.high", -MAX_BIAS, MAX_BIAS)
        if low > high:
            raise InputError(
                "noise.outliers.low", f"must not exceed noise.outliers.high ({low:g} > {high:g})"
            )
        _bounded(self.nlos_bias, "noise.nlos.bias", -MAX_BIAS, MAX_BIAS)
        _positive(self.nlos_sigma_scale, "noise.nlos.sigma_scale", 1e6)
        extras = ("bias", "outlier_rate", "outlier_low", "outlier_high", "nlos_bias")
        _floats(self, (*extras, "nlos_sigma_scale"))

    @property
    def ideal(self) -> bool:
        """Whether this is the plain law (no bias, outliers or NLOS effect)."""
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
        law's standard noise of every range first (so the plain law's draws are unchanged),
        then, only when ``outlier_rate > 0``, one uniform per range deciding the outliers and
        one uniform per range for their size.
        """
        length = np.asarray(length, dtype=float)
        n = _standard_draws(self, rng, length.shape)
        sigma: float | np.ndarray = self.sigma
        nlos: np.ndarray | None = None
        if blocked is not None and self.needs_world:
            nlos = np.broadcast_to(np.asarray(blocked, dtype=bool), length.shape)
            sigma = np.where(nlos, self.sigma * self.nlos_sigma_scale, self.sigma)
        r = length * np.exp(sigma * n) if self.length_scaled else length + sigma * n
        if self.bias != 0.0:
            r = r + self.bias
        if nlos is not None and self.nlos_bias != 0.0:
            r = r + np.where(nlos, self.nlos_bias, 0.0)
        if self.outlier_rate > 0.0:
            hit = rng.random(length.shape) < self.outlier_rate
            jump = rng.uniform(self.outlier_low, self.outlier_high, length.shape)
            r = r + np.where(hit, jump, 0.0)
        return r

    def to_dict(self) -> dict[str, Any]:
        """The scenario's ``noise:`` block; ``nu``, the bias, outlier and NLOS keys only when
        they are not at their defaults (so the plain law's block, and every fingerprint of it,
        is unchanged)."""
        d = RangeNoise()
        out: dict[str, Any] = {"model": self.model, "sigma": self.sigma}
        if self.nu is not None:
            out["nu"] = self.nu
        if self.bias != d.bias:
            out["bias"] = self.bias
        if self.outlier_rate != d.outlier_rate:
            out["outliers"] = {
                "rate": self.outlier_rate,
                "low": self.outlier_low,
                "high": self.outlier_high,
            }
        if self.nlos_bias != d.nlos_bias or self.nlos_sigma_scale != d.nlos_sigma_scale:
            out["nlos"] = {"bias": self.nlos_bias, "sigma_scale": self.nlos_sigma_scale}
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RangeNoise:
        """The noise of a ``noise:`` block (:meth:`to_dict`'s layout; missing keys take their
        defaults). Unknown keys are the caller's business (the scenario schema names them)."""
        d = cls()
        outliers = data.get("outliers") or {}
        nlos = data.get("nlos") or {}
        return cls(
            model=data.get("model", d.model),
            sigma=data.get("sigma", d.sigma),
            bias=data.get("bias", d.bias),
            outlier_rate=outliers.get("rate", d.outlier_rate),
            outlier_low=outliers.get("low", d.outlier_low),
            outlier_high=outliers.get("high", d.outlier_high),
            nlos_bias=nlos.get("bias", d.nlos_bias),
            nlos_sigma_scale=nlos.get("sigma_scale", d.nlos_sigma_scale),
            nu=data.get("nu"),
        )


@dataclass(frozen=True, repr=False)  # the repr leaves an unset nu out
class RangeModel(_RangeLaw):
    """What the estimator assumes of the ranges it is given.

    ``model``/``sigma``/``nu``: the range law used to weight each range (Gaussian: sigma metres;
    log-normal: first-order sigma times the measured range; Student-t: its loss with scale sigma
    and ``nu`` degrees of freedom). ``bias``: a known constant that is subtracted from every
    measured range. ``robust``: an M-estimator kernel on the whitened range residual of a
    least-squares law, with tuning constant ``robust_k`` (None: :data:`DEFAULT_ROBUST_K`).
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
    nu: float | None = None

    def __post_init__(self) -> None:
        self._check_law("estimator")
        _bounded(self.bias, "estimator.bias", -MAX_BIAS, MAX_BIAS)
        _choice(self.robust, "estimator.robust", ROBUST_KERNELS, "kernel")
        if self.robust != "none" and not self.least_squares:
            raise InputError(
                "estimator.robust",
                f"model {self.model} has its own robust loss; a kernel applies only to "
                f"least-squares models (use none)",
            )
        if self.robust_k is not None:
            check_robust_k(self.robust_k, "estimator.robust_k")
        _choice(self.estimate_bias, "estimator.estimate_bias", BIAS_ESTIMATIONS)
        _sigma(self.bias_prior_sigma, "estimator.bias_prior_sigma")
        _floats(self, ("bias", "robust_k", "bias_prior_sigma"))

    @classmethod
    def matched(cls, noise: RangeNoise) -> RangeModel:
        """The estimator that knows the simulated law: same model, sigma, nu and bias; no robust
        kernel, no estimated bias (outliers and NLOS effects are not modelled)."""
        return cls(model=noise.model, sigma=noise.sigma, bias=noise.bias, nu=noise.nu)

    @classmethod
    def unless_least_squares(cls, noise: RangeNoise) -> RangeModel | None:
        """What a localizer is given for ranges drawn from ``noise`` when the caller names no
        estimator: None (plain least squares with the noise's sigmas) for a least-squares law,
        else the estimator of the nominal law (no bias, like the least-squares path), whose
        loss the range factors need."""
        return None if noise.least_squares else cls(noise.model, noise.sigma, nu=noise.nu)

    def nominal(self) -> RangeNoise:
        """The plain noise of this model's law (for its Fisher information)."""
        return RangeNoise(model=self.model, sigma=self.sigma, nu=self.nu)

    @property
    def kernel_k(self) -> float | None:
        """The robust kernel's tuning constant (None without a kernel)."""
        if self.robust == "none":
            return None
        return DEFAULT_ROBUST_K[self.robust] if self.robust_k is None else float(self.robust_k)

    @property
    def plain(self) -> bool:
        """Whether this is plain least squares: no kernel, no bias, nothing estimated."""
        return (
            self.least_squares
            and self.robust == "none"
            and self.bias == 0.0
            and self.estimate_bias == "none"
        )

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
        if self.nu is not None:
            out["nu"] = self.nu
        if self.bias_prior_sigma != BIAS_PRIOR_SIGMA:
            out["bias_prior_sigma"] = self.bias_prior_sigma
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, matched: RangeNoise | None = None) -> RangeModel:
        """The model of an ``estimator:`` block (:meth:`to_dict`'s layout). Missing keys take
        the defaults, or with ``matched`` the values of :meth:`matched` of that noise (its
        ``nu`` only while the block keeps its model)."""
        base = cls() if matched is None else cls.matched(matched)
        model = data.get("model", base.model)
        nu = data.get("nu", base.nu if model == base.model else None)
        return cls(
            model=model,
            sigma=data.get("sigma", base.sigma),
            bias=data.get("bias", base.bias),
            robust=data.get("robust", base.robust),
            robust_k=data.get("robust_k", base.robust_k),
            estimate_bias=data.get("estimate_bias", base.estimate_bias),
            bias_prior_sigma=data.get("bias_prior_sigma", base.bias_prior_sigma),
            nu=nu,
        )
