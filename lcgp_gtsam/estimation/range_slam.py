"""Range-only localization of one vehicle against beacons at known positions, with odometry.

The estimator of the real-data validation (docs/plaza.md): a chain of ``gtsam.Pose2`` states, one
per odometry sample, tied by ``gtsam.BetweenFactorPose2`` from the odometry, and one range factor
per measured range to a beacon whose position is known. The range model is

    z = s * |p(t) - beacon_j| + b_j + known_bias + noise,

with ``p(t)`` the vehicle position at the range's time stamp, ``b_j`` an unknown offset per
beacon and ``s`` one unknown scale shared by all ranges (a mis-set clock or propagation speed
makes every range too long by the same factor). The noise is the
:class:`~lcgp_gtsam.model.noise.RangeModel`'s robust kernel on a Gaussian of sigma
:attr:`RangeSlamSettings.range_model` ``.sigma`` (re-estimated from the data, see below).

:func:`solve_range_slam` uses no ground truth beyond the initial pose:

1. Initial heading (``heading_search``): the heading of the initial pose is chosen among
   ``heading_candidates`` evenly spaced angles as the one whose dead-reckoned path best explains
   the ranges of the first ``heading_search_distance`` metres travelled (sum of absolute
   residuals after removing each beacon's median residual).
2. First pass: ``gtsam.ISAM2`` over time, one update per ``isam_every`` states, each new state
   initialized by composing the odometry on the latest estimate (as GTSAM's
   RangeISAMExample does), with ``s = 1``, ``b = 0`` and native ``gtsam.RangeFactor2D`` factors
   (each range on the state nearest in time; the beacons are ``Point2`` variables under tight
   priors). Incremental initialization keeps the solve out of the local minima a drifting
   dead-reckoned guess leads a batch solve into.
3. Calibration from the first pass: ``s`` and ``b_j`` by a Huber-weighted least-squares fit of
   the measured ranges on the first pass's distances, and the range sigma as the robust spread
   (1.4826 * median absolute deviation) of the fit's residuals.
4. Joint batch solve: the whole graph at once with ``s`` and ``b_j`` as unknowns
   (``gtsam.symbol('s', 0)``, ``gtsam.symbol('b', j)``: 1-D vectors with weak Gaussian priors)
   and each range a ``gtsam.CustomFactor`` with analytic Jacobians on the position interpolated
   linearly between the two states around its time stamp, started from the first pass and the
   calibration; solved by Gauss-Newton with step halving, then the range sigma is re-estimated
   from its residuals and the solve repeated once. This is the estimate of ``method="batch"``.
5. ``method="isam2"`` only: a second ISAM2 pass over time with the ranges corrected by the joint
   solve's scale and offsets (``(z - b_j) / s``) and its range sigma: the calibration is taken
   as known (as from an earlier calibration run) and the per-update estimates
   (:attr:`RangeSlamResult.filtered`) are what the vehicle would know online; ``poses`` are
   that pass's smoothed estimate after its last update.

Why a Gauss-Newton loop here rather than ``gtsam.LevenbergMarquardtOptimizer``: GTSAM's
optimizers hand their own copy of the values to a Python ``CustomFactor``, which pybind11
converts by copying the whole ``Values`` for every factor call: the cost per iteration grows with
(number of range factors) x (number of states). ``NonlinearFactorGraph.linearize`` called from
Python on a Python-owned ``Values`` passes it without a copy, so the loop linearizes there and
uses GTSAM's elimination for each step.

Only numpy arrays go in and out; this module does no file I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import gtsam
import numpy as np

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.range_noise import gtsam_range_noise
from lcgp_gtsam.model.noise import RangeModel

__all__ = [
    "SLAM_METHODS",
    "RangeSlamResult",
    "RangeSlamSettings",
    "dead_reckoning",
    "odometry_poses",
    "solve_range_slam",
]

SlamMethod = Literal["batch", "isam2"]
SLAM_METHODS: tuple[str, ...] = ("batch", "isam2")
MAD_TO_SIGMA = 1.4826
"""Ratio of the standard deviation to the median absolute deviation of a Gaussian."""
BEACON_SIGMA = 1e-4
"""Prior sigma (m) holding a beacon's Point2 variable at its known position in ISAM2 passes."""
HUBER_K = 1.345
"""Huber constant (in robust sigmas) of the calibration fit."""


def _default_range_model() -> RangeModel:
    return RangeModel(sigma=1.0, robust="huber", estimate_bias="per_anchor", bias_prior_sigma=5.0)


@dataclass(frozen=True)
class RangeSlamSettings:
    """Noise model and solver settings of :func:`solve_range_slam`.

    ``range_model``: robust kernel (``robust``, ``robust_k``), the first pass's range sigma
    (``sigma``), a known bias subtracted from every range (``bias``), and whether one offset per
    beacon is estimated (``estimate_bias`` ``"per_anchor"``, prior sigma ``bias_prior_sigma``;
    ``"none"``: no offsets). ``estimate_scale``: estimate the common range scale ``s`` (prior
    ``1 +- scale_prior_sigma``). ``odometry_sigmas``: standard deviations of one odometry step
    (forward m, lateral m, heading rad). ``prior_sigmas``: of the initial pose (x m, y m,
    heading rad; a loose heading sigma leaves the heading to the ranges, while a sigma near pi
    leaves the heading of a vehicle standing still at the start numerically undetermined).
    ``refine_sigma``: re-estimate the range sigma from residuals (floor ``min_range_sigma``).
    ``method``: the final solve, ``"batch"`` or ``"isam2"``. ``isam_every``: states per ISAM2
    update.
    """

    range_model: RangeModel = field(default_factory=_default_range_model)
    estimate_scale: bool = True
    scale_prior_sigma: float = 0.1
    odometry_sigmas: tuple[float, float, float] = (0.01, 0.01, 0.002)
    prior_sigmas: tuple[float, float, float] = (0.1, 0.1, 1.0)
    heading_search: bool = True
    heading_candidates: int = 72
    heading_search_distance: float = 100.0
    refine_sigma: bool = True
    min_range_sigma: float = 0.05
    method: SlamMethod = "batch"
    isam_every: int = 10
    max_iterations: int = 50

    def __post_init__(self) -> None:
        if self.method not in SLAM_METHODS:
            raise InputError(
                "method", f"must be one of {', '.join(SLAM_METHODS)}, got {self.method!r}"
            )
        if not isinstance(self.range_model, RangeModel):
            raise InputError("range_model", "must be a RangeModel")
        if self.range_model.model != "gaussian":
            raise InputError("estimator.model", "only 'gaussian' ranges are supported here")
        if self.range_model.estimate_bias not in ("none", "per_anchor"):
            raise InputError(
                "estimator.estimate_bias", "must be 'none' or 'per_anchor' (one per beacon)"
            )
        for name in ("odometry_sigmas", "prior_sigmas"):
            v = getattr(self, name)
            if len(v) != 3 or not all(_positive(x) for x in v):
                raise InputError(name, f"must be three positive numbers, got {v!r}")
        for name in ("estimate_scale", "heading_search", "refine_sigma"):
            if not isinstance(getattr(self, name), bool):
                raise InputError(name, f"must be true or false, got {getattr(self, name)!r}")
        for name in ("scale_prior_sigma", "heading_search_distance", "min_range_sigma"):
            if not _positive(getattr(self, name)):
                raise InputError(name, f"must be a positive number, got {getattr(self, name)!r}")
        for name in ("heading_candidates", "isam_every", "max_iterations"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InputError(name, f"must be a positive integer, got {v!r}")


@dataclass
class RangeSlamResult:
    """Outcome of :func:`solve_range_slam` (arrays are numpy).

    ``poses`` (N, 3) x, y, heading of every state (final solve); ``filtered`` (N, 3) each
    state's estimate right after the ISAM2 update that added it (the last ISAM2 pass: what the
    vehicle knew online); ``dead_reckoning`` (N, 3) the odometry integrated from the initial
    pose with the chosen ``initial_heading``; ``biases`` (B,) per-beacon offsets and ``scale``
    of the final solve; ``calibration_biases`` / ``calibration_scale`` the first pass's fit;
    ``range_sigma`` of the final solve; ``range_residuals`` (K,) model minus measured range;
    ``iterations`` of the joint batch solve; ``final_error``: the joint graph's error at the
    returned estimate.
    """

    poses: np.ndarray
    filtered: np.ndarray
    dead_reckoning: np.ndarray
    biases: np.ndarray
    scale: float
    calibration_biases: np.ndarray
    calibration_scale: float
    range_sigma: float
    initial_heading: float
    range_residuals: np.ndarray
    iterations: int
    final_error: float


def _positive(x: object) -> bool:
    return not isinstance(x, bool) and isinstance(x, int | float) and math.isfinite(x) and x > 0


def _x(i: int) -> int:
    return gtsam.symbol("x", i)


def _b(j: int) -> int:
    return gtsam.symbol("b", j)


def _l(j: int) -> int:
    return gtsam.symbol("l", j)


_S = gtsam.symbol("s", 0)


def odometry_poses(distance: np.ndarray, heading_change: np.ndarray) -> list[gtsam.Pose2]:
    """Relative poses of odometry steps given as distance travelled and heading change.

    The vehicle moves along the chord of a circular arc: ``distance`` in the direction of half
    the heading change, then it has turned by the whole heading change.
    """
    half = 0.5 * np.asarray(heading_change, dtype=float)
    d = np.asarray(distance, dtype=float)
    return [
        gtsam.Pose2(float(di * math.cos(h)), float(di * math.sin(h)), float(2.0 * h))
        for di, h in zip(d, half, strict=True)
    ]


def dead_reckoning(start: np.ndarray, steps: Sequence[gtsam.Pose2]) -> np.ndarray:
    """Poses (len(steps) + 1, 3) of composing the relative ``steps`` from ``start``."""
    pose = gtsam.Pose2(float(start[0]), float(start[1]), float(start[2]))
    out = np.empty((len(steps) + 1, 3))
    out[0] = (pose.x(), pose.y(), pose.theta())
    for i, step in enumerate(steps):
        pose = pose.compose(step)
        out[i + 1] = (pose.x(), pose.y(), pose.theta())
    return out


@dataclass(frozen=True)
class _Ranges:
    """Ranges attached to the state chain: between states ``lo`` and ``lo + 1`` at ``alpha``."""

    lo: np.ndarray
    alpha: np.ndarray
    beacon: np.ndarray
    z: np.ndarray

    @property
    def nearest(self) -> np.ndarray:
        return self.lo + (self.alpha >= 0.5)

    def subset(self, mask: np.ndarray) -> _Ranges:
        return _Ranges(self.lo[mask], self.alpha[mask], self.beacon[mask], self.z[mask])


def _attach(times: np.ndarray, range_t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = len(times)
    lo = np.clip(np.searchsorted(times, range_t, side="right") - 1, 0, n - 2)
    alpha = np.clip((range_t - times[lo]) / (times[lo + 1] - times[lo]), 0.0, 1.0)
    return lo.astype(np.int64), alpha


def _distances(poses: np.ndarray, ranges: _Ranges, beacons_xy: np.ndarray) -> np.ndarray:
    a = ranges.alpha[:, None]
    p = (1.0 - a) * poses[ranges.lo, :2] + a * poses[ranges.lo + 1, :2]
    return np.linalg.norm(p - beacons_xy[ranges.beacon], axis=1)


ErrorFunc = Callable[[gtsam.CustomFactor, gtsam.Values, list[np.ndarray] | None], np.ndarray]


def _range_error_func(
    beacon_xy: np.ndarray, alpha: float, with_bias: bool, with_scale: bool, offset: float
) -> ErrorFunc:
    """Error ``s * |p(alpha) - beacon| + b + offset`` (``offset`` = known bias - measured) of a
    CustomFactor over keys (x_lo, x_lo+1[, b_j][, s])."""
    bx, by = float(beacon_xy[0]), float(beacon_xy[1])
    w0, w1 = 1.0 - alpha, alpha

    def error(
        this: gtsam.CustomFactor, values: gtsam.Values, jac: list[np.ndarray] | None
    ) -> np.ndarray:
        keys = this.keys()
        p0 = values.atPose2(keys[0])
        p1 = values.atPose2(keys[1])
        px = w0 * p0.x() + w1 * p1.x() - bx
        py = w0 * p0.y() + w1 * p1.y() - by
        dist = math.hypot(px, py)
        b = float(values.atVector(keys[2])[0]) if with_bias else 0.0
        s = float(values.atVector(keys[-1])[0]) if with_scale else 1.0
        if jac is not None:
            ux, uy = (px / dist, py / dist) if dist > 1e-9 else (0.0, 0.0)
            # The translation of a Pose2 moves by R * v for a tangent step (v, omega).
            for idx, (pose, w) in enumerate(((p0, w0), (p1, w1))):
                c, sn = math.cos(pose.theta()), math.sin(pose.theta())
                jac[idx] = np.array([[s * w * (ux * c + uy * sn), s * w * (uy * c - ux * sn), 0.0]])
            if with_bias:
                jac[2] = np.ones((1, 1))
            if with_scale:
                jac[len(keys) - 1] = np.array([[dist]])
        return np.array([s * dist + b + offset])

    return error


class _Problem:
    """Factor-graph pieces of one dataset."""

    def __init__(
        self,
        steps: Sequence[gtsam.Pose2],
        start: np.ndarray,
        beacons_xy: np.ndarray,
        ranges: _Ranges,
        settings: RangeSlamSettings,
    ) -> None:
        self.steps = steps
        self.start = start
        self.beacons_xy = beacons_xy
        self.ranges = ranges
        self.settings = settings
        self.with_bias = settings.range_model.estimate_bias == "per_anchor"
        self.with_scale = settings.estimate_scale
        self.known_bias = float(settings.range_model.bias)
        self.odometry_noise = gtsam.noiseModel.Diagonal.Sigmas(
            np.asarray(settings.odometry_sigmas, dtype=float)
        )

    @property
    def n_states(self) -> int:
        return len(self.steps) + 1

    def pose_prior(self) -> gtsam.PriorFactorPose2:
        noise = gtsam.noiseModel.Diagonal.Sigmas(np.asarray(self.settings.prior_sigmas, float))
        return gtsam.PriorFactorPose2(_x(0), gtsam.Pose2(*map(float, self.start)), noise)

    def odometry_factor(self, i: int) -> gtsam.BetweenFactorPose2:
        return gtsam.BetweenFactorPose2(_x(i), _x(i + 1), self.steps[i], self.odometry_noise)

    # ---- incremental pass: native factors, calibration fixed -------------------------------

    def isam_pass(
        self,
        scale: float,
        biases: np.ndarray,
        sigma: float,
        progress: Callable[[int], None] | None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """ISAM2 over time with ranges corrected to ``(z - bias - b_j) / scale``; returns the
        smoothed poses after the last update and each state's estimate when it was added."""
        s = self.settings
        r = self.ranges
        corrected = (r.z - self.known_bias - biases[r.beacon]) / scale
        noise = gtsam_range_noise(s.range_model, sigma / scale)
        nearest = r.nearest
        order = np.argsort(nearest, kind="stable")
        until = np.searchsorted(nearest[order], np.arange(self.n_states), side="right")
        isam = gtsam.ISAM2(gtsam.ISAM2Params())
        graph = gtsam.NonlinearFactorGraph()
        init = gtsam.Values()
        beacon_noise = gtsam.noiseModel.Isotropic.Sigma(2, BEACON_SIGMA)
        for j, xy in enumerate(self.beacons_xy):
            graph.add(gtsam.PriorFactorPoint2(_l(j), np.asarray(xy, float), beacon_noise))
            init.insert(_l(j), np.asarray(xy, float))
        graph.add(self.pose_prior())
        pose = gtsam.Pose2(*map(float, self.start))
        init.insert(_x(0), pose)
        filtered = np.empty((self.n_states, 3))
        first_pending = 0
        for i in range(self.n_states):
            if i > 0:
                graph.add(self.odometry_factor(i - 1))
                pose = pose.compose(self.steps[i - 1])
                init.insert(_x(i), pose)
            for k in order[(until[i - 1] if i > 0 else 0) : until[i]]:
                j = int(r.beacon[k])
                graph.add(gtsam.RangeFactor2D(_x(i), _l(j), float(corrected[k]), noise))
            if i + 1 - first_pending >= s.isam_every or i == self.n_states - 1:
                isam.update(graph, init)
                for m in range(first_pending, i + 1):
                    p = isam.calculateEstimatePose2(_x(m))
                    filtered[m] = (p.x(), p.y(), p.theta())
                pose = isam.calculateEstimatePose2(_x(i))
                graph = gtsam.NonlinearFactorGraph()
                init = gtsam.Values()
                if progress is not None:
                    progress(i + 1 - first_pending)
                first_pending = i + 1
        est = isam.calculateEstimate()
        return _read_poses(est, self.n_states), filtered

    # ---- joint batch solve: CustomFactor ranges with scale and bias unknowns -----------------

    def joint_graph(self, sigma: float) -> gtsam.NonlinearFactorGraph:
        s = self.settings
        g = gtsam.NonlinearFactorGraph()
        g.add(self.pose_prior())
        for i in range(len(self.steps)):
            g.add(self.odometry_factor(i))
        if self.with_bias:
            noise = gtsam.noiseModel.Isotropic.Sigma(1, float(s.range_model.bias_prior_sigma))
            for j in range(len(self.beacons_xy)):
                g.add(gtsam.PriorFactorVector(_b(j), np.zeros(1), noise))
        if self.with_scale:
            noise = gtsam.noiseModel.Isotropic.Sigma(1, float(s.scale_prior_sigma))
            g.add(gtsam.PriorFactorVector(_S, np.ones(1), noise))
        range_noise = gtsam_range_noise(s.range_model, sigma)
        r = self.ranges
        for k in range(len(r.z)):
            lo, j = int(r.lo[k]), int(r.beacon[k])
            keys = [_x(lo), _x(lo + 1)]
            if self.with_bias:
                keys.append(_b(j))
            if self.with_scale:
                keys.append(_S)
            func = _range_error_func(
                self.beacons_xy[j],
                float(r.alpha[k]),
                self.with_bias,
                self.with_scale,
                self.known_bias - float(r.z[k]),
            )
            g.add(gtsam.CustomFactor(range_noise, keys, func))
        return g

    def ordering(self) -> gtsam.Ordering:
        """States in time order, then the offsets and the scale: the shared unknowns end up in
        one small dense block at the root instead of filling in the chain."""
        order = gtsam.Ordering()
        for i in range(self.n_states):
            order.push_back(_x(i))
        if self.with_bias:
            for j in range(len(self.beacons_xy)):
                order.push_back(_b(j))
        if self.with_scale:
            order.push_back(_S)
        return order

    def joint_values(self, poses: np.ndarray, biases: np.ndarray, scale: float) -> gtsam.Values:
        v = gtsam.Values()
        for i, p in enumerate(poses):
            v.insert(_x(i), gtsam.Pose2(float(p[0]), float(p[1]), float(p[2])))
        if self.with_bias:
            for j in range(len(self.beacons_xy)):
                v.insert(_b(j), np.array([float(biases[j])]))
        if self.with_scale:
            v.insert(_S, np.array([float(scale)]))
        return v

    def read_joint(self, values: gtsam.Values) -> tuple[np.ndarray, np.ndarray, float]:
        poses = _read_poses(values, self.n_states)
        biases = np.zeros(len(self.beacons_xy))
        if self.with_bias:
            biases = np.array([values.atVector(_b(j))[0] for j in range(len(self.beacons_xy))])
        scale = float(values.atVector(_S)[0]) if self.with_scale else 1.0
        return poses, biases, scale

    def residuals(self, poses: np.ndarray, biases: np.ndarray, scale: float) -> np.ndarray:
        """Model minus measured range of every range."""
        r = self.ranges
        d = _distances(poses, r, self.beacons_xy)
        return scale * d + biases[r.beacon] + self.known_bias - r.z

    def calibrate(self, poses: np.ndarray) -> tuple[float, np.ndarray, float]:
        """Scale, per-beacon offsets and robust residual sigma fitted to ``poses``'s distances
        (Huber-weighted least squares, iteratively reweighted)."""
        r = self.ranges
        d = _distances(poses, r, self.beacons_xy)
        y = r.z - self.known_bias
        cols = []
        if self.with_scale:
            cols.append(d)
        if self.with_bias:
            cols.extend((r.beacon == j).astype(float) for j in range(len(self.beacons_xy)))
        scale, biases = 1.0, np.zeros(len(self.beacons_xy))
        if cols:
            a = np.column_stack(cols)
            w = np.ones(len(y))
            for _ in range(20):
                sw = np.sqrt(w)
                coef = np.linalg.lstsq(a * sw[:, None], y * sw, rcond=None)[0]
                res = y - a @ coef
                sig = max(MAD_TO_SIGMA * float(np.median(np.abs(res))), 1e-9)
                u = np.abs(res) / (HUBER_K * sig)
                w = np.where(u <= 1.0, 1.0, 1.0 / np.maximum(u, 1e-12))
            if self.with_scale:
                scale, coef = float(coef[0]), coef[1:]
            if self.with_bias:
                biases = np.asarray(coef, dtype=float)
        res = scale * d + biases[r.beacon] - y
        return scale, biases, _robust_sigma(res)


def _read_poses(values: gtsam.Values, n: int) -> np.ndarray:
    out = np.empty((n, 3))
    for i in range(n):
        p = values.atPose2(_x(i))
        out[i] = (p.x(), p.y(), p.theta())
    return out


def _robust_sigma(x: np.ndarray) -> float:
    return float(MAD_TO_SIGMA * np.median(np.abs(x - np.median(x))))


def _gauss_newton(
    graph: gtsam.NonlinearFactorGraph,
    values: gtsam.Values,
    ordering: gtsam.Ordering,
    max_iterations: int,
    relative_tolerance: float = 1e-6,
) -> tuple[gtsam.Values, int, float]:
    """Gauss-Newton with step halving (at most 10 halvings); stops when the error's relative
    decrease falls below ``relative_tolerance``. Returns values, iterations, final error."""
    error = graph.error(values)
    iterations = 0
    for iterations in range(1, max_iterations + 1):  # noqa: B007
        delta = graph.linearize(values).optimize(ordering)
        step = 1.0
        for _ in range(11):
            candidate = values.retract(delta.scale(step))
            new_error = graph.error(candidate)
            if new_error <= error:
                break
            step *= 0.5
        else:
            break
        decrease = error - new_error
        values, error = candidate, new_error
        if decrease <= relative_tolerance * max(error, 1e-300):
            break
    return values, iterations, float(error)


def _choose_heading(start: np.ndarray, steps: Sequence[gtsam.Pose2], problem: _Problem) -> float:
    """Initial heading whose dead-reckoned path best explains the early ranges."""
    s = problem.settings
    travelled = np.concatenate([[0.0], np.cumsum([math.hypot(p.x(), p.y()) for p in steps])])
    last = int(np.searchsorted(travelled, s.heading_search_distance, side="right"))
    last = max(1, min(last, len(steps)))
    r = problem.ranges
    use = r.lo + 1 <= last
    if not np.any(use):
        return float(start[2])
    sub = r.subset(use)
    beacons = np.unique(sub.beacon)
    best, best_cost = float(start[2]), math.inf
    for h in start[2] + 2.0 * math.pi * np.arange(s.heading_candidates) / s.heading_candidates:
        dr = dead_reckoning(np.array([start[0], start[1], h]), steps[:last])
        res = sub.z - _distances(dr, sub, problem.beacons_xy)
        cost = 0.0
        for j in beacons:
            rj = res[sub.beacon == j]
            cost += float(np.sum(np.abs(rj - np.median(rj))))
        if cost < best_cost:
            best, best_cost = float(h), cost
    return math.atan2(math.sin(best), math.cos(best))


def _check_inputs(
    times: np.ndarray,
    distance: np.ndarray,
    heading_change: np.ndarray,
    start: np.ndarray,
    beacons_xy: np.ndarray,
    range_times: np.ndarray,
    range_beacon: np.ndarray,
    ranges: np.ndarray,
) -> None:
    n = len(times)
    if n < 2 or not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0):
        raise InputError("times", "need at least two finite, strictly increasing time stamps")
    if distance.shape != (n - 1,) or heading_change.shape != (n - 1,):
        raise InputError("odometry", f"need {n - 1} odometry steps for {n} states")
    if not (np.all(np.isfinite(distance)) and np.all(np.isfinite(heading_change))):
        raise InputError("odometry", "must be finite")
    if start.shape != (3,) or not np.all(np.isfinite(start)):
        raise InputError("start", "must be a finite pose (x, y, heading)")
    if beacons_xy.ndim != 2 or beacons_xy.shape[1] != 2 or len(beacons_xy) == 0:
        raise InputError("beacons", "must be a non-empty (B, 2) array")
    k = len(ranges)
    if range_times.shape != (k,) or range_beacon.shape != (k,) or k == 0:
        raise InputError("ranges", "need matching non-empty times, beacons and ranges")
    if not (np.all(np.isfinite(range_times)) and np.all(np.isfinite(ranges))):
        raise InputError("ranges", "must be finite")
    if range_beacon.min() < 0 or range_beacon.max() >= len(beacons_xy):
        raise InputError("ranges", "beacon index out of range")


def solve_range_slam(
    times: np.ndarray,
    distance: np.ndarray,
    heading_change: np.ndarray,
    start: np.ndarray,
    beacons_xy: np.ndarray,
    range_times: np.ndarray,
    range_beacon: np.ndarray,
    ranges: np.ndarray,
    settings: RangeSlamSettings | None = None,
    *,
    progress: Callable[[int], None] | None = None,
) -> RangeSlamResult:
    """Estimate the vehicle's poses at ``times`` (N,) from odometry and beacon ranges.

    ``distance``, ``heading_change`` (N-1,): odometry from state i to i+1; ``start`` (3,): the
    known initial pose (with the heading search on, its heading is replaced by the search's);
    ``beacons_xy`` (B, 2); the ranges: time stamps (K,), index into ``beacons_xy`` (K,) and
    measured range (K,). ``progress`` is called with the number of states each ISAM2 update
    added (once per state per ISAM2 pass: two passes with ``method="isam2"``, one otherwise).
    """
    s = settings or RangeSlamSettings()
    times = np.asarray(times, dtype=float)
    distance = np.asarray(distance, dtype=float)
    heading_change = np.asarray(heading_change, dtype=float)
    start = np.asarray(start, dtype=float).copy()
    beacons_xy = np.asarray(beacons_xy, dtype=float)
    range_times = np.asarray(range_times, dtype=float)
    range_beacon = np.asarray(range_beacon, dtype=np.int64)
    ranges = np.asarray(ranges, dtype=float)
    _check_inputs(
        times, distance, heading_change, start, beacons_xy, range_times, range_beacon, ranges
    )
    steps = odometry_poses(distance, heading_change)
    lo, alpha = _attach(times, range_times)
    attached = _Ranges(lo, alpha, range_beacon, ranges)
    problem = _Problem(steps, start, beacons_xy, attached, s)
    if s.heading_search:
        start[2] = _choose_heading(start, steps, problem)
        problem = _Problem(steps, start, beacons_xy, attached, s)
    dr = dead_reckoning(start, steps)

    sigma = float(s.range_model.sigma)
    first, filtered = problem.isam_pass(1.0, np.zeros(len(beacons_xy)), sigma, progress)
    cal_scale, cal_biases, cal_sigma = problem.calibrate(first)
    if s.refine_sigma:
        sigma = max(cal_sigma, s.min_range_sigma)

    poses, biases, scale = first, cal_biases, cal_scale
    values = problem.joint_values(poses, biases, scale)
    ordering = problem.ordering()
    iterations = 0
    rounds = 2 if s.refine_sigma else 1
    for round_ in range(rounds):
        if round_ > 0:
            res = problem.residuals(poses, biases, scale)
            sigma = max(_robust_sigma(res), s.min_range_sigma)
        graph = problem.joint_graph(sigma)
        values, its, final_error = _gauss_newton(graph, values, ordering, s.max_iterations)
        iterations += its
        poses, biases, scale = problem.read_joint(values)
    if s.method == "isam2":
        poses, filtered = problem.isam_pass(scale, biases, sigma, progress)
        final_error = float(graph.error(problem.joint_values(poses, biases, scale)))
    return RangeSlamResult(
        poses=poses,
        filtered=filtered,
        dead_reckoning=dr,
        biases=biases,
        scale=scale,
        calibration_biases=cal_biases,
        calibration_scale=cal_scale,
        range_sigma=sigma,
        initial_heading=float(start[2]),
        range_residuals=problem.residuals(poses, biases, scale),
        iterations=iterations,
        final_error=final_error,
    )
