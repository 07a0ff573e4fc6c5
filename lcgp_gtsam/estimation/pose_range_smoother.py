"""Range-aided pose-graph smoothing of a :class:`~lcgp_gtsam.model.pose_range_log.PoseRangeLog`.

The factor graph of a PyFactorGraph problem, in GTSAM:

* a ``Pose2``/``Pose3`` per pose vertex, key ``gtsam.symbol(robot letter, index)``, and a
  ``Point2``/``Point3`` per beacon, key ``gtsam.symbol('L', k)``;
* a ``BetweenFactorPose2/3`` per relative-pose edge (odometry and loop closures) with the
  edge's full covariance;
* a range factor per range (pose-beacon ``RangeFactor2D/3D``, pose-pose ``RangeFactorPose2/3``,
  beacon-beacon ``RangeFactor2/3``) with the range's own sigma and, by default, a Huber kernel
  (:func:`~lcgp_gtsam.estimation.range_noise.gtsam_range_noise`);
* the file's pose and beacon priors; a beacon without a prior is known (a tight prior of
  ``ANCHOR_SIGMA`` at its vertex);
* in 2-D, a ``BearingRangeFactor2D`` per ``EDGE_SE2_XY`` record (a beacon's position seen
  from a pose), its covariance carried to bearing and range to first order.

Where each robot starts (``start``): ``file`` puts a prior at the robot's first pose vertex
(as the Plaza estimator uses the ground truth's first pose); ``ranges`` gives it no prior and
starts its dead reckoning at the rigid transform that best fits its ranges to the beacons
(:func:`align_to_beacons`, a robust fit from a grid of headings), the only way when the file
does not know where the robot started; ``auto`` uses ``ranges`` for a robot that ranges to at
least d + 1 beacons when the vertices are the dead reckoning of the odometry (then they hold
no ground truth, :func:`vertices_are_dead_reckoning`), else ``file``. A robot with a pose prior
of its own in the file gets no start prior.

``method="batch"`` is one Levenberg-Marquardt solve of the whole graph; with a kernel it is
preceded by a least-squares solve whose range residuals are tested for outliers
(:func:`ranges_have_outliers`): when they hold none, the least-squares solution (the
maximum-likelihood estimate under the file's Gaussian noise) is the estimate, since a kernel
could only pull it off the inliers it down-weights; else the robust solve runs from the same
start. ``method="isam2"``
adds the poses in time order to ``gtsam.ISAM2`` (each with the factors whose variables are
then all present), as a robot would run it online; the estimate of a pose is the filtered one,
read right after its update. ISAM2 needs every update determined, so a ``ranges`` robot gets a
weak prior (``WEAK_START_SIGMAS``) at its aligned start. ``init="odometry"`` starts from the
dead reckoning of the first vertices without the alignment (the plain baseline).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import gtsam
import numpy as np

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.localizer import _INDETERMINANT, ANCHOR_SIGMA, LocalizationStatus
from lcgp_gtsam.estimation.range_noise import gtsam_range_noise
from lcgp_gtsam.model.noise import BIAS_PRIOR_SIGMA, ROBUST_KERNELS, RangeModel
from lcgp_gtsam.model.pose_range_log import (
    BEACON_PREFIX,
    PoseRangeLog,
    covariance_matrices,
    pose_columns,
)

__all__ = [
    "INITS",
    "METHODS",
    "STARTS",
    "PoseRangeEstimate",
    "PoseRangeSettings",
    "align_to_beacons",
    "dead_reckoning",
    "range_residuals",
    "ranges_have_outliers",
    "smooth_pose_ranges",
    "vertices_are_dead_reckoning",
]

METHODS: tuple[str, ...] = ("batch", "isam2")
STARTS: tuple[str, ...] = ("auto", "file", "ranges")
INITS: tuple[str, ...] = ("aligned", "odometry")
#: Sigmas (m, rad) of ISAM2's prior at the aligned start of a robot without a known start.
WEAK_START_SIGMAS = (10.0, 1.0)
#: Vertices within this distance (m) of the dead reckoning are taken to be the dead reckoning.
DEAD_RECKONING_TOLERANCE = 1e-6
#: Headings tried by :func:`align_to_beacons`.
ALIGN_HEADINGS = 24
#: Level of the outlier test of the least-squares range residuals (:func:`ranges_have_outliers`).
OUTLIER_TEST_ALPHA = 0.05
#: Standard deviation of the zero-mean prior on ``s`` of the shared range scale ``1 + s``.
SCALE_PRIOR_SIGMA = 0.1
#: Key of the shared range scale (robots are capital letters, so no pose has it).
SCALE_KEY = int(gtsam.symbol("s", 0))
#: ISAM2 relinearizes a variable whose linear update exceeds this.
ISAM2_RELINEARIZE_THRESHOLD = 0.01


@dataclass(frozen=True)
class PoseRangeSettings:
    """How :func:`smooth_pose_ranges` solves (see the module docstring).

    ``robust``/``robust_k``: the kernel on the ranges (``none`` for plain least squares);
    ``start_sigmas``: (m, rad) of the prior at a ``file`` start; ``marginals``: covariances
    of the positions; ``max_iterations`` of Levenberg-Marquardt; ``odometry_scale`` multiplies
    the standard deviations of every relative-pose edge (1: the file's own); ``beacon_bias``
    estimates one range offset per beacon (a zero-mean prior of ``bias_prior_sigma`` m), added
    to every range to that beacon (:func:`_biased_range_error`); ``relative_positions`` uses
    the 2-D ``EDGE_SE2_XY`` records (a beacon's position in a pose's frame) as
    ``BearingRangeFactor2D`` (:func:`_bearing_range`; 3-D ones are not used);
    ``range_scale`` estimates one scale ``1 + s`` shared by every range to a beacon (a
    mis-set propagation speed or clock; a zero-mean prior of ``scale_prior_sigma`` on ``s``),
    which multiplies the distance in those ranges (:func:`_biased_range_error`);
    ``outlier_test`` (batch with a kernel only): solve by least squares first and keep that
    solution when its range residuals hold no outlier (:func:`ranges_have_outliers`), else
    solve with the kernel (from the same start).
    """

    method: str = "batch"
    robust: str = "huber"
    robust_k: float | None = None
    start: str = "auto"
    init: str = "aligned"
    start_sigmas: tuple[float, float] = (0.01, 0.01)
    marginals: bool = True
    max_iterations: int = 100
    odometry_scale: float = 1.0
    beacon_bias: bool = False
    bias_prior_sigma: float = BIAS_PRIOR_SIGMA
    relative_positions: bool = True
    outlier_test: bool = True
    range_scale: bool = False
    scale_prior_sigma: float = SCALE_PRIOR_SIGMA

    def __post_init__(self) -> None:
        for name, value, allowed in (
            ("method", self.method, METHODS),
            ("start", self.start, STARTS),
            ("init", self.init, INITS),
            ("robust", self.robust, ROBUST_KERNELS),
        ):
            if value not in allowed:
                raise InputError(name, f"unknown {name} {value!r} (use {', '.join(allowed)})")
        if len(self.start_sigmas) != 2 or not all(
            math.isfinite(s) and s > 0 for s in self.start_sigmas
        ):
            raise InputError("start_sigmas", "must be two positive numbers (m, rad)")
        if not (math.isfinite(self.odometry_scale) and self.odometry_scale > 0):
            raise InputError("odometry_scale", "must be a positive number")
        if not (isinstance(self.max_iterations, int) and self.max_iterations > 0):
            raise InputError("max_iterations", "must be a positive integer")
        sigmas: dict[str, float] = {
            "bias_prior_sigma": self.bias_prior_sigma,
            "scale_prior_sigma": self.scale_prior_sigma,
        }
        for name, sigma in sigmas.items():
            if not (math.isfinite(sigma) and sigma > 0):
                raise InputError(name, "must be a positive number")

    def range_model(self) -> RangeModel:
        return RangeModel(robust=self.robust, robust_k=self.robust_k)  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, object]:
        return {
            "method": self.method,
            "robust": self.robust,
            "robust_k": self.range_model().kernel_k,
            "start": self.start,
            "init": self.init,
            "start_sigmas": list(self.start_sigmas),
            "max_iterations": self.max_iterations,
            "odometry_scale": self.odometry_scale,
            "beacon_bias": self.beacon_bias,
            "bias_prior_sigma": self.bias_prior_sigma if self.beacon_bias else None,
            "relative_positions": self.relative_positions,
            "outlier_test": self.outlier_test,
            "range_scale": self.range_scale,
            "scale_prior_sigma": self.scale_prior_sigma if self.range_scale else None,
        }


@dataclass(frozen=True)
class PoseRangeEstimate:
    """The estimate of every pose vertex (rows of ``log.poses``).

    ``positions`` (N, d); ``headings`` (N,) 2-D heading (NaN in 3-D); ``covariances``
    (N, d, d) world-frame position covariances (NaN without marginals); ``status`` (N,) texts;
    ``dead_reckoning`` (N, d) from the first vertices; ``initial`` (N, d) where the solver
    started; ``range_residuals`` (m,) measured minus estimated range (and estimated bias);
    ``starts``: how each robot started (file, ranges or prior); ``beacon_biases`` the
    estimated range offset of each beacon (empty unless estimated); ``range_scale`` the
    estimated shared scale ``1 + s`` of the beacon ranges (NaN unless estimated).
    """

    positions: np.ndarray
    headings: np.ndarray
    covariances: np.ndarray
    status: np.ndarray
    dead_reckoning: np.ndarray
    initial: np.ndarray
    range_residuals: np.ndarray
    starts: dict[str, str]
    iterations: int
    final_error: float
    settings: PoseRangeSettings
    notes: list[str] = field(default_factory=list)
    beacon_biases: dict[str, float] = field(default_factory=dict)
    range_scale: float = math.nan


# ---------------------------------------------------------------------------------------------
# Poses and keys


def pose_key(robot: str, t: int) -> int:
    return int(gtsam.symbol(robot, int(t)))


def beacon_key(name: str) -> int:
    return int(gtsam.symbol(BEACON_PREFIX, int(name[len(BEACON_PREFIX) :])))


def bias_key(name: str) -> int:
    return int(gtsam.symbol("b", int(name[len(BEACON_PREFIX) :])))


def _biased_range_error(z: float, d: int, bias: bool = True, scale: bool = False) -> Any:
    """Error of a ``gtsam.CustomFactor`` on (pose, beacon[, bias][, scale]):
    ``(1 + s) |t - b| + bias - z`` with ``t`` the pose's translation (``bias`` and ``s`` zero
    when not keys); Jacobians: ``1 + s`` times the unit vector rotated into the pose's tangent
    (translation part; a rotation does not move the translation to first order), minus
    ``1 + s`` times the unit vector, one, the distance."""

    def error(this: Any, values: gtsam.Values, jacobians: list[np.ndarray] | None) -> np.ndarray:
        keys = this.keys()
        kp, kb = keys[0], keys[1]
        pose = values.atPose2(kp) if d == 2 else values.atPose3(kp)
        point = values.atPoint2(kb) if d == 2 else values.atPoint3(kb)
        diff = _translation(pose) - np.asarray(point, dtype=float)
        dist = float(np.linalg.norm(diff))
        offset = float(values.atVector(keys[2])[0]) if bias else 0.0
        factor = 1.0 + float(values.atVector(keys[-1])[0]) if scale else 1.0
        if jacobians is not None:
            unit = diff / dist if dist > 0 else np.zeros(d)
            rot = np.asarray(pose.rotation().matrix(), dtype=float)
            local = factor * (unit @ rot)
            jp = np.concatenate([local, [0.0]]) if d == 2 else np.concatenate([np.zeros(3), local])
            jacobians[0] = jp.reshape(1, -1)
            jacobians[1] = -factor * unit.reshape(1, -1)
            if bias:
                jacobians[2] = np.ones((1, 1))
            if scale:
                jacobians[len(keys) - 1] = np.array([[dist]])
        return np.array([factor * dist + offset - z])

    return error


def _bearing_range(xy: np.ndarray, cov: np.ndarray) -> tuple[Any, float, Any]:
    """A relative position (x, y) with covariance as (bearing, range, noise): the covariance
    carried through the Jacobian of the polar coordinates."""
    x, y = float(xy[0]), float(xy[1])
    r = math.hypot(x, y)
    jac = np.array([[-y / r**2, x / r**2], [x / r, y / r]])
    polar = jac @ cov @ jac.T
    return gtsam.Rot2(math.atan2(y, x)), r, gtsam.noiseModel.Gaussian.Covariance(polar)


def used_relative_positions(log: PoseRangeLog, settings: PoseRangeSettings) -> int:
    """How many relative-position records the estimator uses."""
    if not settings.relative_positions or log.dimension != 2:
        return 0
    xy = log.relative_positions[["x", "y"]].to_numpy(dtype=float)
    return int(np.sum(np.hypot(xy[:, 0], xy[:, 1]) > 0)) if len(xy) else 0


def _pose(d: int, values: np.ndarray) -> Any:
    if d == 2:
        return gtsam.Pose2(float(values[0]), float(values[1]), float(values[2]))
    x, y, z, qx, qy, qz, qw = (float(v) for v in values)
    return gtsam.Pose3(gtsam.Rot3.Quaternion(qw, qx, qy, qz), gtsam.Point3(x, y, z))


def _translation(pose: Any) -> np.ndarray:
    return np.asarray(pose.translation(), dtype=float).reshape(-1)


#: PyFactorGraph's 3-D covariances are (translation, rotation); GTSAM's Pose3 tangent is
#: (rotation, translation).
_POSE3_ORDER = np.array([3, 4, 5, 0, 1, 2])


def _gaussian(cov: np.ndarray, d: int) -> Any:
    if d == 3 and cov.shape[0] == 6:
        cov = cov[np.ix_(_POSE3_ORDER, _POSE3_ORDER)]
    return gtsam.noiseModel.Gaussian.Covariance(np.ascontiguousarray(cov))


def _chains(log: PoseRangeLog) -> dict[str, np.ndarray]:
    """Row indices of each robot's poses, in increasing index t."""
    poses = log.poses
    out: dict[str, np.ndarray] = {}
    for robot in log.robots:
        rows = np.flatnonzero((poses["robot"] == robot).to_numpy())
        out[robot] = rows[np.argsort(poses["t"].to_numpy()[rows], kind="stable")]
    return out


def _steps(log: PoseRangeLog) -> dict[tuple[str, int], Any]:
    """The relative pose of each consecutive-index edge of one robot, by (robot, t)."""
    d = log.dimension
    odo = log.odometry
    cols = pose_columns(d, "d")
    values = odo[cols].to_numpy(dtype=float)
    out: dict[tuple[str, int], Any] = {}
    same = (odo["robot"] == odo["robot_to"]).to_numpy() & (
        odo["t_to"].to_numpy() == odo["t"].to_numpy() + 1
    )
    robots, ts = odo["robot"].to_numpy(), odo["t"].to_numpy()
    for k in np.flatnonzero(same):
        out.setdefault((str(robots[k]), int(ts[k])), _pose(d, values[k]))
    return out


def dead_reckoning(log: PoseRangeLog, starts: dict[str, Any] | None = None) -> list[Any]:
    """GTSAM poses of every vertex (rows of ``log.poses``) composed from each robot's first
    vertex (or ``starts[robot]``) along its consecutive odometry edges; a pose with no edge from
    the previous index starts again at its own vertex."""
    d = log.dimension
    values = log.poses[pose_columns(d)].to_numpy(dtype=float)
    ts = log.poses["t"].to_numpy()
    steps = _steps(log)
    out: list[Any] = [None] * len(log.poses)
    for robot, rows in _chains(log).items():
        prev: Any = None
        prev_t = -2
        for k, row in enumerate(rows):
            t = int(ts[row])
            step = steps.get((robot, prev_t)) if prev_t == t - 1 else None
            if k == 0 and starts is not None and robot in starts:
                pose = starts[robot]
            elif prev is not None and step is not None:
                pose = prev.compose(step)
            else:
                pose = _pose(d, values[row])
            out[row] = pose
            prev, prev_t = pose, t
    return out


def vertices_are_dead_reckoning(log: PoseRangeLog) -> bool:
    """Whether the pose vertices are the dead reckoning of the odometry (then they are no
    ground truth, only an initial guess)."""
    dr = np.array([_translation(p) for p in dead_reckoning(log)])
    return bool(np.max(np.abs(dr - log.positions()), initial=0.0) <= DEAD_RECKONING_TOLERANCE)


def _positions(poses: list[Any]) -> np.ndarray:
    return np.array([_translation(p) for p in poses], dtype=float)


# ---------------------------------------------------------------------------------------------
# The start of a robot from its ranges to the beacons


def _beacon_ranges(log: PoseRangeLog, robot: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pose rows, beacon rows, ranges and sigmas (m, 2)) of the robot's ranges to beacons."""
    r = log.ranges
    row_of = {
        (str(a), int(t)): i
        for i, (a, t) in enumerate(zip(log.poses["robot"], log.poses["t"], strict=True))
    }
    beacon_row = {name: i for i, name in enumerate(log.beacon_names)}
    pose_rows, beacon_rows, zs = [], [], []
    for ta, a, b, tb, z, s in zip(
        r["t"], r["robot_a"], r["robot_b"], r["t_b"], r["range"], r["sigma"], strict=True
    ):
        if ta >= 0 and a == robot and tb < 0 and b in beacon_row:
            pose_rows.append(row_of[(a, int(ta))])
            beacon_rows.append(beacon_row[b])
            zs.append((z, s))
        elif tb >= 0 and b == robot and ta < 0 and a in beacon_row:
            pose_rows.append(row_of[(b, int(tb))])
            beacon_rows.append(beacon_row[a])
            zs.append((z, s))
    return (
        np.array(pose_rows, dtype=int),
        np.array(beacon_rows, dtype=int),
        np.array(zs).reshape(-1, 2),
    )


def _rotation(d: int, heading: float) -> np.ndarray:
    c, s = math.cos(heading), math.sin(heading)
    if d == 2:
        return np.array([[c, -s], [s, c]])
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def align_to_beacons(
    positions: np.ndarray, beacons: np.ndarray, ranges: np.ndarray, sigmas: np.ndarray, k: float
) -> tuple[float, np.ndarray, float]:
    """The rigid motion (heading about z, translation) that best fits dead-reckoned
    ``positions`` (m, d) to their measured ``ranges`` from ``beacons`` (m, d): a Huber fit
    (constant ``k`` in sigmas) from :data:`ALIGN_HEADINGS` headings, the translation started
    at the beacons' centroid. Returns (heading, translation, robust cost)."""
    from scipy.optimize import least_squares

    d = positions.shape[1]

    def residual(p: np.ndarray) -> np.ndarray:
        moved = positions @ _rotation(d, p[0]).T + p[1:]
        return (np.linalg.norm(moved - beacons, axis=1) - ranges) / sigmas

    centre = beacons.mean(axis=0)
    best: tuple[float, np.ndarray, float] | None = None
    for heading in np.linspace(-math.pi, math.pi, ALIGN_HEADINGS, endpoint=False):
        shift = centre - positions.mean(axis=0) @ _rotation(d, heading).T
        fit = least_squares(
            residual, np.concatenate([[heading], shift]), loss="huber", f_scale=k, max_nfev=200
        )
        if best is None or fit.cost < best[2]:
            best = (float(fit.x[0]), np.asarray(fit.x[1:], dtype=float), float(fit.cost))
    assert best is not None
    return best


def _aligned_start(log: PoseRangeLog, robot: str, rows: np.ndarray, dr: list[Any], k: float) -> Any:
    pose_rows, beacon_rows, zs = _beacon_ranges(log, robot)
    local = dr[rows[0]].inverse()
    rel = [local.compose(dr[r]) for r in pose_rows]
    positions = _positions(rel)
    heading, shift, _ = align_to_beacons(
        positions, log.beacon_positions()[beacon_rows], zs[:, 0], zs[:, 1], k
    )
    d = log.dimension
    if d == 2:
        return gtsam.Pose2(float(shift[0]), float(shift[1]), heading)
    return gtsam.Pose3(gtsam.Rot3.Yaw(heading), gtsam.Point3(*shift))


def _choose_starts(
    log: PoseRangeLog, settings: PoseRangeSettings, chains: dict[str, np.ndarray]
) -> dict[str, str]:
    prior_robots = set(log.pose_priors["robot"].tolist())
    auto_ranges = settings.start == "auto" and vertices_are_dead_reckoning(log)
    out: dict[str, str] = {}
    for robot in chains:
        if robot in prior_robots:
            out[robot] = "prior"
            continue
        beacons = len(set(_beacon_ranges(log, robot)[1].tolist()))
        enough = beacons >= log.dimension + 1
        if settings.start == "ranges" and not enough:
            raise InputError(
                "start",
                f"robot {robot} ranges to {beacons} beacon(s): too few for a start from "
                f"ranges (needs {log.dimension + 1}); use start file",
            )
        use_ranges = settings.start == "ranges" or (auto_ranges and enough)
        out[robot] = "ranges" if use_ranges else "file"
    return out


# ---------------------------------------------------------------------------------------------
# The graph


@dataclass
class _Problem:
    graph: gtsam.NonlinearFactorGraph
    factor_poses: list[list[int]]  # pose rows each factor of ``graph`` involves
    values: gtsam.Values
    start_priors: dict[str, Any]  # robot -> its start prior factor (isam2: the weak one)
    final: Any = None  # the solver's final gtsam.Values


def _range_factor(
    d: int, ka: int, kb: int, a_pose: bool, b_pose: bool, z: float, noise: Any
) -> Any:
    if a_pose and b_pose:
        return (gtsam.RangeFactorPose2 if d == 2 else gtsam.RangeFactorPose3)(ka, kb, z, noise)
    if a_pose or b_pose:
        pk, bk = (ka, kb) if a_pose else (kb, ka)
        return (gtsam.RangeFactor2D if d == 2 else gtsam.RangeFactor3D)(pk, bk, z, noise)
    return (gtsam.RangeFactor2 if d == 2 else gtsam.RangeFactor3)(ka, kb, z, noise)


def _build(
    log: PoseRangeLog,
    settings: PoseRangeSettings,
    init: list[Any],
    starts: dict[str, str],
    chains: dict[str, np.ndarray],
    weak: bool,
) -> _Problem:
    d = log.dimension
    graph = gtsam.NonlinearFactorGraph()
    factor_poses: list[list[int]] = []
    poses = log.poses
    row_of = {
        (str(a), int(t)): i for i, (a, t) in enumerate(zip(poses["robot"], poses["t"], strict=True))
    }

    def add(factor: Any, rows: list[int]) -> None:
        graph.add(factor)
        factor_poses.append(rows)

    values = gtsam.Values()
    for row, pose in enumerate(init):
        key = pose_key(str(poses["robot"].iat[row]), int(poses["t"].iat[row]))
        (values.insert(key, pose))
    beacon_xyz = log.beacon_positions()
    for name, xyz in zip(log.beacon_names, beacon_xyz, strict=True):
        values.insert(beacon_key(name), gtsam.Point2(*xyz) if d == 2 else gtsam.Point3(*xyz))
    with_prior = set(log.beacon_priors["robot"].tolist())
    tight = gtsam.noiseModel.Isotropic.Sigma(d, ANCHOR_SIGMA)
    point_prior = gtsam.PriorFactorPoint2 if d == 2 else gtsam.PriorFactorPoint3
    for name, xyz in zip(log.beacon_names, beacon_xyz, strict=True):
        if name not in with_prior:
            add(point_prior(beacon_key(name), xyz, tight), [])
    bp = log.beacon_priors
    if len(bp):
        covs = covariance_matrices(bp, d, pose=False)
        xyz = bp[["x", "y", "z"][:d]].to_numpy(dtype=float)
        for name, p, c in zip(bp["robot"], xyz, covs, strict=True):
            add(point_prior(beacon_key(str(name)), p, _gaussian(c, d)), [])
    pose_prior = gtsam.PriorFactorPose2 if d == 2 else gtsam.PriorFactorPose3
    pp = log.pose_priors
    if len(pp):
        covs = covariance_matrices(pp, d)
        vals = pp[pose_columns(d)].to_numpy(dtype=float)
        for robot, t, v, c in zip(pp["robot"], pp["t"], vals, covs, strict=True):
            key = pose_key(str(robot), int(t))
            add(pose_prior(key, _pose(d, v), _gaussian(c, d)), [row_of[(str(robot), int(t))]])
    start_priors: dict[str, Any] = {}
    s_m, s_r = WEAK_START_SIGMAS if weak else settings.start_sigmas
    sig = [s_m, s_m, s_r] if d == 2 else [s_r, s_r, s_r, s_m, s_m, s_m]
    start_noise = gtsam.noiseModel.Diagonal.Sigmas(np.array(sig))
    file_noise = gtsam.noiseModel.Diagonal.Sigmas(
        np.array(
            [settings.start_sigmas[0]] * 2 + [settings.start_sigmas[1]]
            if d == 2
            else [settings.start_sigmas[1]] * 3 + [settings.start_sigmas[0]] * 3
        )
    )
    vertex_values = poses[pose_columns(d)].to_numpy(dtype=float)
    for robot, rows in chains.items():
        first = int(rows[0])
        key = pose_key(robot, int(poses["t"].iat[first]))
        if starts[robot] == "file":
            factor = pose_prior(key, _pose(d, vertex_values[first]), file_noise)
        elif starts[robot] == "ranges" and weak:
            factor = pose_prior(key, init[first], start_noise)
        else:
            continue
        add(factor, [first])
        start_priors[robot] = factor
    odo = log.odometry
    if len(odo):
        covs = covariance_matrices(odo, d)
        vals = odo[pose_columns(d, "d")].to_numpy(dtype=float)
        between = gtsam.BetweenFactorPose2 if d == 2 else gtsam.BetweenFactorPose3
        for a, ta, b, tb, v, c in zip(
            odo["robot"], odo["t"], odo["robot_to"], odo["t_to"], vals, covs, strict=True
        ):
            ra, rb = row_of[(str(a), int(ta))], row_of[(str(b), int(tb))]
            add(
                between(
                    pose_key(str(a), int(ta)),
                    pose_key(str(b), int(tb)),
                    _pose(d, v),
                    _gaussian(c * settings.odometry_scale**2, d),
                ),
                [ra, rb],
            )
    rel = log.relative_positions
    if settings.relative_positions and d == 2 and len(rel):
        covs = covariance_matrices(rel, d, pose=False)
        xy = rel[["x", "y"]].to_numpy(dtype=float)
        for robot, t, beacon, m, c in zip(
            rel["robot"], rel["t"], rel["beacon"], xy, covs, strict=True
        ):
            if np.hypot(m[0], m[1]) == 0:
                continue
            bearing, dist, noise = _bearing_range(m, c)
            key = pose_key(str(robot), int(t))
            seen = gtsam.BearingRangeFactor2D(key, beacon_key(str(beacon)), bearing, dist, noise)
            add(seen, [row_of[(str(robot), int(t))]])
    model = settings.range_model()
    if settings.beacon_bias:
        bias_noise = gtsam.noiseModel.Isotropic.Sigma(1, settings.bias_prior_sigma)
        for name in log.beacon_names:
            values.insert(bias_key(name), np.zeros(1))
            add(gtsam.PriorFactorVector(bias_key(name), np.zeros(1), bias_noise), [])
    if settings.range_scale:
        values.insert(SCALE_KEY, np.zeros(1))
        scale_noise = gtsam.noiseModel.Isotropic.Sigma(1, settings.scale_prior_sigma)
        add(gtsam.PriorFactorVector(SCALE_KEY, np.zeros(1), scale_noise), [])
    r = log.ranges
    for ta, a, b, tb, z, s in zip(
        r["t"], r["robot_a"], r["robot_b"], r["t_b"], r["range"], r["sigma"], strict=True
    ):
        a_pose, b_pose = int(ta) >= 0, int(tb) >= 0
        ka = pose_key(str(a), int(ta)) if a_pose else beacon_key(str(a))
        kb = pose_key(str(b), int(tb)) if b_pose else beacon_key(str(b))
        ends: list[int] = [row_of[(str(a), int(ta))]] if a_pose else []
        if b_pose:
            ends.append(row_of[(str(b), int(tb))])
        noise = gtsam_range_noise(model, float(s))
        if (settings.beacon_bias or settings.range_scale) and a_pose != b_pose:
            pk, name = (ka, str(b)) if a_pose else (kb, str(a))
            keys = [pk, beacon_key(name)]
            keys += [bias_key(name)] if settings.beacon_bias else []
            keys += [SCALE_KEY] if settings.range_scale else []
            err = _biased_range_error(float(z), d, settings.beacon_bias, settings.range_scale)
            add(gtsam.CustomFactor(noise, keys, err), ends)
            continue
        add(_range_factor(d, ka, kb, a_pose, b_pose, float(z), noise), ends)
    return _Problem(graph, factor_poses, values, start_priors)


# ---------------------------------------------------------------------------------------------
# Solving


def range_residuals(log: PoseRangeLog, positions: np.ndarray) -> np.ndarray:
    """Measured minus estimated range of every range of ``log`` at pose ``positions`` (N, d)."""
    r = log.ranges
    row_of = {
        (str(a), int(t)): i
        for i, (a, t) in enumerate(zip(log.poses["robot"], log.poses["t"], strict=True))
    }
    beacon_row = {name: i for i, name in enumerate(log.beacon_names)}
    beacons = log.beacon_positions()

    def at(name: str, t: int) -> np.ndarray:
        return beacons[beacon_row[name]] if t < 0 else positions[row_of[(name, t)]]

    out = np.empty(len(r))
    for k, (ta, a, b, tb, z) in enumerate(
        zip(r["t"], r["robot_a"], r["robot_b"], r["t_b"], r["range"], strict=True)
    ):
        out[k] = float(z) - float(np.linalg.norm(at(str(a), int(ta)) - at(str(b), int(tb))))
    return out


def _world_position_cov(d: int, pose: Any, cov: np.ndarray) -> np.ndarray:
    rot = np.asarray(pose.rotation().matrix(), dtype=float)
    block = cov[:2, :2] if d == 2 else cov[3:, 3:]
    return rot @ block @ rot.T


def _heading(d: int, pose: Any) -> float:
    return float(pose.theta()) if d == 2 else math.nan


def _failure(exc: RuntimeError) -> str:
    return (
        LocalizationStatus.UNLOCALIZABLE.value
        if _INDETERMINANT in str(exc)
        else LocalizationStatus.FAILED.value
    )


def _keys(log: PoseRangeLog) -> list[int]:
    return [
        pose_key(str(a), int(t)) for a, t in zip(log.poses["robot"], log.poses["t"], strict=True)
    ]


def _at(values: gtsam.Values, d: int, key: int) -> Any:
    return values.atPose2(key) if d == 2 else values.atPose3(key)


def _solve_batch(
    log: PoseRangeLog, problem: _Problem, settings: PoseRangeSettings
) -> tuple[list[Any] | None, np.ndarray, list[str], int, float, list[str]]:
    d = log.dimension
    n = len(log.poses)
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(settings.max_iterations)
    keys = _keys(log)
    covs = np.full((n, d, d), np.nan)
    notes: list[str] = []
    try:
        optimizer = gtsam.LevenbergMarquardtOptimizer(problem.graph, problem.values, params)
        result = optimizer.optimize()
        iterations = int(optimizer.iterations())
        error = float(problem.graph.error(result))
        problem.final = result
    except RuntimeError as exc:
        return None, covs, [_failure(exc)] * n, 0, math.nan, [str(exc).splitlines()[0]]
    poses = [_at(result, d, k) for k in keys]
    status = (
        LocalizationStatus.MAX_ITERATIONS.value
        if iterations >= settings.max_iterations
        else LocalizationStatus.CONVERGED.value
    )
    if settings.marginals:
        covs, notes = _marginal_covariances(log, problem, poses)
    return poses, covs, [status] * n, iterations, error, notes


def _marginal_covariances(
    log: PoseRangeLog, problem: _Problem, poses: list[Any]
) -> tuple[np.ndarray, list[str]]:
    """(N, d, d) world-frame position covariances at ``problem.final`` (NaN and a note when
    GTSAM has none)."""
    d = log.dimension
    covs = np.full((len(poses), d, d), np.nan)
    try:
        marginals = gtsam.Marginals(problem.graph, problem.final)
        for i, (k, pose) in enumerate(zip(_keys(log), poses, strict=True)):
            covs[i] = _world_position_cov(d, pose, marginals.marginalCovariance(k))
    except RuntimeError as exc:
        return covs, [f"no marginal covariances: {str(exc).splitlines()[0]}"]
    return covs, []


def _isam_order(log: PoseRangeLog) -> np.ndarray:
    robots = {r: i for i, r in enumerate(log.robots)}
    rank = log.poses["robot"].map(robots).to_numpy()
    return np.lexsort((rank, log.poses["t"].to_numpy(), log.poses["time"].to_numpy()))


def _solve_isam2(
    log: PoseRangeLog,
    problem: _Problem,
    settings: PoseRangeSettings,
    progress: Callable[[int], None] | None,
) -> tuple[list[Any] | None, np.ndarray, list[str], int, float, list[str]]:
    d = log.dimension
    n = len(log.poses)
    keys = _keys(log)
    order = _isam_order(log)
    position = np.empty(n, dtype=int)
    position[order] = np.arange(n)
    ready: list[list[int]] = [[] for _ in range(n)]
    for f, rows in enumerate(problem.factor_poses):
        ready[int(max((position[r] for r in rows), default=0))].append(f)
    steps = _steps(log)
    params = gtsam.ISAM2Params()
    params.setRelinearizeThreshold(ISAM2_RELINEARIZE_THRESHOLD)
    params.relinearizeSkip = 1
    isam = gtsam.ISAM2(params)
    poses: list[Any] = [None] * n
    covs = np.full((n, d, d), np.nan)
    status = [LocalizationStatus.CONVERGED.value] * n
    robots, ts = log.poses["robot"].to_numpy(), log.poses["t"].to_numpy()
    added: set[int] = set()
    beacon_values = gtsam.Values()
    for name in log.beacon_names:
        k = beacon_key(name)
        beacon_values.insert(
            k, problem.values.atPoint2(k) if d == 2 else problem.values.atPoint3(k)
        )
        if settings.beacon_bias:
            beacon_values.insert(bias_key(name), np.zeros(1))
    if settings.range_scale:
        beacon_values.insert(SCALE_KEY, np.zeros(1))
    latest: dict[str, tuple[int, Any]] = {}
    for step, row in enumerate(order):
        graph = gtsam.NonlinearFactorGraph()
        for f in ready[step]:
            graph.add(problem.graph.at(f))
        values = beacon_values if step == 0 else gtsam.Values()
        robot, t = str(robots[row]), int(ts[row])
        guess = _at(problem.values, d, keys[row])
        prev = latest.get(robot)
        if prev is not None and prev[0] == t - 1 and (robot, t - 1) in steps:
            guess = prev[1].compose(steps[(robot, t - 1)])
        values.insert(keys[row], guess)
        added.add(keys[row])
        try:
            isam.update(graph, values)
            isam.update()
            pose = (
                isam.calculateEstimatePose2(keys[row])
                if d == 2
                else isam.calculateEstimatePose3(keys[row])
            )
            poses[row] = pose
            if settings.marginals:
                covs[row] = _world_position_cov(d, pose, isam.marginalCovariance(keys[row]))
        except RuntimeError as exc:
            failed = [_failure(exc)] * n
            return None, covs, failed, step, math.nan, [str(exc).splitlines()[0]]
        latest[robot] = (t, pose)
        if progress is not None:
            progress(1)
    problem.final = isam.calculateEstimate()
    error = float(problem.graph.error(problem.final))
    return poses, covs, status, n, error, []


def ranges_have_outliers(
    residuals: np.ndarray, sigmas: np.ndarray, alpha: float = OUTLIER_TEST_ALPHA
) -> tuple[bool, float]:
    """(any outlier, bound): whether some ``|residual| / sigma`` exceeds the two-sided
    Bonferroni bound ``z = Phi^-1(1 - alpha / (2 m))`` of m Gaussian residuals, the largest that
    m inliers reach with probability ``1 - alpha`` (Baarda's data snooping with the range's own
    sigma for the residual's). Without outliers least squares is the maximum-likelihood
    estimate and a robust kernel could only move it off; NaN residuals are not counted."""
    from scipy.stats import norm

    ok = np.isfinite(residuals)
    m = int(ok.sum())
    if m == 0:
        return False, math.inf
    bound = float(norm.isf(alpha / (2 * m)))
    return bool(np.any(np.abs(residuals[ok]) / sigmas[ok] > bound)), bound


def _least_squares_without_outliers(
    log: PoseRangeLog,
    settings: PoseRangeSettings,
    init: list[Any],
    starts: dict[str, str],
    chains: dict[str, np.ndarray],
) -> tuple[tuple[_Problem, tuple[Any, ...]] | None, int]:
    """((problem, :func:`_solve_batch` result) of the least-squares solve, its iterations) when
    its range residuals hold no outlier (:func:`ranges_have_outliers`); (None, iterations)
    when they do or the solve fails."""
    plain = replace(settings, robust="none", marginals=False)
    problem = _build(log, plain, init, starts, chains, weak=False)
    out = _solve_batch(log, problem, plain)
    poses, iterations = out[0], int(out[3])
    if poses is None or problem.final is None:
        return None, iterations
    residuals = _calibrated(log, settings, problem.final, range_residuals(log, _positions(poses)))[
        0
    ]
    outliers, bound = ranges_have_outliers(residuals, log.range_sigmas())
    if outliers:
        return None, iterations
    covs, notes = out[1], list(out[5])
    if settings.marginals:
        covs, more = _marginal_covariances(log, problem, poses)
        notes += more
    notes.append(
        f"no range residual of the least-squares solve beyond {bound:.2f} sigma (no outlier "
        f"at level {OUTLIER_TEST_ALPHA:g}): the least-squares estimate, without the "
        f"{settings.robust} kernel"
    )
    return (problem, (poses, covs, out[2], iterations, out[4], notes)), iterations


def smooth_pose_ranges(
    log: PoseRangeLog,
    settings: PoseRangeSettings | None = None,
    *,
    progress: Callable[[int], None] | None = None,
) -> PoseRangeEstimate:
    """Estimate every pose of ``log`` (see the module docstring). ``progress(k)`` is called
    as ISAM2 adds poses. GTSAM failures are statuses; bad settings raise ``InputError``."""
    s = PoseRangeSettings() if settings is None else settings
    if not isinstance(s, PoseRangeSettings):
        raise InputError("settings", "expected PoseRangeSettings")
    d = log.dimension
    chains = _chains(log)
    starts = _choose_starts(log, s, chains)
    dr = dead_reckoning(log)
    begin: dict[str, Any] = {}
    k = RangeModel(robust="huber").kernel_k or 1.345
    if s.init == "aligned":
        for robot, rows in chains.items():
            if starts[robot] == "ranges":
                begin[robot] = _aligned_start(log, robot, rows, dr, k)
    init = dead_reckoning(log, begin)
    solved = None
    tested = 0
    if s.method == "batch" and s.robust != "none" and s.outlier_test:
        solved, tested = _least_squares_without_outliers(log, s, init, starts, chains)
    if solved is not None:
        problem, (poses, covs, status, iterations, error, notes) = solved
    else:
        problem = _build(log, s, init, starts, chains, weak=s.method == "isam2")
        if s.method == "batch":
            poses, covs, status, iterations, error, notes = _solve_batch(log, problem, s)
        else:
            poses, covs, status, iterations, error, notes = _solve_isam2(log, problem, s, progress)
        iterations += tested
    n = len(log.poses)
    if poses is None:
        positions = np.full((n, d), np.nan)
        headings = np.full(n, np.nan)
        residuals = np.full(len(log.ranges), np.nan)
    else:
        positions = _positions(poses)
        headings = np.array([_heading(d, p) for p in poses])
        residuals = range_residuals(log, positions)
    biases: dict[str, float] = {}
    scale = math.nan
    if problem.final is not None:
        residuals, biases, scale = _calibrated(log, s, problem.final, residuals)
    return PoseRangeEstimate(
        positions=positions,
        headings=headings,
        covariances=covs,
        status=np.array(status, dtype=object),
        dead_reckoning=_positions(dr),
        initial=_positions(init),
        range_residuals=residuals,
        starts=starts,
        iterations=iterations,
        final_error=error,
        settings=s,
        notes=notes,
        beacon_biases=biases,
        range_scale=scale,
    )


def _calibrated(
    log: PoseRangeLog, settings: PoseRangeSettings, values: Any, residuals: np.ndarray
) -> tuple[np.ndarray, dict[str, float], float]:
    """(residuals less the estimated range offsets and scale, the offsets by beacon, the
    scale ``1 + s`` (NaN when not estimated)): ``z - (1 + s) |t - b| - bias`` of a beacon
    range, from ``residuals = z - |t - b|``."""
    dist = log.ranges["range"].to_numpy(dtype=float) - residuals
    biases: dict[str, float] = {}
    if settings.beacon_bias:
        biases = {b: float(values.atVector(bias_key(b))[0]) for b in log.beacon_names}
        residuals = residuals - _range_biases(log, biases)
    scale = math.nan
    if settings.range_scale:
        s = float(values.atVector(SCALE_KEY)[0])
        scale = 1.0 + s
        to_beacon = (log.ranges["t"].to_numpy() < 0) != (log.ranges["t_b"].to_numpy() < 0)
        residuals = residuals - np.where(to_beacon, s * dist, 0.0)
    return residuals, biases, scale


def _range_biases(log: PoseRangeLog, biases: dict[str, float]) -> np.ndarray:
    """The estimated bias of each range (that of its beacon end; 0 between robots)."""
    r = log.ranges
    out = np.zeros(len(r))
    for k, (ta, a, b, tb) in enumerate(
        zip(r["t"], r["robot_a"], r["robot_b"], r["t_b"], strict=True)
    ):
        if (int(ta) < 0) != (int(tb) < 0):
            out[k] = biases[str(a) if int(ta) < 0 else str(b)]
    return out
