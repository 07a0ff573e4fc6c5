"""How far the executing team strays from its plan: the deviation model of risk-bounded planning.

A non-anchor executes its plan from its own estimate ``x_t + e_t`` (docs/risk.md, section 1):

* ``controller="waypoint"``: it commands the step from its estimate to its next waypoint, so
  ``d_(t+1) = -e_t + n_t`` (d the deviation from the plan, n the motion noise);
* ``controller="tracking"``: it commands the planned step plus ``gain`` times the estimated
  deviation (:mod:`lcgp_gtsam.model.tracking`), ``d_(t+1) = (1 - g) d_t - g e_t + n_t``.

The estimation error e_t has, per timestep, a worst-axis standard deviation s_t:

* ``estimator="snapshot"``: the robot's block of the snapshot CRLB of the team at its planned
  positions; the errors of different timesteps are independent (fresh ranges each timestep),
  so the per-axis deviation variance obeys ``v_(t+1) = (1 - g)^2 v_t + g^2 s_t^2 + q``;
* ``estimator="isam2"``: the robot's block of the predicted filter covariance (ranges fused
  with odometry of sigma ``odometry_sigma``,
  :func:`~lcgp_gtsam.estimation.predicted_covariance.filter_covariance_profile`). Its errors
  are correlated in time, so only the triangle inequality of standard deviations is used:
  ``u_(t+1) = sqrt(((1 - g) u_t + g s_t)^2 + q)``, valid for any correlation (with ``g = 1``
  the same as the snapshot's recursion).

Both start at 0 when the team stands at its planned starts at t = 0; anchors do not deviate.
A plan made from the team's *estimates* (a replan during execution) starts at a deviation of
worst-axis standard deviation ``start_sigma`` (the estimates' errors): d_t is then
(1 - g)^t d_0 plus the deviation of a start at 0, so by the triangle inequality of standard
deviations (any correlation of d_0 with the later errors) the bound grows by
(1 - g)^t ``start_sigma``. The recursions give an upper bound u_t on the worst-axis standard
deviation of d_t.

:meth:`DeviationModel.profile` is that bound along a given sequence s_t (what the risk
certificate uses). :meth:`DeviationModel.search_sigma` is what the search uses per state, when
only the state's own s is known: the bound as if s had been the same at every earlier
timestep; it is a heuristic (the certificate of the finished plan is the guarantee).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.model.tracking import best_tracking_gain

ESTIMATORS = ("snapshot", "isam2")
CONTROLLERS = ("waypoint", "tracking")


@dataclass(frozen=True)
class DeviationModel:
    """The executing team as the risk margins see it (module docstring).

    ``gain`` is the tracking gain in (0, 1] (1 for the waypoint controller; resolve "best"
    with :func:`resolve_gain` first)."""

    estimator: str = "snapshot"
    controller: str = "waypoint"
    gain: float = 1.0
    motion_noise: float = 0.05
    odometry_sigma: float = 0.1
    #: worst-axis sigma of every non-anchor's deviation at t = 0 (0: it stands at its start)
    start_sigma: float = 0.0

    def __post_init__(self) -> None:
        if self.estimator not in ESTIMATORS:
            raise InputError("risk_estimator", f"must be one of {ESTIMATORS}")
        if self.controller not in CONTROLLERS:
            raise InputError("controller", f"must be one of {CONTROLLERS}")
        if not (math.isfinite(self.gain) and 0.0 < self.gain <= 1.0):
            raise InputError("gain", f"must be in (0, 1], got {self.gain!r}")
        if self.controller == "waypoint" and self.gain != 1.0:
            raise InputError("gain", "applies to the tracking controller only")
        if not (math.isfinite(self.motion_noise) and self.motion_noise >= 0.0):
            raise InputError("motion_noise", f"must be >= 0, got {self.motion_noise!r}")
        if not (math.isfinite(self.odometry_sigma) and self.odometry_sigma > 0.0):
            raise InputError("odometry_sigma", f"must be > 0, got {self.odometry_sigma!r}")
        if not (math.isfinite(self.start_sigma) and self.start_sigma >= 0.0):
            raise InputError("start_sigma", f"must be >= 0, got {self.start_sigma!r}")

    @property
    def correlated(self) -> bool:
        """Whether the estimation errors are correlated in time (the recursion then uses
        the triangle inequality, not the sum of variances)."""
        return self.estimator == "isam2"

    def profile(self, estimate_sigma: np.ndarray) -> np.ndarray:
        """Upper bounds u_t on the deviation's worst-axis standard deviation (..., T) from
        the estimation sigmas s_t (..., T) of the same timesteps (inf propagates)."""
        s = np.asarray(estimate_sigma, dtype=float)
        g, q = self.gain, self.motion_noise**2
        out = np.zeros(s.shape)
        u = np.zeros(s.shape[:-1])
        for t in range(1, s.shape[-1]):
            prev = s[..., t - 1]
            with np.errstate(invalid="ignore"):
                if self.correlated:
                    u = np.sqrt(((1.0 - g) * u + g * prev) ** 2 + q)
                else:
                    u = np.sqrt((1.0 - g) ** 2 * u * u + g * g * prev * prev + q)
            out[..., t] = np.where(np.isfinite(prev), u, np.inf)
            u = out[..., t]
        return out + self.start_term(np.arange(s.shape[-1]))

    def start_term(self, t: np.ndarray | int) -> np.ndarray:
        """(1 - g)^t ``start_sigma``: what a deviation at t = 0 still adds at timestep t."""
        tt = np.asarray(t, dtype=float)
        if self.start_sigma == 0.0:
            return np.zeros(tt.shape)
        return self.start_sigma * (1.0 - self.gain) ** tt

    def search_sigma(
        self, estimate_sigma: np.ndarray, t: int, history_sigma: float | None = None
    ) -> np.ndarray:
        """The deviation sigma the search uses at timestep t for states of estimation sigma
        ``estimate_sigma`` (0 at t = 0). The deviation at t depends on the estimation errors
        of the timesteps before it, which the search does not know at a state: it takes the
        state's own sigma for the last step and ``history_sigma`` (None: the state's own) for
        every step before, i.e. :meth:`profile` of that sequence. With iSAM2 the sigmas are
        first turned into the filter's steady state with that much information per timestep
        (``steady_filter_sigma``)."""
        s = np.asarray(estimate_sigma, dtype=float)
        if t <= 0:
            return np.zeros(s.shape)
        return self._search_sigma(s, t, history_sigma) + self.start_term(t)

    def _search_sigma(self, s: np.ndarray, t: int, history_sigma: float | None) -> np.ndarray:
        g, q = self.gain, self.motion_noise**2
        h = s if history_sigma is None else np.full(s.shape, float(history_sigma))
        with np.errstate(invalid="ignore", over="ignore"):
            if self.correlated:
                s = steady_filter_sigma(s, self.odometry_sigma)
                h = steady_filter_sigma(h, self.odometry_sigma)
                before = np.minimum(_steady_correlated(h, g, q), np.inf) if t > 1 else 0.0
                return np.sqrt(((1.0 - g) * before + g * s) ** 2 + q)
            a = (1.0 - g) ** 2
            growth = 0.0 if a == 0.0 else (1.0 - a ** (t - 1)) / (1.0 - a)
            before = (g * g * h * h + q) * growth
            return np.sqrt(a * before + g * g * s * s + q)


def _steady_correlated(s: np.ndarray, g: float, q: float) -> np.ndarray:
    """The fixed point u = sqrt(((1 - g) u + g s)^2 + q) (the largest u of the recursion)."""
    a, b = 1.0 - g, g * s
    if a == 0.0:
        return np.sqrt(b * b + q)
    c = 1.0 - a * a
    return (a * b + np.sqrt(a * a * b * b + c * (b * b + q))) / c


def steady_filter_sigma(estimate_sigma: np.ndarray, odometry_sigma: float) -> np.ndarray:
    """Steady-state worst-axis sigma of a filter that receives, every timestep, ranges worth
    one snapshot of worst-axis sigma s (information j = 1 / s^2) and odometry of variance
    q_o: the fixed point of lambda = (1 / lambda + q_o)^-1 + j, lambda = j / 2 +
    sqrt(j^2 / 4 + j / q_o)."""
    s = np.asarray(estimate_sigma, dtype=float)
    qo = float(odometry_sigma) ** 2
    with np.errstate(divide="ignore"):
        j = np.where(s > 0, 1.0 / (s * s), np.inf)
        lam = j / 2.0 + np.sqrt(j * j / 4.0 + j / qo)
        return np.where(np.isfinite(lam), 1.0 / np.sqrt(lam), 0.0)


def resolve_gain(
    controller: str, gain: float | str | None, estimator: str, reference_sigma: float, motion: float
) -> float:
    """The tracking gain to plan with: 1 for the waypoint controller; a number as given;
    ``"best"`` (or None): with the snapshot estimator the gain of least steady deviation at
    the reference estimation sigma (:func:`~lcgp_gtsam.model.tracking.best_tracking_gain`),
    with iSAM2 1 (under the correlation-free bound a smaller gain never helps)."""
    if controller == "waypoint":
        if gain not in (None, "best", 1, 1.0):
            raise InputError("gain", "applies to the tracking controller only")
        return 1.0
    if gain is None or gain == "best":
        if estimator == "isam2" or not math.isfinite(reference_sigma):
            return 1.0
        if motion == 0.0:
            raise InputError("motion_noise", "must be > 0 for the best tracking gain")
        return float(best_tracking_gain(reference_sigma, motion))
    return float(gain)
