"""Team trajectory smoothing: every timestep of a team in one GTSAM factor graph.

The snapshot estimator (:class:`~lcgp_gtsam.estimation.localizer.Localizer`) solves each
timestep on its own. A robot that also measures its own motion (odometry) ties its positions at
consecutive timesteps together, so the whole trajectory of the team is one estimation problem:

* a ``Point2``/``Point3`` variable per robot and timestep, key ``gtsam.symbol('x', t * n + i)``
  (:func:`trajectory_key`; keys grow with (t, i), so GTSAM's key order is time-major, robot
  order);
* one ``RangeFactor2/3`` per measured range of timestep t between the variables of t (noise
  from :func:`~lcgp_gtsam.estimation.range_noise.gtsam_range_noise`: a robust kernel and a known
  bias come from the :class:`~lcgp_gtsam.model.noise.RangeModel`); with estimated biases
  (``estimate_bias`` per_anchor or per_robot) one bias unknown per biased robot for the whole
  trajectory, key ``gtsam.symbol('b', i)``, with a zero-mean prior of ``bias_prior_sigma``, and
  a range with a biased end is a ``gtsam.CustomFactor`` of error ``|p_i - p_j| + b_i + b_j - z``
  (the Localizer's model; a bias prior does not change which positions are determined);
* a tight ``PriorFactorPoint2/3`` (sigma ``ANCHOR_SIGMA``, as the Localizer) on every anchor at
  every timestep, at its known position of that timestep;
* one ``BetweenFactorPoint2/3`` per robot and step t -> t+1 with odometry: the world-frame
  displacement ``x[t+1] - x[t]`` with an isotropic sigma per axis.

``method="batch"`` solves the whole graph with Levenberg-Marquardt (the package's
:class:`LMSettings`): the smoothed estimate, each timestep using every measurement before and
after it. ``method="isam2"`` feeds the factors of one timestep at a time to ``gtsam.ISAM2``, as
a robot would run it online: one update with the new factors of t, then empty updates (at most
``ISAM2_MAX_RELINEARIZATIONS``) while a variable's step exceeds the relinearization threshold,
so that the filtered estimate has converged; the estimate reported at t is the filtered one,
read right after the updates of t (later measurements do not change it).

Determinacy. A range-only network may be indeterminate (its information matrix singular), and
GTSAM then raises instead of solving. Which variables are determined is decided before solving
by :func:`first_determined`, on the linearization at given positions (the initial guess by
default; the Monte Carlo evaluation passes the true positions, as the snapshot evaluation uses
the true FIM). The null space of a sum of PSD terms is the intersection of their null spaces,
so odometry (whatever its sigma) forces equal null-space displacements along a robot's chain of
odometry links: the exact null space lives on *segments* (maximal odometry-linked runs of one
robot), and it is found from the small matrix of the range rows over segment displacements,
one connected component at a time, by the package's one singularity rule
(``lambda <= 1e-12 * max(1, lambda_max)``, :mod:`lcgp_gtsam.model.measures`). Without odometry
a segment is one timestep and the test is exactly the snapshot's; with odometry a robot out of
range at t is still determined when its chain is anchored elsewhere.

A variable that is not determined gets a weak prior (sigma ``WEAK_PRIOR_SIGMA``) at its
initial position, which makes the graph solvable without moving the determined variables
(their estimate is unique; the prior changes it by a relative amount of order
(range sigma / WEAK_PRIOR_SIGMA)^2). Its estimate is reported as NaN, and its timestep as
``unlocalizable``. ISAM2 adds the weak prior when the variable enters and removes it (ISAM2's
``removeFactorIndices``) at the update after which the variable is determined.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gtsam
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.graph import COINCIDENT_TOLERANCE, check_anchors, norm_last
from lcgp_gtsam.estimation.localizer import (
    _INDETERMINANT,
    ANCHOR_SIGMA,
    LMSettings,
    LocalizationStatus,
)
from lcgp_gtsam.estimation.range_noise import gtsam_range_noise, range_bias_error
from lcgp_gtsam.model.measures import SINGULAR_RTOL
from lcgp_gtsam.model.noise import RangeModel

__all__ = [
    "HEADING_PRIOR_SIGMA",
    "METHODS",
    "ODOMETRY_KINDS",
    "WEAK_PRIOR_SIGMA",
    "TrajectoryEstimate",
    "first_determined",
    "initial_headings",
    "separate_coincident",
    "smooth_trajectory",
    "trajectory_key",
]

METHODS: tuple[str, ...] = ("batch", "isam2")
#: How far (m) :func:`separate_coincident` moves a guessed position off a robot it meets.
SEPARATION = 1.0e-3
#: The turn (rad) between the directions in which consecutive robots are moved apart.
GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))
#: Sigma (m) of the prior that keeps an undetermined variable at its initial position. Not
#: weaker: ISAM2's elimination reports a system whose information spans too many orders of
#: magnitude (from the anchor priors' 1 / ANCHOR_SIGMA^2 down to this prior's) as indeterminate.
WEAK_PRIOR_SIGMA = 10.0
#: A segment is determined when no unit null vector moves it by more than this.
_NULL_COMPONENT_TOL = 1.0e-6
#: ISAM2 relinearizes a variable whose linear update exceeds this (metres).
ISAM2_RELINEARIZE_THRESHOLD = 0.01
#: Extra ISAM2 updates per timestep at most, to converge after the update of t.
ISAM2_MAX_RELINEARIZATIONS = 10
#: Sigma (rad) of the prior on the heading at the first pose of a robot's unicycle odometry
#: chain: it fixes the heading of a robot whose motion never determines it (one that waits),
#: and is too weak to pull a heading that the ranges along its motion do determine.
HEADING_PRIOR_SIGMA = math.pi
#: Default heading sigma (rad per step) of unicycle odometry.
ODOMETRY_HEADING_SIGMA = 0.05
ODOMETRY_KINDS: tuple[str, ...] = ("world", "unicycle")
_SYMBOL = "x"
_BIAS_SYMBOL = "b"

Step = tuple[np.ndarray, np.ndarray, np.ndarray]


def bias_key(i: int) -> int:
    """GTSAM key of the estimated range bias of robot ``i``: ``gtsam.symbol('b', i)``."""
    return int(gtsam.symbol(_BIAS_SYMBOL, int(i)))


def trajectory_key(t: int, i: int, n: int) -> int:
    """GTSAM key of robot ``i`` (of ``n``) at timestep ``t``: ``gtsam.symbol('x', t*n + i)``."""
    return int(gtsam.symbol(_SYMBOL, int(t) * int(n) + int(i)))


@dataclass
class TrajectoryEstimate:
    """Outcome of :func:`smooth_trajectory`.

    ``estimates`` (T, n, d): anchors at their known positions, NaN for a robot that is not
    determined (or every non-anchor when the solve failed). ``status`` (T,) int8
    :attr:`LocalizationStatus.code` per timestep: ``unlocalizable`` when a non-anchor of the
    timestep is not determined, ``failed`` when GTSAM failed, else ``converged`` or
    ``max_iterations`` (batch LM used every allowed iteration). ``covariances`` (T, n, d, d)
    marginal covariances when asked for (NaN for anchors and undetermined robots), else None.
    ``iterations``: LM iterations (batch) or ISAM2 updates (isam2). ``final_error``: the
    nonlinear error of the graph (ranges, anchor priors, odometry; no weak priors) at the
    estimate, NaN when it failed. ``determined`` (T, n): which robots were determined (the
    smoothing graph for batch, the graph up to t for isam2; anchors True).
    """

    estimates: np.ndarray
    status: np.ndarray
    covariances: np.ndarray | None
    iterations: int
    final_error: float
    determined: np.ndarray | None = None
    #: isam2: the ISAM2 updates run at each timestep (T,); None for batch.
    updates: np.ndarray | None = None
    #: With estimated biases: (n,) each robot's total range bias (known + estimated; NaN for
    #: robots without one; for isam2 the estimate after the last update); else None.
    biases: np.ndarray | None = None

    @property
    def statuses(self) -> np.ndarray:
        """The status texts per timestep (object array of str)."""
        return LocalizationStatus.decode(self.status)


# ---------------------------------------------------------------------------------------------
# Input checks


def _check_steps(
    steps: Sequence[Step], T: int, n: int
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    if len(steps) != T:
        raise InputError("steps", f"expected {T} timesteps (one per row of init), got {len(steps)}")
    out = []
    for t, step in enumerate(steps):
        try:
            pairs, ranges, sigmas = step
        except (TypeError, ValueError):
            raise InputError("steps", f"timestep {t}: expected (pairs, ranges, sigmas)") from None
        p = np.asarray(pairs)
        if p.size == 0:
            p = np.zeros((0, 2), dtype=np.int64)
        if p.ndim != 2 or p.shape[1] != 2 or not np.issubdtype(p.dtype, np.integer):
            raise InputError("steps", f"timestep {t}: pairs must be a (k, 2) integer array")
        if p.size and (p.min() < 0 or p.max() >= n):
            raise InputError("steps", f"timestep {t}: robot indices must be in [0, {n})")
        if np.any(p[:, 0] == p[:, 1]):
            raise InputError("steps", f"timestep {t}: a robot cannot measure a range to itself")
        k = p.shape[0]
        z = np.asarray(ranges, dtype=float).reshape(-1)
        if z.shape != (k,) or not np.all(np.isfinite(z)):
            raise InputError("steps", f"timestep {t}: expected {k} finite ranges")
        s = np.asarray(sigmas, dtype=float)
        s = np.full(k, float(s)) if s.ndim == 0 else s.reshape(-1)
        if s.shape != (k,) or not np.all(np.isfinite(s) & (s > 0)):
            raise InputError("steps", f"timestep {t}: expected {k} positive finite sigmas")
        out.append((p.astype(np.int64), z, s))
    return out


def _check_odometry(
    odometry: np.ndarray | None,
    odometry_sigma: float | np.ndarray,
    anchors: np.ndarray,
    T: int,
    d: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(T-1, n, d) displacements, (T-1, n) has-odometry mask (no anchors), (T-1, n) sigmas."""
    n = anchors.shape[0]
    steps = max(T - 1, 0)
    if odometry is None:
        return np.zeros((steps, n, d)), np.zeros((steps, n), dtype=bool), np.ones((steps, n))
    odo = np.asarray(odometry, dtype=float)
    if odo.shape != (steps, n, d):
        raise InputError("odometry", f"expected shape ({steps}, {n}, {d}), got {odo.shape}")
    finite = np.isfinite(odo)
    if np.any(finite.any(axis=-1) & ~finite.all(axis=-1)):
        raise InputError("odometry", "a displacement is partly NaN (a row is all NaN or finite)")
    if np.any(np.isinf(odo)):
        raise InputError("odometry", "contains infinite values")
    has = finite.all(axis=-1) & ~anchors[None, :]
    sig = np.asarray(odometry_sigma, dtype=float)
    if sig.ndim == 0:
        sig = np.full((steps, n), float(sig))
    if sig.shape != (steps, n):
        raise InputError("odometry_sigma", f"expected a number or shape ({steps}, {n})")
    if not np.all(np.isfinite(sig[has]) & (sig[has] > 0)):
        raise InputError("odometry_sigma", "must be positive finite numbers")
    return np.where(has[..., None], odo, 0.0), has, sig


def _check_positions(arr: object, name: str, shape: tuple[int, ...]) -> np.ndarray:
    a = np.asarray(arr, dtype=float)
    if a.shape != shape:
        raise InputError(name, f"expected shape {shape}, got {a.shape}")
    return a


# ---------------------------------------------------------------------------------------------
# Determinacy


def _segments(anchors: np.ndarray, has_odometry: np.ndarray, T: int) -> tuple[np.ndarray, int]:
    """(T, n) segment id of every non-anchor variable (-1 for anchors) and their count.

    A segment is a maximal run of one robot's timesteps linked by odometry; ids are given in
    time-major order, so the segments that exist up to timestep t are ids < count(t).
    """
    n = anchors.shape[0]
    seg = np.full((T, n), -1, dtype=np.int64)
    na = np.flatnonzero(~anchors)
    count = 0
    for t in range(T):
        if t == 0:
            new = na
        else:
            linked = has_odometry[t - 1, na]
            seg[t, na[linked]] = seg[t - 1, na[linked]]
            new = na[~linked]
        seg[t, new] = np.arange(count, count + new.shape[0])
        count += new.shape[0]
    return seg, count


def first_determined(
    anchors: np.ndarray,
    positions: np.ndarray,
    steps: Sequence[Step],
    has_odometry: np.ndarray | None = None,
    *,
    causal: bool = True,
) -> np.ndarray:
    """(T, n) int: the first timestep u >= t after which robot i at t is determined.

    Determined means: the graph of timesteps 0..u (ranges of ``steps``, linearized at
    ``positions`` (T, n, d) and weighted 1 / sigma^2, anchors known, odometry links where
    ``has_odometry`` (T-1, n) is True) fixes the variable's every coordinate. T means never;
    anchors are determined at once (u = t). ``causal=False`` only looks at the whole graph
    (u is then t or T), which is all the batch smoother needs.

    See the module docstring for the segment reduction; each affected connected component of
    segments gets one dense ``eigh`` per timestep.
    """
    pos = np.asarray(positions, dtype=float)
    T, n, d = pos.shape
    anc = check_anchors(anchors, n)
    has = np.zeros((max(T - 1, 0), n), bool) if has_odometry is None else np.asarray(has_odometry)
    checked = _check_steps(steps, T, n)
    seg, n_seg = _segments(anc, has & ~anc[None, :], T)
    first = np.full((T, n), T, dtype=np.int64)
    first[:, anc] = np.arange(T)[:, None]
    if n_seg == 0:
        return first
    seg_robot = np.zeros(n_seg, dtype=np.int64)
    seg_start = np.zeros(n_seg, dtype=np.int64)
    seg_end = np.zeros(n_seg, dtype=np.int64)
    for t in range(T - 1, -1, -1):
        ids = seg[t][seg[t] >= 0]
        seg_robot[ids] = np.flatnonzero(seg[t] >= 0)
        seg_start[ids] = t
    for t in range(T):
        ids = seg[t][seg[t] >= 0]
        seg_end[ids] = t
    n_active = np.searchsorted(seg_start, np.arange(T), side="right")

    # range rows over segments: sqrt(w) u at the first end's segment, -sqrt(w) u at the other's
    row_t, si, sj, a = [], [], [], []
    for t, (p, _, s) in enumerate(checked):
        if not p.shape[0]:
            continue
        diff = pos[t, p[:, 0]] - pos[t, p[:, 1]]
        length = norm_last(diff)
        if np.any(length < COINCIDENT_TOLERANCE):
            i, j = p[int(np.argmax(length < COINCIDENT_TOLERANCE))]
            raise InputError(
                "positions",
                f"robots {int(i)} and {int(j)} coincide at timestep {t}; "
                "a range between them has no defined direction",
            )
        keep = ~(anc[p[:, 0]] & anc[p[:, 1]])
        row_t.append(np.full(int(keep.sum()), t))
        si.append(seg[t, p[keep, 0]])
        sj.append(seg[t, p[keep, 1]])
        a.append(diff[keep] / (length[keep] * s[keep])[:, None])
    if row_t:
        rt, ri, rj, ra = (np.concatenate(x) for x in (row_t, si, sj, a))
    else:
        rt, ri, rj, ra = (np.zeros(0, np.int64),) * 3 + (np.zeros((0, d)),)
    row_end = np.searchsorted(rt, np.arange(T), side="right")

    ends = range(T) if causal else [T - 1]
    for u in ends:
        k, m = int(row_end[u]), int(n_active[u])
        both = (ri[:k] >= 0) & (rj[:k] >= 0)
        adj = coo_matrix(
            (np.ones(int(both.sum())), (ri[:k][both], rj[:k][both])), shape=(m, m)
        ).tocsr()
        _, label = connected_components(adj, directed=False)
        row_label = label[np.where(ri[:k] >= 0, ri[:k], rj[:k])]
        alive = np.arange(m)[(seg_end[:m] >= u)] if causal else np.arange(m)
        known = first[seg_start[alive], seg_robot[alive]] < T  # determined at an earlier u
        if causal:  # the variable at u of a determined segment is determined on arrival
            first[u, seg_robot[alive[known]]] = u
        pending = alive[~known].tolist()
        for comp in np.unique(label[pending]).tolist() if pending else []:
            members = np.flatnonzero(label == comp)
            ok = _component_determined(members, row_label == comp, ri[:k], rj[:k], ra[:k], d)
            for s in members[ok].tolist():
                robot, lo, hi = seg_robot[s], seg_start[s], min(seg_end[s], u)
                rows = np.arange(lo, hi + 1)
                undecided = rows[first[rows, robot] == T]
                first[undecided, robot] = np.maximum(undecided, u)
    if not causal:  # every determined variable is determined by the whole graph
        first[(first < T) & ~anc[None, :]] = np.nonzero((first < T) & ~anc[None, :])[0]
    return first


def _component_determined(
    members: np.ndarray,
    row_mask: np.ndarray,
    ri: np.ndarray,
    rj: np.ndarray,
    ra: np.ndarray,
    d: int,
) -> np.ndarray:
    """Which segments of one component are determined by its range rows (bool per member)."""
    local = {int(s): q for q, s in enumerate(members.tolist())}
    rows = np.flatnonzero(row_mask)
    size = members.shape[0] * d
    jac = np.zeros((rows.shape[0], size))
    for end, sign in ((ri, 1.0), (rj, -1.0)):
        seg_of = end[rows]
        there = seg_of >= 0
        cols = np.array([local[int(s)] for s in seg_of[there].tolist()], dtype=np.int64) * d
        r = np.flatnonzero(there)
        for c in range(d):
            jac[r, cols + c] += sign * ra[rows[there], c]
    info = jac.T @ jac
    lam, vec = np.linalg.eigh(info)
    null = vec[:, lam <= SINGULAR_RTOL * max(1.0, float(lam[-1]) if lam.size else 0.0)]
    if null.shape[1] == 0:
        return np.ones(members.shape[0], dtype=bool)
    reach = np.sqrt((null.reshape(members.shape[0], d, -1) ** 2).sum(axis=(1, 2)))
    return np.asarray(reach <= _NULL_COMPONENT_TOL)


# ---------------------------------------------------------------------------------------------
# The smoother


class _GraphBuilder:
    """Makes the factors of one timestep (ranges, anchor priors, odometry into t)."""

    def __init__(
        self,
        n: int,
        d: int,
        anchors: np.ndarray,
        anchor_positions: np.ndarray,
        steps: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
        odometry: np.ndarray,
        has_odometry: np.ndarray,
        odometry_sigma: np.ndarray,
        range_model: RangeModel | None,
    ) -> None:
        self.n, self.d = n, d
        self.anchors = anchors
        self.anchor_idx = np.flatnonzero(anchors)
        self.anchor_positions = anchor_positions
        self.steps = steps
        self.odometry = odometry
        self.has_odometry = has_odometry
        self.odometry_sigma = odometry_sigma
        self.range_model = range_model
        self.known_bias = 0.0 if range_model is None else float(range_model.bias)
        self._init_biases(range_model, steps)
        self.range_factor: Any = gtsam.RangeFactor2 if d == 2 else gtsam.RangeFactor3
        self.prior = gtsam.PriorFactorPoint2 if d == 2 else gtsam.PriorFactorPoint3
        self.between = gtsam.BetweenFactorPoint2 if d == 2 else gtsam.BetweenFactorPoint3
        iso = gtsam.noiseModel.Isotropic.Sigma
        self.anchor_noise: Any = iso(d, ANCHOR_SIGMA)
        self.weak_noise: Any = iso(d, WEAK_PRIOR_SIGMA)
        self._range_noise: dict[float, Any] = {}
        self._odo_noise: dict[float, Any] = {}

    def key(self, t: int, i: int) -> int:
        return trajectory_key(t, i, self.n)

    def _init_biases(
        self,
        range_model: RangeModel | None,
        steps: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    ) -> None:
        """Estimated biases: which robots have one and the timestep each first appears at."""
        how = "none" if range_model is None else range_model.estimate_bias
        n = self.n
        has = self.anchors.copy() if how == "per_anchor" else np.full(n, how == "per_robot")
        first = np.full(n, len(steps), dtype=np.int64)
        for t in range(len(steps) - 1, -1, -1):
            first[np.unique(steps[t][0])] = t
        #: (n,) whether robot i has an estimated bias (used by at least one of its ranges).
        self.biased = has & (first < len(steps))
        self.bias_start = {
            t: [int(i) for i in np.flatnonzero(self.biased & (first == t))]
            for t in np.unique(first[self.biased]).tolist()
        }
        sigma = 1.0 if range_model is None else float(range_model.bias_prior_sigma)
        self.bias_prior_noise = gtsam.noiseModel.Isotropic.Sigma(1, sigma)
        self._point = "atPoint2" if self.d == 2 else "atPoint3"

    def read_biases(self, values: gtsam.Values | None) -> np.ndarray | None:
        """(n,) total range bias per robot (known + estimated; NaN without an estimated one),
        or None without bias estimation; all NaN when ``values`` is None (a failed solve)."""
        if self.range_model is None or self.range_model.estimate_bias == "none":
            return None
        out = np.full(self.n, np.nan)
        if values is None:
            return out
        for i in np.flatnonzero(self.biased).tolist():
            out[i] = float(values.atVector(bias_key(i))[0]) + self.known_bias
        return out

    def range_noise(self, sigma: float) -> Any:
        model = self._range_noise.get(sigma)
        if model is None:
            model = self._range_noise[sigma] = gtsam_range_noise(self.range_model, sigma)
        return model

    def odometry_noise(self, sigma: float) -> Any:
        model = self._odo_noise.get(sigma)
        if model is None:
            model = self._odo_noise[sigma] = gtsam.noiseModel.Isotropic.Sigma(self.d, sigma)
        return model

    def add_timestep(self, graph: gtsam.NonlinearFactorGraph, t: int) -> None:
        pairs, ranges, sigmas = self.steps[t]
        z = ranges - self.known_bias if self.known_bias else ranges
        biased = self.biased
        for (i, j), zz, s in zip(pairs.tolist(), z.tolist(), sigmas.tolist(), strict=True):
            ki, kj, noise = self.key(t, i), self.key(t, j), self.range_noise(s)
            if biased[i] or biased[j]:
                bkeys = [bias_key(v) for v in (i, j) if biased[v]]
                error = range_bias_error(zz, self._point, len(bkeys))
                graph.add(gtsam.CustomFactor(noise, [ki, kj, *bkeys], error))
            else:
                graph.add(self.range_factor(ki, kj, zz, noise))
        for i in self.bias_start.get(t, []):
            graph.add(gtsam.PriorFactorVector(bias_key(i), np.zeros(1), self.bias_prior_noise))
        for q, i in enumerate(self.anchor_idx.tolist()):
            point = np.ascontiguousarray(self.anchor_positions[t, q])
            graph.add(self.prior(self.key(t, i), point, self.anchor_noise))
        if t > 0:
            for i in np.flatnonzero(self.has_odometry[t - 1]).tolist():
                graph.add(
                    self.between(
                        self.key(t - 1, i),
                        self.key(t, i),
                        np.ascontiguousarray(self.odometry[t - 1, i]),
                        self.odometry_noise(float(self.odometry_sigma[t - 1, i])),
                    )
                )

    def weak_prior(self, t: int, i: int, point: np.ndarray) -> Any:
        return self.prior(self.key(t, i), np.ascontiguousarray(point), self.weak_noise)

    def initial(self, t: int, i: int, point: np.ndarray) -> Any:
        """The initial value of variable (t, i) at ``point``."""
        return np.ascontiguousarray(point)

    def read_points(self, values: gtsam.Values, keys: list[int]) -> np.ndarray:
        """(len(keys), d) positions of the variables ``keys`` in ``values``."""
        return _read_points(values, keys, self.d)

    def isam_point(self, isam: gtsam.ISAM2, key: int) -> np.ndarray:
        """The current ISAM2 estimate of the position of variable ``key``."""
        at = isam.calculateEstimatePoint2 if self.d == 2 else isam.calculateEstimatePoint3
        return np.asarray(at(key), dtype=float)

    def position_covariance(self, cov: np.ndarray, heading: float) -> np.ndarray:
        """The (d, d) world-frame position block of a variable's marginal covariance."""
        return cov

    def heading(self, values: gtsam.Values, key: int) -> float:
        """The heading of variable ``key`` in ``values`` (0 for a point)."""
        return 0.0

    def isam_heading(self, isam: gtsam.ISAM2, key: int) -> float:
        """The current ISAM2 heading of variable ``key`` (0 for a point)."""
        return 0.0


class _PoseGraphBuilder(_GraphBuilder):
    """The unicycle variant: a ``Pose2`` per (robot, t), ``BetweenFactorPose2`` odometry
    ``Pose2(distance, 0, heading_change)`` (sigmas: distance and lateral ``odometry_sigma``, a
    unicycle's sideways slip within a discrete step being of the order of its distance error,
    heading ``heading_sigma``), ``RangeFactorPose2`` ranges between the poses' translations,
    ``PriorFactorPose2`` on the anchors (position sigma ``ANCHOR_SIGMA``, heading
    ``HEADING_PRIOR_SIGMA``; the anchors' odometry is ignored, as with world-frame odometry),
    and a heading-only prior (a ``gtsam.CustomFactor``, sigma ``HEADING_PRIOR_SIGMA``, at the
    initial heading) at the first pose of every odometry chain of a robot."""

    def __init__(
        self,
        n: int,
        anchors: np.ndarray,
        anchor_positions: np.ndarray,
        steps: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
        odometry: np.ndarray,
        has_odometry: np.ndarray,
        odometry_sigma: np.ndarray,
        heading_sigma: float,
        range_model: RangeModel | None,
        headings: np.ndarray,
    ) -> None:
        super().__init__(
            n,
            2,
            anchors,
            anchor_positions,
            steps,
            odometry,
            has_odometry,
            odometry_sigma,
            range_model,
        )
        self.headings = headings
        self.heading_sigma = heading_sigma
        self.range_factor = gtsam.RangeFactorPose2
        diag = gtsam.noiseModel.Diagonal.Sigmas
        self.anchor_noise = diag(np.array([ANCHOR_SIGMA, ANCHOR_SIGMA, HEADING_PRIOR_SIGMA]))
        self.weak_noise = diag(np.array([WEAK_PRIOR_SIGMA, WEAK_PRIOR_SIGMA, HEADING_PRIOR_SIGMA]))
        self.heading_noise = gtsam.noiseModel.Isotropic.Sigma(1, HEADING_PRIOR_SIGMA)

    def odometry_noise(self, sigma: float) -> Any:
        model = self._odo_noise.get(sigma)
        if model is None:
            sigmas = np.array([sigma, sigma, self.heading_sigma])
            model = self._odo_noise[sigma] = gtsam.noiseModel.Diagonal.Sigmas(sigmas)
        return model

    def pose(self, t: int, i: int, point: np.ndarray) -> gtsam.Pose2:
        return gtsam.Pose2(float(point[0]), float(point[1]), float(self.headings[t, i]))

    def add_timestep(self, graph: gtsam.NonlinearFactorGraph, t: int) -> None:
        pairs, ranges, sigmas = self.steps[t]
        z = ranges - self.known_bias if self.known_bias else ranges
        for (i, j), zz, s in zip(pairs.tolist(), z.tolist(), sigmas.tolist(), strict=True):
            noise = self.range_noise(s)
            graph.add(self.range_factor(self.key(t, i), self.key(t, j), zz, noise))
        for q, i in enumerate(self.anchor_idx.tolist()):
            pose = self.pose(t, i, self.anchor_positions[t, q])
            graph.add(gtsam.PriorFactorPose2(self.key(t, i), pose, self.anchor_noise))
        linked = self.has_odometry[t - 1] if t > 0 else np.zeros(self.n, dtype=bool)
        for i in np.flatnonzero(~self.anchors & ~linked).tolist():
            error = _heading_prior_error(float(self.headings[t, i]))
            graph.add(gtsam.CustomFactor(self.heading_noise, [self.key(t, i)], error))
        for i in np.flatnonzero(linked).tolist():
            distance, turn = (float(v) for v in self.odometry[t - 1, i])
            graph.add(
                gtsam.BetweenFactorPose2(
                    self.key(t - 1, i),
                    self.key(t, i),
                    gtsam.Pose2(distance, 0.0, turn),
                    self.odometry_noise(float(self.odometry_sigma[t - 1, i])),
                )
            )

    def weak_prior(self, t: int, i: int, point: np.ndarray) -> Any:
        return gtsam.PriorFactorPose2(self.key(t, i), self.pose(t, i, point), self.weak_noise)

    def initial(self, t: int, i: int, point: np.ndarray) -> Any:
        return self.pose(t, i, point)

    def read_points(self, values: gtsam.Values, keys: list[int]) -> np.ndarray:
        return np.array([values.atPose2(k).translation() for k in keys], dtype=float).reshape(-1, 2)

    def isam_point(self, isam: gtsam.ISAM2, key: int) -> np.ndarray:
        return np.asarray(isam.calculateEstimatePose2(key).translation(), dtype=float)

    def heading(self, values: gtsam.Values, key: int) -> float:
        return float(values.atPose2(key).theta())

    def isam_heading(self, isam: gtsam.ISAM2, key: int) -> float:
        return float(isam.calculateEstimatePose2(key).theta())

    def position_covariance(self, cov: np.ndarray, heading: float) -> np.ndarray:
        """A Pose2 covariance is in the body frame (x, y, theta): rotate its translation block
        to the world frame (to first order a body step v moves the position by R v)."""
        c, s = math.cos(heading), math.sin(heading)
        rot = np.array([[c, -s], [s, c]])
        return rot @ np.asarray(cov)[:2, :2] @ rot.T


def initial_headings(init: np.ndarray, moved: float = COINCIDENT_TOLERANCE) -> np.ndarray:
    """(T, n) headings of a (T, n, 2) trajectory: the direction of the step t -> t+1 where the
    robot moves (more than ``moved``), else the previous heading (a robot that waits keeps its
    heading); before its first move a robot has its first move's heading, 0 if it never moves.
    """
    x = np.asarray(init, dtype=float)
    T, n = x.shape[0], x.shape[1]
    out = np.full((T, n), np.nan)
    if T > 1:
        step = np.diff(x, axis=0)
        moves = np.linalg.norm(step, axis=-1) > moved
        out[:-1] = np.where(moves, np.arctan2(step[..., 1], step[..., 0]), np.nan)
    for i in range(n):
        col = out[:, i]
        seen = np.flatnonzero(np.isfinite(col))
        if not seen.size:
            col[:] = 0.0
            continue
        col[: seen[0]] = col[seen[0]]
        for t in range(seen[0] + 1, T):
            if not np.isfinite(col[t]):
                col[t] = col[t - 1]
    return out


def separate_coincident(
    positions: np.ndarray, anchors: np.ndarray, steps: Sequence[Step]
) -> np.ndarray:
    """``positions`` (T, n, d) with every non-anchor that coincides with a robot it ranges to
    moved by :data:`SEPARATION` m in a direction of its own (a golden-angle turn per robot
    index), so that a guess where two robots meet still has a direction for every range.

    An initial guess is no data: where it puts two robots on one point says nothing about
    what the ranges determine, and the rank of the linearization at a generic point near it
    does. Anchors (known positions) are never moved; anchors that coincide stay an error of
    :func:`first_determined`."""
    pos = np.array(positions, dtype=float)
    T, n, d = pos.shape
    turn = np.arange(n) * GOLDEN_ANGLE
    offset = np.zeros((n, d))
    offset[:, 0], offset[:, 1] = np.cos(turn), np.sin(turn)
    if d == 3:
        offset[:, 2] = np.cos(turn * 0.5)
        offset /= np.linalg.norm(offset, axis=1, keepdims=True)
    for t, (p, _, _) in enumerate(steps[:T]):
        if not p.shape[0]:
            continue
        close = norm_last(pos[t, p[:, 0]] - pos[t, p[:, 1]]) < COINCIDENT_TOLERANCE
        if not close.any():
            continue
        moved = np.unique(p[close].ravel())
        moved = moved[~anchors[moved]]
        pos[t, moved] += SEPARATION * offset[moved]
    return pos


def smooth_trajectory(
    anchors: np.ndarray,
    anchor_positions: np.ndarray,
    steps: Sequence[Step],
    init: np.ndarray,
    *,
    odometry: np.ndarray | None = None,
    odometry_sigma: float | np.ndarray = 0.1,
    range_model: RangeModel | None = None,
    method: str = "batch",
    lm: LMSettings | None = None,
    marginals: bool = False,
    determinacy_at: np.ndarray | None = None,
    determined_from: np.ndarray | None = None,
    odometry_kind: str = "world",
    odometry_heading_sigma: float = ODOMETRY_HEADING_SIGMA,
) -> TrajectoryEstimate:
    """MAP estimate of a team's whole trajectory from ranges, anchor positions and odometry.

    ``anchors`` (n,) bool; ``anchor_positions`` (T, a, d) the anchors' known positions per
    timestep (index order); ``steps[t] = (pairs (k, 2) int, ranges (k,), sigmas (k,))`` the
    ranges measured at t (several per pair allowed); ``init`` (T, n, d) the initial guess
    (anchor rows ignored). ``odometry`` (T-1, n, d): each robot's world-frame displacement
    from t to t+1 (a NaN row: none; anchors' rows are ignored), with ``odometry_sigma`` the
    standard deviation per axis (a number or (T-1, n)). ``range_model``: robust kernel, known
    bias and estimated biases of the ranges (None: plain Gaussian).

    ``method``: "batch" (one LM on the whole graph) or "isam2" (ISAM2, the new factors of one
    timestep per update; the estimate at t is the filtered one, as a robot running it online
    would have it). ``marginals``: marginal covariances (``gtsam.Marginals`` for batch,
    ``ISAM2.marginalCovariance`` right after the update of t for isam2).

    ``determinacy_at`` (T, n, d): where determinacy is judged (default ``init``);
    ``determined_from``: the (T, n) result of :func:`first_determined` for these inputs
    (``causal=True`` for isam2), given by a caller that solves the same structure many times
    (``determinacy_at`` is then unused).

    ``odometry_kind="unicycle"`` (2-D only): ``odometry`` (T-1, n, 2) holds each robot's
    ``(distance, heading_change)`` per step (drive ``distance`` along the heading, then turn);
    the states are then ``Pose2`` (see :class:`_PoseGraphBuilder`), ``odometry_sigma`` is the
    distance (and lateral) sigma and ``odometry_heading_sigma`` the turn's (rad per step);
    the initial heading of a chain's first pose comes from ``init`` (:func:`initial_headings`),
    the later ones add up the chain's heading changes; estimated biases are not
    supported with it. Determinacy is judged as for world-frame odometry on the same links
    (the heading prior fixes the rotation a chain could otherwise have). Never raises for a
    GTSAM failure (the status says what happened); bad input raises ``InputError``.
    """
    if method not in METHODS:
        raise InputError("method", f"unknown method {method!r} (use {' or '.join(METHODS)})")
    if odometry_kind not in ODOMETRY_KINDS:
        raise InputError("odometry_kind", f"unknown kind {odometry_kind!r} (use world or unicycle)")
    if np.ndim(anchors) != 1:
        raise InputError("anchors", f"expected a 1-D bool array, got shape {np.shape(anchors)}")
    anc = check_anchors(anchors, len(anchors))
    n = anc.shape[0]
    x0 = np.asarray(init, dtype=float)
    if x0.ndim != 3 or x0.shape[1] != n or x0.shape[2] not in (2, 3):
        raise InputError("init", f"expected a (T, {n}, d) array with d 2 or 3, got {x0.shape}")
    T, _, d = x0.shape
    if T == 0:
        raise InputError("init", "needs at least one timestep")
    a = int(anc.sum())
    apos = _check_positions(anchor_positions, "anchor_positions", (T, a, d))
    if not np.all(np.isfinite(apos)):
        raise InputError("anchor_positions", "contains NaN or infinite coordinates")
    x0 = x0.copy()
    x0[:, anc] = apos
    if not np.all(np.isfinite(x0)):
        raise InputError("init", "contains NaN or infinite coordinates")
    checked = _check_steps(steps, T, n)
    odo, has, odo_sig = _check_odometry(odometry, odometry_sigma, anc, T, d)
    if range_model is not None and not isinstance(range_model, RangeModel):
        raise InputError("range_model", "expected a RangeModel or None")
    if lm is None:
        lm = LMSettings()
    if not isinstance(lm, LMSettings):
        raise InputError("lm", "expected LMSettings")
    if determined_from is not None:
        first = np.asarray(determined_from)
        if first.shape != (T, n) or not np.issubdtype(first.dtype, np.integer):
            raise InputError("determined_from", f"expected a ({T}, {n}) integer array")
    else:
        at = x0 if determinacy_at is None else determinacy_at
        at = _check_positions(at, "determinacy_at", x0.shape).copy()
        at[:, anc] = apos
        if not np.all(np.isfinite(at)):
            raise InputError("determinacy_at", "contains NaN or infinite coordinates")
        if determinacy_at is None:
            at = separate_coincident(at, anc, checked)
        first = first_determined(anc, at, checked, has, causal=method == "isam2")
    builder: _GraphBuilder
    if odometry_kind == "unicycle":
        builder = _unicycle_builder(
            anc, apos, checked, x0, odo, has, odo_sig, odometry_heading_sigma, range_model
        )
    else:
        builder = _GraphBuilder(n, d, anc, apos, checked, odo, has, odo_sig, range_model)
    if method == "batch":
        return _solve_batch(builder, x0, first, lm, marginals)
    return _solve_isam2(builder, x0, first, marginals)


def _unicycle_builder(
    anc: np.ndarray,
    apos: np.ndarray,
    checked: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    x0: np.ndarray,
    odo: np.ndarray,
    has: np.ndarray,
    odo_sig: np.ndarray,
    heading_sigma: float,
    range_model: RangeModel | None,
) -> _PoseGraphBuilder:
    if x0.shape[2] != 2:
        raise InputError("odometry_kind", "unicycle odometry needs a 2-D scenario")
    if not (isinstance(heading_sigma, int | float) and math.isfinite(heading_sigma)):
        raise InputError(
            "odometry_heading_sigma", f"must be a positive number, got {heading_sigma!r}"
        )
    if heading_sigma <= 0:
        raise InputError("odometry_heading_sigma", f"must be positive, got {heading_sigma!r}")
    if range_model is not None and range_model.estimate_bias != "none":
        raise InputError("estimate_bias", "bias estimation is not supported with unicycle odometry")
    headings = initial_headings(x0)
    for t in range(1, x0.shape[0]):  # along a chain: dead-reckoned from its first heading
        link = has[t - 1]
        headings[t, link] = headings[t - 1, link] + odo[t - 1, link, 1]
    return _PoseGraphBuilder(
        anc.shape[0],
        anc,
        apos,
        checked,
        odo,
        has,
        odo_sig,
        float(heading_sigma),
        range_model,
        headings,
    )


def _read_points(values: gtsam.Values, keys: list[int], d: int) -> np.ndarray:
    at = values.atPoint2 if d == 2 else values.atPoint3
    return np.array([at(k) for k in keys], dtype=float).reshape(-1, d)


def _failure_status(exc: RuntimeError) -> LocalizationStatus:
    if _INDETERMINANT in str(exc):
        return LocalizationStatus.UNLOCALIZABLE
    return LocalizationStatus.FAILED


def _solve_batch(
    b: _GraphBuilder, x0: np.ndarray, first: np.ndarray, lm: LMSettings, marginals: bool
) -> TrajectoryEstimate:
    T, n, d = x0.shape
    anc = b.anchors
    determined = first < T
    graph = gtsam.NonlinearFactorGraph()
    for t in range(T):
        b.add_timestep(graph, t)
    solvable = gtsam.NonlinearFactorGraph(graph)
    for t, i in zip(*np.nonzero(~determined), strict=True):
        solvable.add(b.weak_prior(int(t), int(i), x0[t, i]))
    values = gtsam.Values()
    keys = [b.key(t, i) for t in range(T) for i in range(n)]
    for t in range(T):
        for i in range(n):
            values.insert(b.key(t, i), b.initial(t, i, x0[t, i]))
    for i in np.flatnonzero(b.biased).tolist():
        values.insert(bias_key(i), np.zeros(1))
    params = lm.params()
    est = np.full((T, n, d), np.nan)
    est[:, anc] = x0[:, anc]
    status = np.full(T, LocalizationStatus.FAILED.code, dtype=np.int8)
    try:
        optimizer = gtsam.LevenbergMarquardtOptimizer(solvable, values, params)
        result = optimizer.optimize()
    except RuntimeError as exc:
        status[:] = _failure_status(exc).code
        return TrajectoryEstimate(est, status, None, 0, float("nan"), determined)
    iterations = int(optimizer.iterations())
    points = b.read_points(result, keys).reshape(T, n, d)
    final_error = float(graph.error(result))
    if not (np.all(np.isfinite(points)) and math.isfinite(final_error)):
        return TrajectoryEstimate(est, status, None, iterations, float("nan"), determined)
    est = np.where(determined[..., None], points, np.nan)
    est[:, anc] = x0[:, anc]
    ok = (
        LocalizationStatus.MAX_ITERATIONS
        if iterations >= lm.max_iterations
        else LocalizationStatus.CONVERGED
    )
    status[:] = np.where(determined.all(axis=1), ok.code, LocalizationStatus.UNLOCALIZABLE.code)
    cov = None
    if marginals:
        cov = np.full((T, n, d, d), np.nan)
        try:
            marg = gtsam.Marginals(solvable, result)
            for t, i in zip(*np.nonzero(determined & ~anc[None, :]), strict=True):
                key = b.key(int(t), int(i))
                heading = b.heading(result, key)
                cov[t, i] = b.position_covariance(marg.marginalCovariance(key), heading)
        except RuntimeError:
            cov[:] = np.nan
    out = TrajectoryEstimate(est, status, cov, iterations, final_error, determined)
    out.biases = b.read_biases(result)
    return out


def _isam2() -> gtsam.ISAM2:
    params = gtsam.ISAM2Params()
    params.setRelinearizeThreshold(ISAM2_RELINEARIZE_THRESHOLD)
    params.relinearizeSkip = 1
    return gtsam.ISAM2(params)


def _relinearize(isam: gtsam.ISAM2) -> int:
    """Extra ISAM2 updates (no new factors) while a variable's linear step is still above the
    relinearization threshold, at most ``ISAM2_MAX_RELINEARIZATIONS``; returns how many."""
    extra = 0
    while extra < ISAM2_MAX_RELINEARIZATIONS:
        delta = isam.getDelta().vector()
        if not delta.size or float(np.max(np.abs(delta))) <= ISAM2_RELINEARIZE_THRESHOLD:
            break
        isam.update()
        extra += 1
    return extra


def _solve_isam2(
    b: _GraphBuilder, x0: np.ndarray, first: np.ndarray, marginals: bool
) -> TrajectoryEstimate:
    T, n, d = x0.shape
    anc = b.anchors
    na = np.flatnonzero(~anc)
    isam = _isam2()
    full = gtsam.NonlinearFactorGraph()
    weak: dict[tuple[int, int], int] = {}  # (t, i) -> ISAM2 factor index of its weak prior
    est = np.full((T, n, d), np.nan)
    est[:, anc] = x0[:, anc]
    status = np.full(T, LocalizationStatus.FAILED.code, dtype=np.int8)
    determined = first <= np.arange(T)[:, None]
    cov = np.full((T, n, d, d), np.nan) if marginals else None
    done = 0
    per_t = np.zeros(T, dtype=np.int64)
    for t in range(T):
        graph = gtsam.NonlinearFactorGraph()
        b.add_timestep(graph, t)
        for q in range(graph.size()):
            full.add(graph.at(q))
        new_weak = [int(i) for i in na.tolist() if first[t, i] > t]
        for i in new_weak:
            graph.add(b.weak_prior(t, i, x0[t, i]))
        values = gtsam.Values()
        for i in range(n):
            values.insert(b.key(t, i), b.initial(t, i, x0[t, i]))
        for i in b.bias_start.get(t, []):
            values.insert(bias_key(i), np.zeros(1))
        remove = [weak.pop(v) for v in [v for v in weak if first[v] <= t]]
        try:
            result = isam.update(graph, values, remove)
            per_t[t] = 1 + _relinearize(isam)
        except RuntimeError as exc:
            status[t:] = _failure_status(exc).code
            break
        done += 1
        indices = list(result.getNewFactorsIndices())
        for i, index in zip(new_weak, indices[len(indices) - len(new_weak) :], strict=True):
            weak[(t, i)] = int(index)
        points = np.array([b.isam_point(isam, b.key(t, i)) for i in na.tolist()], dtype=float)
        points = points.reshape(-1, d)
        if not np.all(np.isfinite(points)):
            status[t:] = LocalizationStatus.FAILED.code
            break
        ok = determined[t, na]
        est[t, na] = np.where(ok[:, None], points, np.nan)
        status[t] = (
            LocalizationStatus.CONVERGED.code if ok.all() else LocalizationStatus.UNLOCALIZABLE.code
        )
        if cov is not None:
            try:
                for i in na[ok].tolist():
                    key = b.key(t, i)
                    heading = b.isam_heading(isam, key)
                    cov[t, i] = b.position_covariance(isam.marginalCovariance(key), heading)
            except RuntimeError:
                cov[t] = np.nan
    final = isam.calculateEstimate()
    final_error = float(full.error(final)) if done == T else float("nan")
    updates = int(per_t.sum())
    out = TrajectoryEstimate(est, status, cov, updates, final_error, determined, per_t)
    out.biases = b.read_biases(final) if done == T else b.read_biases(None)
    return out


def _heading_prior_error(heading: float) -> Any:
    """Error function of a ``gtsam.CustomFactor`` on one Pose2: the heading's difference from
    ``heading`` (wrapped to [-pi, pi)); its Jacobian in the Pose2 tangent (x, y, theta)."""
    jac = np.array([[0.0, 0.0, 1.0]])

    def error(this: Any, values: gtsam.Values, jacobians: list[np.ndarray] | None) -> np.ndarray:
        theta = float(values.atPose2(this.keys()[0]).theta())
        if jacobians is not None:
            jacobians[0] = jac
        return np.array([(theta - heading + math.pi) % (2.0 * math.pi) - math.pi])

    return error
