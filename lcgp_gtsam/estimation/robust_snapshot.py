"""One timestep's estimate from its ranges, tried from several hypotheses and assessed honestly.

:func:`solve_snapshot` localizes the non-anchors of one timestep from its ranges alone. A
single Levenberg-Marquardt solve from one start can settle in the mirror image of a robot whose
neighbours are nearly collinear, and on a network with little redundancy one range outlier can
pull it there; so the estimate is solved from several hypotheses:

- the prediction (the caller's start, e.g. the previous timestep's estimate);
- multilateration from all the ranges and from the ranges less one (each range left out
  once; with ``method="gnc"`` and few ranges also each two), so that a start exists that no
  single (or pair of) outlier(s) has touched;
- the mirror image of every robot whose inlier neighbours are exactly d or nearly collinear
  (coplanar in 3-D), reflected in their line (plane), from the best estimate of the above;
- multi-robot flips (2-D): every non-anchor on one side of the line through two robots
  reflected in it (or each connected group of them), and each two mirror images together:
  the few that fit the ranges best a few Gauss-Newton steps from the reflected start.

Each hypothesis is solved by ``method``:

- ``"gnc"``: graduated non-convexity (``gtsam.GncLMOptimizer``, truncated least squares or
  Geman-McClure) over plain Gaussian range factors, the anchor (and bias) priors known inliers;
  a range whose whitened cost ``r^2 / 2`` exceeds the inlier threshold (GTSAM's
  ``0.5 chi2_1(INLIER_PROBABILITY)``) is an outlier. The inliers are then solved again by LM;
  the robust cost is ``sum_k min(r_k^2 / 2, threshold)`` over every range;
- ``"lm"``: Levenberg-Marquardt with the range model's own kernel (none, Huber, Cauchy, Tukey;
  a redescending kernel started from the Huber estimate), every range an inlier, the graph's
  error the cost.

The best hypothesis is the one of least cost among those whose inlier residuals pass the
chi-square test (``sum r_k^2 <= chi2_{dof}(CONSISTENCY_LEVEL)``, dof = inliers - unknowns);
when several are within the ambiguity gap ``chi2_d(AMBIGUITY_LEVEL)`` (in ``2 * cost``) of the
least cost, the one that keeps the most ranges, then the one nearest the prediction, is kept.
Each non-anchor gets a status:

- ``unlocalizable``: its coordinates touch the null space of the inlier information;
- ``inconsistent``: no hypothesis passes the chi-square test;
- ``ambiguous``: a passing hypothesis within the gap puts it outside the 99 % ellipse of its
  marginal covariance (the alternative position is reported, and the covariance grows by the
  spread of the alternatives, weighted by ``exp(-cost difference)``), or, when outliers are expected
  (``method="gnc"`` or a robust kernel), one of its inlier ranges is critical: without it the
  robot would be undetermined, so an outlier on it could not be detected; a robot that the
  ranges not touching ambiguous robots leave undetermined (or, when outliers are expected,
  one of those ranges is critical for) is ambiguous too;
- ``max_iterations`` / ``converged``: otherwise, by how the final LM solve ended.

Covariances are the marginals (``gtsam.Marginals``) of the inlier graph at the estimate, so a
range the robust estimator rejected no longer shrinks them; with a kernel that down-weights
ranges (Huber, ...) the weighted information is the one inverted. Where some robot is
undetermined, the others' covariances invert the information restricted to them. Each
robot's covariance is then widened to the spread of its profile posterior (the robot held at
points around its estimate, the others re-solved) where that is much wider: a range-only cost
whose valley bends is far wider than its linearization at the estimate.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace
from typing import Literal

import gtsam
import numpy as np
from scipy.stats import chi2

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.consistency import nees
from lcgp_gtsam.estimation.localizer import (
    LMSettings,
    LocalizationResult,
    LocalizationStatus,
    Localizer,
)
from lcgp_gtsam.estimation.range_information import (
    multilaterate,
    range_information,
    restricted_covariance,
    undetermined,
)
from lcgp_gtsam.model.noise import RangeModel

__all__ = [
    "AMBIGUITY_LEVEL",
    "CONSISTENCY_LEVEL",
    "GNC_LOSSES",
    "SNAPSHOT_METHODS",
    "SnapshotEstimate",
    "solve_snapshot",
]

SNAPSHOT_METHODS: tuple[str, ...] = ("lm", "gnc")
GNC_LOSSES: tuple[str, ...] = ("tls", "gm")
#: A range is a GNC inlier when its whitened cost is below 0.5 chi2_1 of this probability.
INLIER_PROBABILITY = 0.99
#: The chi-square test of the inlier residuals rejects an estimate beyond this quantile.
CONSISTENCY_LEVEL = 0.999
#: Hypotheses whose 2 * cost is within chi2_d of this quantile of the best are not told apart.
AMBIGUITY_LEVEL = 0.99
#: An alternative position counts as distinct when its Mahalanobis distance (the robot's
#: marginal covariance) is beyond chi2_d of this quantile.
DISTINCT_LEVEL = 0.99
#: Neighbours are nearly collinear (coplanar) when their smallest spread is below this
#: fraction of their largest.
COLLINEAR_RATIO = 0.15
#: Random restarts around the first round's best estimate, and their spread (a fraction of
#: the median measured range).
RESTARTS = 4
#: Multi-robot flips (the robots on one side of a line through two robots, reflected in it)
#: solved per timestep: those of least robust cost a few Gauss-Newton steps from the flip.
FLIP_STARTS = 6
#: Gauss-Newton steps from each flip before the flips are ranked.
FLIP_STEPS = 3
#: Starts along each robot's weakest axis, this many of its marginal sigmas out.
WEAK_AXIS_SIGMAS = (4.0, 8.0)
RESTART_SPREAD = 0.25
#: Gauss-Newton steps of the other robots when one is held off its estimate.
PROFILE_STEPS = 4
#: Radii (sigmas of the robot's covariance) at which its profile posterior is probed.
PROFILE_RADII = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 13.0)
#: A direction is probed no further than a profile rise of this.
PROFILE_CUTOFF = 12.0
#: A covariance is widened where the profile's second moment exceeds it by this factor.
PROFILE_EXCESS = 1.5
#: The profile is probed only for robots whose cost, moved this many sigmas out along each
#: axis of their covariance (the others following as the joint Gaussian says), rises by less
#: than ``PROFILE_GATE[0]`` or more than ``PROFILE_GATE[1]`` times the quadratic model's rise:
#: where the cost is quadratic out there, the linearization is the profile.
PROFILE_GATE_SIGMAS = 3.0
PROFILE_GATE = (0.8, 1.25)
#: GNC timesteps with at most this many ranges also start from the ranges less each two.
MAX_LEAVE_TWO_OUT = 16
#: GNC runs per round of starts at most (from the first start and the consensus estimates of
#: least robust cost).
MAX_GNC_BASINS = 6
#: Timesteps with more ranges start from multilateration with all of them only.
MAX_LEAVE_ONE_OUT = 64
#: Robust kernels whose influence falls back to zero: started from the Huber estimate.
REDESCENDING = ("cauchy", "tukey")


@dataclass
class SnapshotEstimate:
    """What :func:`solve_snapshot` found for one timestep.

    ``estimates`` (n, d): anchors at their known positions, NaN rows where not localized.
    ``covariances`` (n, d, d) marginals (NaN for anchors and unlocalized robots). ``status``
    (n,) :class:`LocalizationStatus` of each robot (anchors: ``converged``). ``alternatives``
    (n, d): the alternative position of ``ambiguous`` robots (NaN where none is known).
    ``inliers`` (k,) which ranges the estimate keeps. ``cost``: its robust cost;
    ``chi_square`` and ``dof``: the test statistic of the inlier residuals and its degrees of
    freedom; ``hypotheses``: how many starts were solved; ``biases`` as in
    :class:`LocalizationResult`.
    """

    estimates: np.ndarray
    covariances: np.ndarray
    status: np.ndarray
    alternatives: np.ndarray
    inliers: np.ndarray
    cost: float
    chi_square: float
    dof: int
    hypotheses: int
    iterations: int = 0
    biases: np.ndarray | None = None
    solve_status: LocalizationStatus = LocalizationStatus.CONVERGED

    @property
    def consistent(self) -> bool:
        """Whether the inlier residuals pass the chi-square test."""
        return _passes(self.chi_square, self.dof)


@dataclass
class _Hypothesis:
    result: LocalizationResult
    inliers: np.ndarray
    cost: float
    chi_square: float
    dof: int
    passes: bool = field(init=False)

    def __post_init__(self) -> None:
        self.passes = _passes(self.chi_square, self.dof)


def _passes(stat: float, dof: int) -> bool:
    if dof <= 0:  # no redundancy: nothing to test
        return True
    return bool(stat <= float(chi2.ppf(CONSISTENCY_LEVEL, dof)))


def _failure(exc: RuntimeError) -> LocalizationStatus:
    if "ndetermin" in str(exc):
        return LocalizationStatus.UNLOCALIZABLE
    return LocalizationStatus.FAILED


def _gnc_params(lm: LMSettings, loss: str, known: list[int]) -> gtsam.GncLMParams:
    params = gtsam.GncLMParams(lm.params())
    params.setLossType(gtsam.GncLossType.TLS if loss == "tls" else gtsam.GncLossType.GM)
    params.setKnownInliers(known)
    return params


class _Problem:
    """One timestep's data and the solves of its hypotheses."""

    def __init__(
        self,
        anchors: np.ndarray,
        anchor_positions: np.ndarray,
        pairs: np.ndarray,
        ranges: np.ndarray,
        sigmas: np.ndarray,
        model: RangeModel,
        method: str,
        loss: str,
        lm: LMSettings,
    ) -> None:
        self.anchors = anchors
        self.apos = anchor_positions
        self.pairs = pairs
        self.z = ranges
        self.sigmas = sigmas
        self.model = model
        self.method = method
        self.loss = loss
        self.lm = lm
        self.d = int(anchor_positions.shape[1]) if anchor_positions.size else 2
        self.k = int(pairs.shape[0])
        self.threshold = 0.5 * float(chi2.ppf(INLIER_PROBABILITY, 1))
        self.robust = method == "gnc" or model.robust != "none"
        if method == "gnc":
            plain = replace(model, robust="none", robust_k=None)
            self.full = Localizer(
                anchors, anchor_positions, pairs, sigmas, lm=lm, range_model=plain
            )
            self.plain = plain
            self.chain: list[Localizer] = []
        else:
            staged = (
                [replace(model, robust="huber", robust_k=None)]
                if model.robust in REDESCENDING
                else []
            )
            self.chain = [
                Localizer(anchors, anchor_positions, pairs, sigmas, lm=lm, range_model=m)
                for m in [*staged, model]
            ]
            self.full = self.chain[-1]
            self.plain = replace(model, robust="none", robust_k=None)
        #: The status of the last solve that produced no estimate.
        self.failure = LocalizationStatus.FAILED
        self._inlier_localizers: dict[bytes, Localizer] = {}

    def residuals(self, est: np.ndarray, biases: np.ndarray | None) -> np.ndarray:
        """(k,) whitened range residuals at ``est`` (known and estimated biases included)."""
        if self.k == 0:
            return np.zeros(0)
        p, q = self.pairs[:, 0], self.pairs[:, 1]
        pred = np.linalg.norm(est[p] - est[q], axis=1) + float(self.model.bias)
        if biases is not None:
            extra = np.nan_to_num(biases - float(self.model.bias), nan=0.0)
            pred = pred + extra[p] + extra[q]
        return np.asarray((self.z - pred) / self.sigmas)

    def inlier_localizer(self, inliers: np.ndarray) -> Localizer:
        key = np.packbits(inliers).tobytes()
        loc = self._inlier_localizers.get(key)
        if loc is None:
            loc = Localizer(
                self.anchors,
                self.apos,
                self.pairs[inliers],
                self.sigmas[inliers],
                lm=self.lm,
                range_model=self.plain,
            )
            self._inlier_localizers[key] = loc
        return loc

    def descend(self, start: np.ndarray) -> LocalizationResult | None:
        """Levenberg-Marquardt from ``start`` over every range: with ``lm`` the range model's
        kernel (a redescending one from the Huber estimate), with ``gnc`` plain least squares
        (the basin the graduated non-convexity then starts in)."""
        chain = self.chain or [self.full]
        res = chain[0].solve(self.z, start)
        for loc in chain[1:]:
            if res.localized:
                res = loc.solve(self.z, res.estimates)
        if not res.localized:
            self.failure = res.status
            return None
        return res

    def hypothesis(self, res: LocalizationResult, start: np.ndarray) -> _Hypothesis | None:
        """The hypothesis of a descent: as it is (``lm``) or GNC from its start (``gnc``)."""
        if self.method == "gnc":
            return self._solve_gnc(start)
        r = self.residuals(res.estimates, res.biases)
        inliers = np.ones(self.k, dtype=bool)
        return self._hypothesis(res, inliers, float(res.final_error), r)

    def consensus(self, start: np.ndarray) -> _Hypothesis | None:
        """The ranges that fit ``start`` (whitened cost below the threshold) solved by LM from
        it, the inliers of the result once more: a hypothesis no range rejected at the start
        can pull (the outliers a multilateration start left out stay out)."""
        inliers = 0.5 * self.residuals(start, None) ** 2 <= self.threshold
        res: LocalizationResult | None = None
        for _ in range(2):
            if not inliers.any():
                return None
            res = self.inlier_localizer(inliers).solve(self.z[inliers], start)
            if not res.localized:
                self.failure = res.status
                return None
            r = self.residuals(res.estimates, res.biases)
            again = 0.5 * r * r <= self.threshold
            if np.array_equal(again, inliers):
                break
            inliers, start = again, res.estimates
        assert res is not None
        r = self.residuals(res.estimates, res.biases)
        inliers = 0.5 * r * r <= self.threshold
        cost = float(np.minimum(0.5 * r * r, self.threshold).sum())
        return self._hypothesis(res, inliers, cost, r)

    def hypothesis_gnc(self, start: np.ndarray) -> _Hypothesis | None:
        """GNC from ``start`` (see the module docstring)."""
        return self._solve_gnc(start)

    def _solve_gnc(self, start: np.ndarray) -> _Hypothesis | None:
        graph = self.full.graph(self.z)
        values = self.full.start_values(start)
        known = list(range(self.k, int(graph.size())))
        try:
            gnc = gtsam.GncLMOptimizer(graph, values, _gnc_params(self.lm, self.loss, known))
            gnc.setInlierCostThresholds(self.threshold)
            out = gnc.optimize()
            weights = np.asarray(gnc.getWeights(), dtype=float).reshape(-1)[: self.k]
        except RuntimeError as exc:
            self.failure = _failure(exc)
            return None
        first = self.full.read(out)
        if not np.all(np.isfinite(first)):
            return None
        inliers = weights > 0.5
        res = self.inlier_localizer(inliers).solve(self.z[inliers], first)
        if not res.localized:
            self.failure = res.status
            return None
        r = self.residuals(res.estimates, res.biases)
        # the refined estimate may move a range across the threshold: its cost decides
        inliers = 0.5 * r * r <= self.threshold
        cost = float(np.minimum(0.5 * r * r, self.threshold).sum())
        return self._hypothesis(res, inliers, cost, r)

    def _hypothesis(
        self, res: LocalizationResult, inliers: np.ndarray, cost: float, r: np.ndarray
    ) -> _Hypothesis:
        m = int((~self.anchors).sum())
        nb = 0 if res.biases is None else int(np.isfinite(res.biases).sum())
        dof = int(inliers.sum()) - m * self.d - nb
        stat = float(np.sum(r[inliers] ** 2))
        return _Hypothesis(res, inliers, cost, stat, dof)


def _mirror_starts(prob: _Problem, hyp: _Hypothesis) -> list[np.ndarray]:
    """The estimate with one robot reflected in the line (plane) of its inlier neighbours, for
    each robot whose neighbours are exactly d or nearly collinear (coplanar)."""
    est = hyp.result.estimates
    out = []
    for i, moved in _mirror_moves(prob, hyp).items():
        start = est.copy()
        start[i] = moved
        out.append(start)
    return out


def _mirror_moves(prob: _Problem, hyp: _Hypothesis) -> dict[int, np.ndarray]:
    """Robot -> its estimate reflected in the line (plane) of its inlier neighbours, for each
    robot whose neighbours are exactly d or nearly collinear (coplanar)."""
    est = hyp.result.estimates
    d = est.shape[1]
    pairs = prob.pairs[hyp.inliers]
    out: dict[int, np.ndarray] = {}
    for i in np.flatnonzero(~prob.anchors).tolist():
        nb = np.unique(np.concatenate([pairs[pairs[:, 0] == i, 1], pairs[pairs[:, 1] == i, 0]]))
        if nb.size < d or nb.size == 0:
            continue
        pts = est[nb]
        centre = pts.mean(axis=0)
        _, sv, vt = np.linalg.svd(pts - centre, full_matrices=True)
        spread = np.zeros(d)
        spread[: sv.size] = sv
        if nb.size > d and spread[d - 1] > COLLINEAR_RATIO * max(spread[0], 1e-12):
            continue
        normal = vt[d - 1]
        offset = float(np.dot(est[i] - centre, normal))
        if abs(offset) < 1e-9:
            continue
        out[i] = est[i] - 2.0 * offset * normal
    return out


def _flip_starts(prob: _Problem, hyp: _Hypothesis) -> list[np.ndarray]:
    """Multi-robot flips (2-D): for the line through each two robots' estimates, the estimate
    with every non-anchor on one side of it reflected in the line (and, where they fall
    apart, each connected component of them in the range graph); the :data:`FLIP_STARTS`
    of least robust cost :data:`FLIP_STEPS` Gauss-Newton steps from the reflected start. A
    group of robots held to the rest by ranges to nearly collinear robots fits its ranges as
    well mirrored, which no single robot's mirror image reaches. Ranked with them: each two
    robots of :func:`_mirror_moves` reflected together."""
    est = hyp.result.estimates
    n, d = est.shape
    if d != 2 or prob.k == 0 or FLIP_STARTS <= 0:
        return []
    free = np.flatnonzero(~prob.anchors)
    p, q = prob.pairs[:, 0], prob.pairs[:, 1]
    target = prob.z - float(prob.model.bias)
    scale = float(np.median(prob.z)) if prob.z.size else 1.0
    found: list[tuple[float, np.ndarray]] = []
    movable = ~prob.anchors
    inlier_pairs = prob.pairs[hyp.inliers]

    def rank(x: np.ndarray) -> float:
        # the robust cost a few Gauss-Newton steps from the flip: flips that are one basin
        # are told apart from those that break ranges
        _, y = _gauss_newton(x, movable, prob.pairs, target, prob.sigmas, FLIP_STEPS)
        r = (np.linalg.norm(y[p] - y[q], axis=1) - target) / prob.sigmas
        return float(np.minimum(0.5 * r * r, prob.threshold).sum())

    for u, v in itertools.combinations(range(n), 2):
        along = est[v] - est[u]
        length = float(np.linalg.norm(along))
        if not np.isfinite(length) or length < 1e-6 * max(scale, 1e-12):
            continue
        normal = np.array([-along[1], along[0]]) / length
        offset = (est[free] - est[u]) @ normal
        for side in (1.0, -1.0):
            on_side = side * offset > 1e-9 * max(scale, 1e-12)
            group = free[on_side]
            if group.size == 0:
                continue
            parts = _components(group, inlier_pairs)
            for part in [group, *parts] if len(parts) > 1 else [group]:
                x = est.copy()
                x[part] -= 2.0 * ((est[part] - est[u]) @ normal)[:, None] * normal
                found.append((rank(x), x))
    # two robots flipped together, each in the line of its own neighbours
    mirrored = _mirror_moves(prob, hyp)
    for (i, a), (j, b) in itertools.combinations(mirrored.items(), 2):
        x = est.copy()
        x[i], x[j] = a, b
        found.append((rank(x), x))
    found.sort(key=lambda c: c[0])
    return [x for _, x in found[:FLIP_STARTS]]


def _components(group: np.ndarray, pairs: np.ndarray) -> list[np.ndarray]:
    """The connected components of the robots ``group`` in the graph of ``pairs``."""
    label = {int(i): int(i) for i in group}

    def root(i: int) -> int:
        while label[i] != i:
            label[i] = label[label[i]]
            i = label[i]
        return i

    for a, b in pairs.tolist():
        if a in label and b in label:
            label[root(a)] = root(b)
    parts: dict[int, list[int]] = {}
    for i in label:
        parts.setdefault(root(i), []).append(i)
    return [np.array(sorted(v), dtype=np.int64) for v in parts.values()]


def _subset_starts(prob: _Problem, prediction: np.ndarray, z: np.ndarray) -> list[np.ndarray]:
    """Multilateration from all ranges, from the ranges less each one and (GNC, few ranges)
    less each two."""
    starts = [multilaterate(prob.anchors, prediction, prob.pairs, z)]
    left_out: list[tuple[int, ...]] = []
    if prob.k <= MAX_LEAVE_ONE_OUT:
        left_out += [(k,) for k in range(prob.k)]
    if prob.method == "gnc" and prob.k <= MAX_LEAVE_TWO_OUT:
        left_out += list(itertools.combinations(range(prob.k), 2))
    for out in left_out:
        keep = np.ones(prob.k, dtype=bool)
        keep[list(out)] = False
        starts.append(multilaterate(prob.anchors, prediction, prob.pairs[keep], z[keep]))
    return starts


def _weak_axis_starts(prob: _Problem, hyp: _Hypothesis) -> list[np.ndarray]:
    """Starts along each robot's weakest axis: the robot moved ``WEAK_AXIS_SIGMAS`` of its
    marginal sigmas both ways along the axis of its largest variance, the others following as
    the joint Gaussian says; range-only costs have their secondary minima along it."""
    est = hyp.result.estimates
    d = est.shape[1]
    info = range_information(est, prob.anchors, prob.pairs[hyp.inliers], prob.sigmas[hyp.inliers])
    keep = ~undetermined(info, d)
    if not keep.all() or info.shape[0] == 0:
        return []
    try:
        joint = np.linalg.inv(info)
    except np.linalg.LinAlgError:
        return []
    rows = np.flatnonzero(~prob.anchors)
    out = []
    for a in range(rows.size):
        block = joint[a * d : (a + 1) * d, a * d : (a + 1) * d]
        lam, vec = np.linalg.eigh(block)
        gain = joint[:, a * d : (a + 1) * d] @ np.linalg.inv(block)
        for k in WEAK_AXIS_SIGMAS:
            delta = k * math.sqrt(max(lam[-1], 0.0)) * vec[:, -1]
            shift = (gain @ delta).reshape(-1, d)
            for sign in (1.0, -1.0):
                x = est.copy()
                x[rows] += sign * shift
                out.append(x)
    return out


def _restart_starts(prob: _Problem, hyp: _Hypothesis, restarts: int, seed: int) -> list[np.ndarray]:
    """``restarts`` starts around the estimate of ``hyp``, non-anchors displaced at random."""
    if restarts <= 0 or prob.k == 0:
        return []
    rng = np.random.default_rng(seed)
    est = hyp.result.estimates
    spread = RESTART_SPREAD * float(np.median(prob.z))
    free = (~prob.anchors)[:, None]
    return [est + rng.normal(0.0, spread, est.shape) * free for _ in range(restarts)]


def _distinct(starts: list[np.ndarray], tol: float) -> list[np.ndarray]:
    out: list[np.ndarray] = []
    for s in starts:
        if all(np.max(np.abs(s - o)) > tol for o in out):
            out.append(s)
    return out


def solve_snapshot(
    anchors: np.ndarray,
    anchor_positions: np.ndarray,
    pairs: np.ndarray,
    ranges: np.ndarray,
    sigmas: np.ndarray,
    prediction: np.ndarray,
    *,
    method: Literal["lm", "gnc"] | str = "gnc",
    loss: Literal["tls", "gm"] | str = "tls",
    range_model: RangeModel | None = None,
    lm: LMSettings | None = None,
    restarts: int = RESTARTS,
    seed: int = 0,
) -> SnapshotEstimate:
    """Localize one timestep from its ranges (module docstring).

    ``anchors`` (n,) bool; ``anchor_positions`` (a, d); ``pairs`` (k, 2) and ``ranges`` (k,),
    ``sigmas`` (k,) each range's sigma; ``prediction`` (n, d) where the robots are expected
    (anchor rows ignored). ``method``: ``"gnc"`` or ``"lm"``; ``loss``: the GNC loss, ``"tls"``
    (truncated least squares) or ``"gm"`` (Geman-McClure). ``range_model``: its known bias is
    subtracted and its estimated biases are unknowns (default: Gaussian, no bias).
    ``restarts``: starts drawn around the best estimate of the first round (the non-anchors
    displaced by ``N(0, (RESTART_SPREAD * median range)^2)`` per coordinate, from ``seed``),
    which find multi-robot flips that no single mirror image reaches.
    """
    if method not in SNAPSHOT_METHODS:
        choices = " or ".join(SNAPSHOT_METHODS)
        raise InputError("method", f"unknown method {method!r} (use {choices})")
    if loss not in GNC_LOSSES:
        raise InputError("loss", f"unknown GNC loss {loss!r} (use {' or '.join(GNC_LOSSES)})")
    model = RangeModel() if range_model is None else range_model
    settings = LMSettings() if lm is None else lm
    anc = np.asarray(anchors, dtype=bool)
    apos = np.asarray(anchor_positions, dtype=float)
    pairs_arr = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    z = np.asarray(ranges, dtype=float).reshape(-1)
    sig = np.broadcast_to(np.asarray(sigmas, dtype=float), z.shape).copy()
    pred = np.array(prediction, dtype=float)
    n, d = pred.shape
    pred[anc] = apos
    prob = _Problem(anc, apos, pairs_arr, z, sig, model, method, loss, settings)
    tol = 0.01 * float(np.median(sig)) if sig.size else 1e-6

    starts = _distinct([pred, *_subset_starts(prob, pred, z - float(model.bias))], tol)
    hyps = _solved(prob, starts, [], tol)
    solved = len(starts)
    if hyps:
        first = _select(hyps, pred)
        mirrors = [
            *_mirror_starts(prob, first),
            *_flip_starts(prob, first),
            *_weak_axis_starts(prob, first),
            *_restart_starts(prob, first, restarts, seed),
        ]
        mirrors = _distinct(mirrors, tol)
        solved += len(mirrors)
        hyps = _solved(prob, mirrors, hyps, tol)
    if not hyps:
        return _unsolved(prob, n, d, solved)
    best = _select(hyps, pred)
    return _assess(prob, best, hyps, solved)


def _solved(
    prob: _Problem, starts: list[np.ndarray], known: list[_Hypothesis], tol: float
) -> list[_Hypothesis]:
    """``known`` and the hypotheses from ``starts`` that end elsewhere than an earlier one (two
    estimates closer than ``tol`` everywhere are one: the earlier is kept).

    ``lm``: the descent of each start into a basin not seen before. ``gnc``: the consensus
    hypothesis of each start (:meth:`_Problem.consensus`), then GNC from the first start and
    from the :data:`MAX_GNC_BASINS` - 1 consensus estimates of least robust cost."""
    out = list(known)

    def add(h: _Hypothesis | None) -> None:
        if h is None:
            return
        if all(np.max(np.abs(h.result.estimates - o.result.estimates)) > tol for o in out):
            out.append(h)

    if prob.method == "gnc":
        fresh: list[_Hypothesis] = []
        for s in starts:
            h = prob.consensus(s)
            if h is not None:
                fresh.append(h)
                add(h)
        ranked = sorted(fresh, key=lambda h: h.cost)[: max(MAX_GNC_BASINS - 1, 0)]
        for s in [starts[0], *(h.result.estimates for h in ranked)] if starts else []:
            add(prob.hypothesis_gnc(s))
        return out
    basins: list[np.ndarray] = [h.result.estimates for h in known]
    for s in starts:
        res = prob.descend(s)
        if res is None:
            continue
        if any(np.max(np.abs(res.estimates - b)) <= tol for b in basins):
            continue
        basins.append(res.estimates)
        add(prob.hypothesis(res, s))
    return out


def _select(hyps: list[_Hypothesis], prediction: np.ndarray) -> _Hypothesis:
    """Least cost among the passing hypotheses (all when none passes); within the ambiguity
    gap of it, the one that keeps the most ranges, then the one nearest the prediction."""
    pool = [h for h in hyps if h.passes] or hyps
    least = min(h.cost for h in pool)
    d = prediction.shape[1]
    gap = 0.5 * float(chi2.ppf(AMBIGUITY_LEVEL, d))
    near = [h for h in pool if h.cost - least <= gap]

    def distance(h: _Hypothesis) -> float:
        diff = h.result.estimates - prediction
        return float(np.nansum(diff * diff))

    return min(near, key=lambda h: (-int(h.inliers.sum()), distance(h), h.cost))


def _assess(
    prob: _Problem, best: _Hypothesis, hyps: list[_Hypothesis], solved: int
) -> SnapshotEstimate:
    anc = prob.anchors
    na = np.flatnonzero(~anc)
    est = best.result.estimates.copy()
    n, d = est.shape
    pairs_in, sig_in = prob.pairs[best.inliers], prob.sigmas[best.inliers]
    info = range_information(est, anc, pairs_in, sig_in)
    lost = undetermined(info, d)
    cov = np.full((n, d, d), np.nan)
    z_in = prob.z[best.inliers]
    loc = prob.inlier_localizer(best.inliers) if prob.method == "gnc" else prob.full
    z_used = z_in if prob.method == "gnc" else prob.z
    if lost.any() or best.result.biases is not None:
        cov[na] = restricted_covariance(info, ~lost, d)
    else:
        cov = loc.covariances(z_used, est)
        if not np.all(np.isfinite(cov[na])):
            cov[na] = restricted_covariance(info, ~lost, d)

    linear = cov.copy()  # the marginals before the profile widens them
    _inflate_to_profile(prob, best, est, cov, info, lost)
    base = best.result.status
    status = np.full(n, base, dtype=object)
    status[anc] = LocalizationStatus.CONVERGED
    alternatives = np.full((n, d), np.nan)
    if not best.passes:
        status[na] = LocalizationStatus.INCONSISTENT
    else:
        _flag_alternatives(prob, best, hyps, est, cov, linear, status, alternatives)
        if prob.robust:
            _flag_critical(prob, best, est, lost, status)
        _flag_dependents(prob, best, est, lost, status)
    status[na[lost]] = LocalizationStatus.UNLOCALIZABLE
    est[na[lost]] = np.nan
    cov[na[lost]] = np.nan
    return SnapshotEstimate(
        estimates=est,
        covariances=cov,
        status=status,
        alternatives=alternatives,
        inliers=best.inliers.copy(),
        cost=best.cost,
        chi_square=best.chi_square,
        dof=best.dof,
        hypotheses=solved,
        iterations=best.result.iterations,
        biases=best.result.biases,
        solve_status=base,
    )


def _directions(d: int) -> np.ndarray:
    """Unit directions the profile is probed along: 12 angles in 2-D, the 26 neighbours of a
    cube's centre in 3-D."""
    if d == 2:
        a = np.arange(12) * (2.0 * math.pi / 12)
        return np.stack([np.cos(a), np.sin(a)], axis=1)
    grid = np.array(list(itertools.product((-1.0, 0.0, 1.0), repeat=d)))
    grid = grid[np.any(grid != 0.0, axis=1)]
    return grid / np.linalg.norm(grid, axis=1, keepdims=True)


def _inflate_to_profile(
    prob: _Problem,
    best: _Hypothesis,
    est: np.ndarray,
    cov: np.ndarray,
    info: np.ndarray,
    lost: np.ndarray,
) -> None:
    """Inflate each robot's covariance to the spread of its profile posterior where that is
    much wider than the covariance says.

    The robot is held at points around its estimate - along :func:`_directions` of the frame
    whitened by its covariance, at :data:`PROFILE_RADII` sigmas - with the other robots
    re-solved (:func:`_profile_cost`); ``exp(-rise)`` of the profile cost, times the polar
    volume element, weights each point. Where the second moment of these points about the
    estimate exceeds the covariance by more than :data:`PROFILE_EXCESS` along an axis (in the
    whitened frame), the covariance is widened to it along that axis. A range-only cost whose
    valley bends (a robot free to swing on an arc about a neighbour) is far wider than its
    linearization at the estimate: without this its far-off estimates look certain. Along a
    direction, points beyond a rise of :data:`PROFILE_CUTOFF` are not probed. Robots whose
    cost is quadratic out to :data:`PROFILE_GATE_SIGMAS` (:func:`_quadratic_out_there`) are not
    probed at all."""
    anc = prob.anchors
    na = np.flatnonzero(~anc)
    d = est.shape[1]
    keep = ~lost
    if not keep.any() or best.result.biases is not None:
        return
    idx = np.flatnonzero(keep)
    cols = (idx[:, None] * d + np.arange(d)[None, :]).reshape(-1)
    try:
        joint = np.linalg.inv(info[np.ix_(cols, cols)])
    except np.linalg.LinAlgError:
        return
    pairs, sig = prob.pairs[best.inliers], prob.sigmas[best.inliers]
    target = prob.z[best.inliers] - float(prob.model.bias)
    rows = na[idx]
    base = _profile_cost(est, np.zeros(est.shape[0], dtype=bool), pairs, target, sig, 0)
    dirs = _directions(d)
    radii = np.asarray(PROFILE_RADII, dtype=float)
    edges = np.concatenate([[0.0], 0.5 * (radii[1:] + radii[:-1]), [radii[-1]]])
    # the estimate itself stands for the ball of half the first radius, each radius for its
    # shell (volumes per unit solid angle)
    edges[0] = 0.5 * radii[0]
    centre = edges[0] ** d / d
    shell = (edges[1:] ** d - edges[:-1] ** d) / d
    for a, i in enumerate(rows.tolist()):
        c = cov[i]
        if not np.all(np.isfinite(c)):
            continue
        lam, vec = np.linalg.eigh(c)
        if np.any(lam <= 0):
            continue
        root = vec * np.sqrt(lam)  # c = root @ root.T
        block = joint[a * d : (a + 1) * d, a * d : (a + 1) * d]
        gain = joint[:, a * d : (a + 1) * d] @ np.linalg.inv(block)
        if _quadratic_out_there(est, rows, i, root, gain, pairs, target, sig, base):
            continue
        free = np.zeros(est.shape[0], dtype=bool)
        free[rows] = True
        free[i] = False
        total = centre * len(dirs)
        moment = np.zeros((d, d))
        for u in dirs:
            for r, w in zip(radii.tolist(), shell.tolist(), strict=True):
                white = r * u
                delta = root @ white
                x = est.copy()
                x[rows] += (gain @ delta).reshape(-1, d)
                x[i] = est[i] + delta
                rise = max(_profile_cost(x, free, pairs, target, sig) - base, 0.0)
                weight = w * math.exp(-rise)
                total += weight
                moment += weight * np.outer(white, white)
                if rise > PROFILE_CUTOFF:
                    break
        spread = moment / total
        mu, axes = np.linalg.eigh(spread)
        if mu[-1] <= PROFILE_EXCESS:
            continue
        widened = (axes * np.maximum(mu, 1.0)) @ axes.T
        cov[i] = root @ widened @ root.T


def _quadratic_out_there(
    est: np.ndarray,
    rows: np.ndarray,
    i: int,
    root: np.ndarray,
    gain: np.ndarray,
    pairs: np.ndarray,
    target: np.ndarray,
    sig: np.ndarray,
    base: float,
) -> bool:
    """Whether the cost rises as the quadratic model says (within :data:`PROFILE_GATE`) with
    robot ``i`` moved :data:`PROFILE_GATE_SIGMAS` sigmas out along each axis of its covariance
    (``root``, a square root of it), the robots ``rows`` following by ``gain``."""
    d = est.shape[1]
    p, q = pairs[:, 0], pairs[:, 1]
    quadratic = 0.5 * PROFILE_GATE_SIGMAS**2
    for j in range(d):
        for sign in (1.0, -1.0):
            delta = sign * PROFILE_GATE_SIGMAS * root[:, j]
            x = est.copy()
            x[rows] += (gain @ delta).reshape(-1, d)
            x[i] = est[i] + delta
            r = (np.linalg.norm(x[p] - x[q], axis=1) - target) / sig
            ratio = (0.5 * float(r @ r) - base) / quadratic
            if not PROFILE_GATE[0] <= ratio <= PROFILE_GATE[1]:
                return False
    return True


def _profile_cost(
    x: np.ndarray,
    free: np.ndarray,
    pairs: np.ndarray,
    target: np.ndarray,
    sig: np.ndarray,
    steps: int = PROFILE_STEPS,
) -> float:
    """The least-squares range cost ``sum r^2 / 2`` at ``x`` after at most ``steps`` damped
    Gauss-Newton steps over the robots ``free`` (the others held), each step taken only when
    it lowers the cost."""
    return _gauss_newton(x, free, pairs, target, sig, steps)[0]


def _gauss_newton(
    x: np.ndarray,
    free: np.ndarray,
    pairs: np.ndarray,
    target: np.ndarray,
    sig: np.ndarray,
    steps: int,
) -> tuple[float, np.ndarray]:
    """:func:`_profile_cost` and where it ends."""
    p, q = pairs[:, 0], pairs[:, 1]
    n, d = x.shape
    x = x.copy()

    def residuals(y: np.ndarray) -> np.ndarray:
        return np.asarray((np.linalg.norm(y[p] - y[q], axis=1) - target) / sig)

    r = residuals(x)
    cost = 0.5 * float(r @ r)
    cols = (np.flatnonzero(free)[:, None] * d + np.arange(d)[None, :]).reshape(-1)
    if cols.size == 0:
        return cost, x
    damping = 1e-6
    for _ in range(steps):
        diff = x[p] - x[q]
        dist = np.maximum(np.linalg.norm(diff, axis=1), 1e-12)
        u = diff / (dist * sig)[:, None]
        jac = np.zeros((p.size, n * d))
        rows = np.arange(p.size)
        for c in range(d):
            jac[rows, p * d + c] += u[:, c]
            jac[rows, q * d + c] -= u[:, c]
        jf = jac[:, cols]
        hess = jf.T @ jf
        grad = jf.T @ r
        moved = False
        for _attempt in range(4):
            try:
                dx = np.linalg.solve(
                    hess
                    + damping * np.eye(cols.size) * max(1.0, float(np.trace(hess)) / cols.size),
                    -grad,
                )
            except np.linalg.LinAlgError:
                damping *= 10.0
                continue
            y = x.copy()
            y.reshape(-1)[cols] += dx
            ry = residuals(y)
            cy = 0.5 * float(ry @ ry)
            if cy < cost:
                x, r, cost, moved = y, ry, cy, True
                damping = max(damping / 10.0, 1e-9)
                break
            damping *= 10.0
        if not moved:
            break
    return cost, x


def _flag_alternatives(
    prob: _Problem,
    best: _Hypothesis,
    hyps: list[_Hypothesis],
    est: np.ndarray,
    cov: np.ndarray,
    near: np.ndarray,
    status: np.ndarray,
    alternatives: np.ndarray,
) -> None:
    """Robots that a passing hypothesis within the gap puts elsewhere: ambiguous. Elsewhere is
    judged with ``near``, the marginals at the estimate before the profile widened them (a
    rival in a bent valley is a distinct position although the widened covariance reaches
    it); ``cov`` grows by the rivals' spread."""
    d = est.shape[1]
    gap = 0.5 * float(chi2.ppf(AMBIGUITY_LEVEL, d))
    distinct = float(chi2.ppf(DISTINCT_LEVEL, d))
    floor = float(np.median(prob.sigmas)) ** 2 if prob.sigmas.size else 0.0
    na = np.flatnonzero(~prob.anchors)
    # a covariance no smaller than the median range variance: alternatives closer than the
    # noise are the same estimate
    shape = np.where(np.isfinite(near[na]).all(axis=(1, 2))[:, None, None], near[na], 0.0)
    shape = shape + floor * np.eye(d)[None]
    rivals = sorted(
        (h for h in hyps if h is not best and h.passes and h.cost - best.cost <= gap),
        key=lambda h: h.cost,
    )
    spread = np.zeros((na.size, d, d))
    total = 1.0
    for h in rivals:
        diff = h.result.estimates[na] - est[na]
        far = nees(diff, shape) > distinct
        weight = math.exp(-(h.cost - best.cost))
        total += weight
        spread += weight * np.where(far[:, None, None], diff[:, :, None] * diff[:, None, :], 0.0)
        for i in na[far].tolist():
            if status[i] != LocalizationStatus.AMBIGUOUS:
                status[i] = LocalizationStatus.AMBIGUOUS
                alternatives[i] = h.result.estimates[i]
    # the error covariance about the reported estimate of the mixture of the rivals (weights
    # exp(-cost difference), each with the reported marginal)
    cov[na] = cov[na] + spread / total


def _flag_critical(
    prob: _Problem, best: _Hypothesis, est: np.ndarray, lost: np.ndarray, status: np.ndarray
) -> None:
    """Robots that one inlier range alone determines: an outlier on it would go unseen."""
    anc = prob.anchors
    na = np.flatnonzero(~anc)
    d = est.shape[1]
    idx = np.flatnonzero(best.inliers)
    pairs, sig = prob.pairs[idx], prob.sigmas[idx]
    touches = ~(anc[pairs[:, 0]] & anc[pairs[:, 1]])
    for k in np.flatnonzero(touches).tolist():
        keep = np.ones(idx.size, dtype=bool)
        keep[k] = False
        without = undetermined(range_information(est, anc, pairs[keep], sig[keep]), d)
        for i in na[without & ~lost].tolist():
            if status[i] != LocalizationStatus.AMBIGUOUS:
                status[i] = LocalizationStatus.AMBIGUOUS


def _flag_dependents(
    prob: _Problem, best: _Hypothesis, est: np.ndarray, lost: np.ndarray, status: np.ndarray
) -> None:
    """Robots that the ranges not touching ambiguous robots leave undetermined are ambiguous
    too: where they are rests on where the ambiguous ones are (repeated until none is added)."""
    anc = prob.anchors
    na = np.flatnonzero(~anc)
    d = est.shape[1]
    pairs, sig = prob.pairs[best.inliers], prob.sigmas[best.inliers]
    while True:
        doubt = np.array([s == LocalizationStatus.AMBIGUOUS for s in status]) | (
            np.isin(np.arange(len(status)), na[lost])
        )
        if not doubt[na].any():
            return
        # the doubtful robots count as known: only what the others' ranges say is tested
        fixed = anc | doubt
        trusted = ~(doubt[pairs[:, 0]] | doubt[pairs[:, 1]])
        free = np.flatnonzero(~fixed)
        if free.size == 0:
            return
        tp, ts = pairs[trusted], sig[trusted]
        without = undetermined(range_information(est, fixed, tp, ts), d)
        if prob.robust:  # and what one outlier among the trusted ranges could move
            for k in np.flatnonzero(~(fixed[tp[:, 0]] & fixed[tp[:, 1]])).tolist():
                keep = np.ones(tp.shape[0], dtype=bool)
                keep[k] = False
                without |= undetermined(range_information(est, fixed, tp[keep], ts[keep]), d)
        added = free[without]
        if added.size == 0:
            return
        for i in added.tolist():
            status[i] = LocalizationStatus.AMBIGUOUS


def _unsolved(prob: _Problem, n: int, d: int, solved: int) -> SnapshotEstimate:
    est = np.full((n, d), np.nan)
    est[prob.anchors] = prob.apos
    status = np.full(n, prob.failure, dtype=object)
    status[prob.anchors] = LocalizationStatus.CONVERGED
    return SnapshotEstimate(
        estimates=est,
        covariances=np.full((n, d, d), np.nan),
        status=status,
        alternatives=np.full((n, d), np.nan),
        inliers=np.zeros(prob.k, dtype=bool),
        cost=float("nan"),
        chi_square=float("nan"),
        dof=0,
        hypotheses=solved,
        solve_status=prob.failure,
    )
