"""The team's online estimator with odometry: one ISAM2 update per timestep.

The graph is the one :func:`~lcgp_gtsam.estimation.smoother.smooth_trajectory` builds for its
``isam2`` method, fed as the run unfolds (the next timestep's ranges depend on where the team
went, so it cannot be given in advance): a ``Point2/3`` per robot and timestep (key
:func:`~lcgp_gtsam.estimation.smoother.trajectory_key`), one ``RangeFactor2/3`` per measured
range (noise from :func:`~lcgp_gtsam.estimation.range_noise.gtsam_range_noise`: the estimator
model's robust kernel; its known bias subtracted), a tight prior on every anchor at its known
position, and one ``BetweenFactorPoint2/3`` per non-anchor and step with its measured
world-frame displacement. New variables start at the dead-reckoned prediction. After the
update of t, empty updates relinearize while a step exceeds the relinearization threshold (at
most ``ISAM2_MAX_RELINEARIZATIONS``), and the filtered estimate of t is read.

The window: a team needs the estimate of the present, not a smoothed history, so by default
the variables older than ``window`` timesteps are marginalized out
(``gtsam.IncrementalFixedLagSmoother``, one ISAM2 kept for the whole run). Without it every
new range moves the smoothed past by more than the relinearization threshold, and each
update relinearizes and re-eliminates hundreds of past variables: the cost of a timestep
grows with the length of the run. With a window the cost per timestep is bounded; the
marginalized past keeps its information (as a linearized prior on the window), so the
filtered estimates differ from the full history's only by the linearization of that prior
(sub-millimetre with the default window). ``window=None`` keeps the full history in a plain
``gtsam.ISAM2``.

A team knows where it starts: each non-anchor gets a weak prior (sigma ``WEAK_PRIOR_SIGMA``)
at its start position at t = 0. Through the odometry chain this keeps every variable
determined, whatever the ranges, so ISAM2 never meets an indeterminate system; the prior is
weaker than the ranges by (range sigma / WEAK_PRIOR_SIGMA)^2 and barely moves a determined
estimate. A GTSAM failure ends the estimator: from then on the team dead-reckons.
"""

from __future__ import annotations

from typing import Any

import gtsam
import numpy as np

from lcgp_gtsam.estimation.localizer import ANCHOR_SIGMA
from lcgp_gtsam.estimation.range_noise import gtsam_range_noise
from lcgp_gtsam.estimation.smoother import (
    ISAM2_MAX_RELINEARIZATIONS,
    ISAM2_RELINEARIZE_THRESHOLD,
    WEAK_PRIOR_SIGMA,
    trajectory_key,
)
from lcgp_gtsam.model.noise import RangeModel

#: Timesteps of the past kept in the estimator by default (older ones are marginalized out).
DEFAULT_ISAM2_WINDOW = 10


class OnlineISAM2:
    """ISAM2 of one run, updated once per timestep (see the module docstring)."""

    def __init__(
        self,
        anchors: np.ndarray,
        dimension: int,
        odometry_sigma: float,
        range_model: RangeModel | None,
        window: int | None = DEFAULT_ISAM2_WINDOW,
    ) -> None:
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(ISAM2_RELINEARIZE_THRESHOLD)
        params.relinearizeSkip = 1
        self.window = window
        self.isam: Any
        if window is None:
            self.isam = gtsam.ISAM2(params)
        else:
            # a variable of timestep s is kept while t - s < window
            self.isam = gtsam.IncrementalFixedLagSmoother(float(window) - 0.5, params)
        self.anchors = np.asarray(anchors, dtype=bool)
        self.n = int(self.anchors.shape[0])
        self.d = int(dimension)
        self.na = np.flatnonzero(~self.anchors)
        self.range_model = range_model
        self.known_bias = 0.0 if range_model is None else float(range_model.bias)
        iso = gtsam.noiseModel.Isotropic.Sigma
        self.anchor_noise: Any = iso(self.d, ANCHOR_SIGMA)
        self.start_noise: Any = iso(self.d, WEAK_PRIOR_SIGMA)
        self.odometry_noise: Any = iso(self.d, float(odometry_sigma))
        self._range_noise: dict[float, Any] = {}
        two = self.d == 2
        self.range_factor: Any = gtsam.RangeFactor2 if two else gtsam.RangeFactor3
        self.prior: Any = gtsam.PriorFactorPoint2 if two else gtsam.PriorFactorPoint3
        self.between: Any = gtsam.BetweenFactorPoint2 if two else gtsam.BetweenFactorPoint3
        self.point: Any = (
            self.isam.calculateEstimatePoint2 if two else self.isam.calculateEstimatePoint3
        )
        self.failed = False

    def _noise(self, sigma: float) -> Any:
        model = self._range_noise.get(sigma)
        if model is None:
            if self.range_model is None:
                model = gtsam.noiseModel.Isotropic.Sigma(1, sigma)
            else:
                model = gtsam_range_noise(self.range_model, sigma)
            self._range_noise[sigma] = model
        return model

    def key(self, t: int, i: int) -> int:
        return trajectory_key(t, i, self.n)

    def update(
        self,
        t: int,
        anchor_positions: np.ndarray,
        pairs: np.ndarray,
        ranges: np.ndarray,
        sigmas: np.ndarray,
        prediction: np.ndarray,
        odometry: np.ndarray | None,
    ) -> np.ndarray | None:
        """Add timestep t and return the (n, d) filtered estimate (None after a failure).

        ``anchor_positions`` (n, d): rows of the anchors are their known positions;
        ``prediction`` (n, d) the start of the new variables (and the start prior at t = 0);
        ``odometry`` (n, d) the measured displacement of each non-anchor from t - 1 to t.
        """
        if self.failed:
            return None
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        stamps: dict[int, float] = {}
        for i in range(self.n):
            values.insert(self.key(t, i), np.ascontiguousarray(prediction[i], dtype=float))
            stamps[self.key(t, i)] = float(t)
        z = np.asarray(ranges, dtype=float) - self.known_bias
        for (i, j), zz, s in zip(pairs.tolist(), z.tolist(), sigmas.tolist(), strict=True):
            graph.add(self.range_factor(self.key(t, i), self.key(t, j), zz, self._noise(s)))
        for i in np.flatnonzero(self.anchors).tolist():
            point = np.ascontiguousarray(anchor_positions[i], dtype=float)
            graph.add(self.prior(self.key(t, i), point, self.anchor_noise))
        for i in self.na.tolist():
            if t == 0:
                point = np.ascontiguousarray(prediction[i], dtype=float)
                graph.add(self.prior(self.key(0, i), point, self.start_noise))
            elif odometry is not None:
                step = np.ascontiguousarray(odometry[i], dtype=float)
                graph.add(
                    self.between(self.key(t - 1, i), self.key(t, i), step, self.odometry_noise)
                )
        try:
            if self.window is None:
                self.isam.update(graph, values)
            else:
                self.isam.update(graph, values, stamps)
            for _ in range(ISAM2_MAX_RELINEARIZATIONS):
                delta = self.isam.getDelta().vector()
                if not delta.size or float(np.max(np.abs(delta))) <= ISAM2_RELINEARIZE_THRESHOLD:
                    break
                self.isam.update()
            est = np.array(
                [self.point(self.key(t, i)) for i in range(self.n)], dtype=float
            ).reshape(self.n, self.d)
        except RuntimeError:
            self.failed = True
            return None
        if not np.all(np.isfinite(est)):
            self.failed = True
            return None
        return est
