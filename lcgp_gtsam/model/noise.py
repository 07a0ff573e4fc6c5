"""Range measurement noise models (paper section III: gamma = 1 Gaussian, gamma = 2 log-normal).

One object answers the three questions every other module asks of the noise: the Fisher weight
of a range of length L, the first-order standard deviation GTSAM should use for it, and how to
draw a noisy measurement.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from lcgp_gtsam.errors import InputError

NoiseModelName = Literal["gaussian", "lognormal"]
NOISE_MODELS: tuple[str, ...] = ("gaussian", "lognormal")
#: Sigma range in which 1 / sigma^2 and sigma^2 are both finite, normal floats (the scenario
#: schema narrows it to the world's size).
SIGMA_RANGE = (1.0e-100, 1.0e100)


@dataclass(frozen=True)
class RangeNoise:
    """Range noise: additive Gaussian (gamma = 1) or multiplicative log-normal (gamma = 2).

    Log-normal ranges are ``r = L * exp(sigma * n)``, ``n ~ N(0, 1)``: ``log r`` is Gaussian with
    standard deviation sigma, so to first order the range has standard deviation ``sigma * L``.
    """

    model: NoiseModelName = "gaussian"
    sigma: float = 0.25

    def __post_init__(self) -> None:
        if self.model not in NOISE_MODELS:
            choices = " or ".join(NOISE_MODELS)
            raise InputError("noise.model", f"unknown model {self.model!r} (use {choices})")
        if isinstance(self.sigma, bool) or not isinstance(self.sigma, int | float | np.floating):
            raise InputError("noise.sigma", f"must be a number, got {type(self.sigma).__name__}")
        if not (np.isfinite(self.sigma) and self.sigma > 0):
            raise InputError("noise.sigma", f"must be a positive number, got {self.sigma!r}")
        low, high = SIGMA_RANGE
        if not low <= self.sigma <= high:
            raise InputError("noise.sigma", f"must be in [{low:g}, {high:g}], got {self.sigma!r}")

    @property
    def gamma(self) -> int:
        """The paper's gamma: 1 for Gaussian, 2 for log-normal ranges."""
        return 1 if self.model == "gaussian" else 2

    def weight(self, length: np.ndarray | float) -> np.ndarray:
        """Fisher weight w = 1 / (sigma^2 L^(2 gamma - 2)) of a range of true length L."""
        length = np.asarray(length, dtype=float)
        if self.gamma == 1:
            return np.full_like(length, 1.0 / self.sigma**2)
        return 1.0 / (self.sigma**2 * length**2)

    def std(self, length: np.ndarray | float) -> np.ndarray:
        """First-order standard deviation of a measured range (sigma, or sigma * L)."""
        return 1.0 / np.sqrt(self.weight(length))

    def sample(self, length: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Draw noisy ranges for true lengths ``length`` with the generator ``rng``."""
        length = np.asarray(length, dtype=float)
        n = rng.standard_normal(length.shape)
        if self.gamma == 1:
            return length + self.sigma * n
        return length * np.exp(self.sigma * n)
