"""The localizability constraint (LC): bounds on the E- and A-optimality of the network's FIM.

A configuration satisfies the LC when lambda_min(F) >= e_bound (the paper's beta) and
-trace(F^-1) >= a_bound (alpha), F the Fisher information of the non-anchors
(docs/localizability.md). The measures themselves are in :mod:`lcgp_gtsam.model.measures`.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.model.measures import a_optimality, e_optimality


@dataclass(frozen=True)
class LocalizabilityConstraint:
    """User bounds on the FIM: lambda_min(F) >= e_bound (beta) and -trace(F^-1) >= a_bound (alpha).

    A bound that is None is disabled; an E bound <= 0 is disabled too, since lambda_min of a PSD
    matrix is never negative. The constraint is trivial when no bound is active.
    """

    e_bound: float | None = None
    a_bound: float | None = None

    def __post_init__(self) -> None:
        for name in ("e_bound", "a_bound"):
            value = getattr(self, name)
            ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
            if value is not None and not (ok and math.isfinite(value)):
                raise InputError(name, f"must be a finite number or None, got {value!r}")

    @property
    def e_active(self) -> bool:
        """Whether the E bound can fail (beta > 0)."""
        return self.e_bound is not None and self.e_bound > 0

    @property
    def a_active(self) -> bool:
        """Whether the A bound is set."""
        return self.a_bound is not None

    @property
    def is_trivial(self) -> bool:
        """True when no bound is active: every configuration satisfies the constraint."""
        return not (self.e_active or self.a_active)

    def values(self, fim: np.ndarray) -> dict[str, float]:
        """The two measures of F: ``lambda_min`` (E) and ``a_opt`` (-trace(F^-1))."""
        return {"lambda_min": e_optimality(fim), "a_opt": a_optimality(fim)}

    @property
    def active_e_bound(self) -> float | None:
        """beta when the E bound is active, else None."""
        e = self.e_bound
        return float(e) if e is not None and e > 0 else None

    def margin(self, fim: np.ndarray) -> float:
        """Smallest slack over the active bounds (>= 0 iff satisfied); +inf when trivial."""
        slack = math.inf
        beta, alpha = self.active_e_bound, self.a_bound
        if beta is not None:
            slack = min(slack, e_optimality(fim) - beta)
        if alpha is not None:
            slack = min(slack, a_optimality(fim) - float(alpha))
        return slack

    def satisfied_measures(self, lambda_min: np.ndarray, trace_inv: np.ndarray) -> np.ndarray:
        """Vectorized verdict from precomputed measures (see ``measures.spectral_measures``)."""
        ok = np.ones(np.shape(lambda_min), dtype=bool)
        beta, alpha = self.active_e_bound, self.a_bound
        if beta is not None:
            ok &= np.asarray(lambda_min) >= beta
        if alpha is not None:
            ok &= -np.asarray(trace_inv) >= float(alpha)
        return ok

    def satisfied(self, fim: np.ndarray) -> bool:
        """Whether F meets every active bound (an empty F has lambda_min = inf, a_opt = 0)."""
        beta, alpha = self.active_e_bound, self.a_bound
        if beta is not None and not e_optimality(fim) >= beta:
            return False
        return not (alpha is not None and not a_optimality(fim) >= alpha)
