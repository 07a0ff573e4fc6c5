"""The MAP solver of a range-only network: one GTSAM graph, Levenberg-Marquardt, one status.

A :class:`Localizer` is built once for a fixed measurement structure - which robots are anchors
and where they stand, which pairs measure a range and with which noise sigma - and then solves
the MAP localization problem (docs/localizability.md, section 4) for any number of range
vectors. Everything that does not depend on the measured ranges is made in the constructor: the
GTSAM keys (``gtsam.symbol('x', i)``, see :func:`~lcgp_gtsam.estimation.graph.robot_key`), the
noise models (one shared isotropic model when every sigma is the same) and the anchor prior
factors. Per :meth:`Localizer.solve` only the range factors are made (GTSAM factors are
immutable, so a new range needs a new factor) and LM runs.

This module is the only place that turns a GTSAM outcome into a :class:`LocalizationStatus`:
an ``IndeterminantLinearSystemException`` is ``unlocalizable``, any other GTSAM error or a
non-finite estimate or error is ``failed``, a run that used every allowed LM iteration is
``max_iterations``, anything else ``converged``. ``localize`` and the Monte Carlo evaluation
both solve through it.

With a :class:`~lcgp_gtsam.model.noise.RangeModel` (``range_model=``) the range factors get the
model's robust kernel (:func:`~lcgp_gtsam.estimation.range_noise.gtsam_range_noise`), its known
bias is subtracted from every measured range, and the biases it estimates are extra unknowns
``gtsam.symbol('b', i)`` (one 1-D vector per biased robot, a zero-mean Gaussian prior of
``bias_prior_sigma`` on each): a range of robots i and j is then a ``gtsam.CustomFactor`` with
error ``|p_i - p_j| + b_i + b_j - z`` over the biases its ends have. Without a range model the
graph is exactly the plain one.

Anchors are held by tight priors (``anchor_sigma``, default 1e-6 m) rather than removed as
constants: GTSAM's point-to-point ``RangeFactor2/3`` needs both ends to be variables, and a
prior a million times tighter than any range moves an anchor by a negligible amount. Reported
anchor estimates are their known positions exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import gtsam
import numpy as np

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.graph import (
    check_anchors,
    check_not_coincident,
    check_positions,
    check_radius,
    measured_pairs,
    norm_last,
    pair_distances,
    robot_key,
)
from lcgp_gtsam.estimation.range_noise import gtsam_range_noise, range_bias_error
from lcgp_gtsam.model.noise import RangeModel, RangeNoise


class LocalizationStatus(StrEnum):
    """Outcome of one MAP solve; its text is what the evaluation files store.

    Result arrays store the small integer :attr:`code` (the position in this definition:
    converged 0, max_iterations 1, unlocalizable 2, failed 3, ambiguous 4, inconsistent 5);
    :meth:`from_code` and :meth:`decode` turn codes back into statuses.

    ``ambiguous`` and ``inconsistent`` are given by the snapshot assessment
    (:func:`lcgp_gtsam.estimation.robust_snapshot.solve_snapshot`): both carry estimates, but
    neither is to be trusted like a ``converged`` one.
    """

    CONVERGED = "converged"  # LM stopped on its error tolerances (and the estimate passed)
    MAX_ITERATIONS = "max_iterations"  # LM used every allowed iteration
    UNLOCALIZABLE = "unlocalizable"  # singular FIM / indeterminant linear system: no unique MAP
    FAILED = "failed"  # GTSAM raised another error or returned non-finite values
    #: another hypothesis fits the ranges within the chi-square gap (or an undetectable range
    #: outlier would move the robot freely): the data cannot tell where the robot is
    AMBIGUOUS = "ambiguous"
    #: the chi-square test of the (inlier) range residuals rejects the estimate
    INCONSISTENT = "inconsistent"

    @property
    def code(self) -> int:
        """The int8 code of this status in result arrays."""
        return _CODE_OF[self]

    @property
    def localized(self) -> bool:
        """Whether a solve with this status produced estimates."""
        return self in _LOCALIZED

    @classmethod
    def from_code(cls, code: int) -> LocalizationStatus:
        """The status of an integer code (``InputError`` for an unknown code)."""
        try:
            return _BY_CODE[int(code)]
        except (IndexError, ValueError, TypeError):
            raise InputError("status", f"unknown status code {code!r}") from None

    @classmethod
    def decode(cls, codes: np.ndarray) -> np.ndarray:
        """Status texts (an object array of str) of an integer code array of any shape."""
        idx = np.asarray(codes, dtype=np.intp)
        if idx.size and (idx.min() < 0 or idx.max() >= len(_BY_CODE)):
            raise InputError("status", f"unknown status code in {sorted(set(idx.ravel()))}")
        return _TEXTS[idx]

    @classmethod
    def localized_codes(cls) -> np.ndarray:
        """The codes of the statuses that carry estimates (for ``np.isin`` on code arrays)."""
        return np.array([s.code for s in _BY_CODE if s.localized], dtype=np.int8)


_LOCALIZED = frozenset(
    {
        LocalizationStatus.CONVERGED,
        LocalizationStatus.MAX_ITERATIONS,
        LocalizationStatus.AMBIGUOUS,
        LocalizationStatus.INCONSISTENT,
    }
)
_BY_CODE: tuple[LocalizationStatus, ...] = tuple(LocalizationStatus)
_CODE_OF: dict[LocalizationStatus, int] = {s: i for i, s in enumerate(_BY_CODE)}
_TEXTS = np.array([s.value for s in _BY_CODE], dtype=object)

#: What GTSAM's IndeterminantLinearSystemException says (its text reads "Indeterminant linear
#: system" up to GTSAM 4.2 and "Indeterminate linear system" from 4.3 on).
_INDETERMINANT = "ndetermin"

#: Levenberg-Marquardt defaults of every MAP solve in the package.
LM_MAX_ITERATIONS = 100
LM_RELATIVE_TOLERANCE = 1e-5
LM_ABSOLUTE_TOLERANCE = 1e-5
#: Sigma (m) of the prior factor that holds each anchor at its known position.
ANCHOR_SIGMA = 1e-6


def bias_key(i: int) -> int:
    """GTSAM key of the estimated range bias of robot ``i``."""
    return int(gtsam.symbol("b", i))


@dataclass(frozen=True)
class LMSettings:
    """Levenberg-Marquardt settings: iteration cap and GTSAM's two error tolerances."""

    max_iterations: int = LM_MAX_ITERATIONS
    relative_tolerance: float = LM_RELATIVE_TOLERANCE
    absolute_tolerance: float = LM_ABSOLUTE_TOLERANCE

    def __post_init__(self) -> None:
        it = self.max_iterations
        if isinstance(it, bool) or not isinstance(it, int | np.integer) or it < 1:
            raise InputError("max_iterations", f"must be a positive integer, got {it!r}")
        for name in ("relative_tolerance", "absolute_tolerance"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v)):
                raise InputError(name, f"must be a finite number, got {v!r}")
            if v < 0:
                raise InputError(name, f"must not be negative, got {v!r}")

    def params(self) -> gtsam.LevenbergMarquardtParams:
        """The ``gtsam.LevenbergMarquardtParams`` of these settings."""
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(int(self.max_iterations))
        params.setRelativeErrorTol(float(self.relative_tolerance))
        params.setAbsoluteErrorTol(float(self.absolute_tolerance))
        return params


@dataclass
class LocalizationResult:
    """Estimates of one solve.

    ``estimates`` (n, d): anchors at their known positions, NaN rows for the non-anchors when
    the network is unlocalizable or the solve failed. ``final_error``: the graph's nonlinear
    error (0.5 * sum of squared whitened residuals, robust loss with a kernel) at the estimate
    (NaN without estimate). ``iterations``: LM iterations run. ``truth`` (n, d): the true
    positions when the caller knows them (``localize`` does); :attr:`errors` and
    :attr:`rms_error` need them. ``biases`` (n,): with estimated biases, each robot's total
    range bias (known + estimated; NaN for robots without one), else None. ``covariances``
    (n, d, d): marginal covariances when asked for (NaN for anchors and when unavailable).
    """

    estimates: np.ndarray
    final_error: float
    iterations: int
    status: LocalizationStatus
    anchors: np.ndarray
    truth: np.ndarray | None = None
    biases: np.ndarray | None = None
    covariances: np.ndarray | None = None

    @property
    def localized(self) -> bool:
        """Whether the solve produced estimates (converged or ran out of iterations)."""
        return self.status.localized

    @property
    def nonanchor_estimates(self) -> np.ndarray:
        """(m, d) estimates of the non-anchors, in robot index order."""
        return self.estimates[~self.anchors]

    @property
    def errors(self) -> np.ndarray:
        """(n,) Euclidean error of each robot against ``truth`` (0 for anchors, NaN if none)."""
        if self.truth is None:
            raise InputError("truth", "errors need the true positions (LocalizationResult.truth)")
        return norm_last(self.estimates - self.truth)

    @property
    def rms_error(self) -> float:
        """RMS Euclidean error over the non-anchors (NaN when not localized, 0 if none)."""
        err = self.errors[~self.anchors]
        return float(np.sqrt(np.mean(err * err))) if err.size else 0.0


def _all_finite(arr: np.ndarray) -> bool:
    """Whether every entry is finite (a finite sum decides it at once in the common case)."""
    return math.isfinite(float(arr.sum())) or bool(np.all(np.isfinite(arr)))


def _check_pairs(pairs: object, n: int) -> np.ndarray:
    arr = np.asarray(pairs)
    if arr.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if arr.ndim != 2 or arr.shape[1] != 2 or not np.issubdtype(arr.dtype, np.integer):
        raise InputError("pairs", f"expected a (k, 2) integer array, got shape {arr.shape}")
    if arr.min() < 0 or arr.max() >= n:
        raise InputError("pairs", f"robot indices must be in [0, {n})")
    if np.any(arr[:, 0] == arr[:, 1]):
        raise InputError("pairs", "a robot cannot measure a range to itself")
    return arr.astype(np.int64)


class Localizer:
    """MAP localization of a network with a fixed measurement structure.

    ``anchors`` (n,) bool; ``anchor_positions`` (a, d) the known positions of the anchors in
    index order (a = anchors.sum(); d in {2, 3}, also for a = 0); ``pairs`` (k, 2) the robots of
    each range and ``sigmas`` (k,) its noise sigma (or one number for all); ``lm`` the LM
    settings (or ready ``gtsam.LevenbergMarquardtParams``); ``anchor_sigma`` the sigma of the
    anchor priors. The graph of :meth:`solve` holds one ``RangeFactor2/3`` per pair in ``pairs``
    order, then one ``PriorFactorPoint2/3`` per anchor in index order.

    ``range_model``: robust kernel, known bias and estimated biases of the ranges (see the
    module docstring); the sigmas stay those of ``sigmas``. With estimated biases a pair with a
    biased end is a ``gtsam.CustomFactor`` and one ``PriorFactorVector`` per bias follows the
    anchor priors.

    :meth:`for_network` builds one from true positions, a sensing radius and a noise model.
    """

    def __init__(
        self,
        anchors: np.ndarray,
        anchor_positions: np.ndarray,
        pairs: np.ndarray,
        sigmas: np.ndarray | float,
        *,
        lm: LMSettings | gtsam.LevenbergMarquardtParams | None = None,
        anchor_sigma: float = ANCHOR_SIGMA,
        range_model: RangeModel | None = None,
    ) -> None:
        if np.ndim(anchors) != 1:
            raise InputError("anchors", f"expected a 1-D bool array, got shape {np.shape(anchors)}")
        anc = check_anchors(anchors, len(anchors))
        n = anc.shape[0]
        apos = np.asarray(anchor_positions, dtype=float)
        n_anchor = int(anc.sum())
        if apos.ndim != 2 or apos.shape[0] != n_anchor or apos.shape[1] not in (2, 3):
            raise InputError(
                "anchor_positions",
                f"expected an ({n_anchor}, d) array with d 2 or 3 (one row per anchor), "
                f"got shape {apos.shape}",
            )
        if not np.all(np.isfinite(apos)):
            raise InputError("anchor_positions", "contains NaN or infinite coordinates")
        d = int(apos.shape[1])
        pairs_arr = _check_pairs(pairs, n)
        k = pairs_arr.shape[0]
        sig = np.asarray(sigmas, dtype=float)
        sig = np.full(k, float(sig)) if sig.ndim == 0 else sig.reshape(-1)
        if sig.shape != (k,):
            raise InputError("sigmas", f"expected {k} sigmas (one per pair), got {sig.shape[0]}")
        if not np.all(np.isfinite(sig) & (sig > 0)):
            raise InputError("sigmas", "must be positive finite numbers")
        a_sig = float(anchor_sigma)
        if not (math.isfinite(a_sig) and a_sig > 0):
            raise InputError("anchor_sigma", f"must be a positive number, got {anchor_sigma!r}")
        if lm is None:
            lm = LMSettings()
        if isinstance(lm, LMSettings):
            self.params = lm.params()
        elif isinstance(lm, gtsam.LevenbergMarquardtParams):
            self.params = lm
        else:
            raise InputError("lm", "expected LMSettings or gtsam.LevenbergMarquardtParams")
        #: A solve that ran this many iterations is reported as ``max_iterations``.
        self.max_iterations = int(self.params.getMaxIterations())

        self.anchors = anc
        self.dimension = d
        self.pairs = pairs_arr
        self.sigmas = sig
        self.anchor_sigma = a_sig
        self.keys = [robot_key(i) for i in range(n)]
        self._nonanchors = np.flatnonzero(~anc)
        self._anchor_idx = np.flatnonzero(anc)
        self._na_keys = [self.keys[i] for i in self._nonanchors.tolist()]
        # (n, d) estimates before the solve: anchors known, non-anchors NaN
        self._anchor_positions = apos
        self._unknown = np.full((n, d), np.nan)
        self._unknown[self._anchor_idx] = apos
        self._anchor_points = [np.ascontiguousarray(p) for p in apos]
        self._anchor_keys = [self.keys[i] for i in self._anchor_idx.tolist()]
        self._factor = gtsam.RangeFactor2 if d == 2 else gtsam.RangeFactor3
        self._extract = gtsam.utilities.extractPoint2 if d == 2 else gtsam.utilities.extractPoint3
        iso = gtsam.noiseModel.Isotropic.Sigma
        self._keypairs = [(self.keys[i], self.keys[j]) for i, j in pairs_arr.tolist()]
        if range_model is not None and not isinstance(range_model, RangeModel):
            raise InputError("range_model", "expected a RangeModel or None")
        self.range_model = range_model
        noise_of = iso if range_model is None else lambda _, s: gtsam_range_noise(range_model, s)
        if k and np.all(sig == sig[0]):
            self._models: list[Any] = [noise_of(1, float(sig[0]))] * k
        else:
            self._models = [noise_of(1, s) for s in sig.tolist()]
        self._known_bias = 0.0 if range_model is None else float(range_model.bias)
        self._init_biases(range_model, n)
        prior = gtsam.PriorFactorPoint2 if d == 2 else gtsam.PriorFactorPoint3
        anchor_noise = iso(d, a_sig)
        self._priors = [
            prior(key, p, anchor_noise)
            for key, p in zip(self._anchor_keys, self._anchor_points, strict=True)
        ]

    def _init_biases(self, range_model: RangeModel | None, n: int) -> None:
        """Bias unknowns: which robots have one and the bias keys of each pair's factor."""
        how = "none" if range_model is None else range_model.estimate_bias
        #: (n,) whether robot i has an estimated bias (all False without bias estimation).
        self.biased = np.zeros(n, dtype=bool)
        self._pair_bias_keys: list[list[int]] | None = None
        self._bias_priors: list[Any] = []
        if how == "none" or range_model is None:
            return
        has = self.anchors.copy() if how == "per_anchor" else np.ones(n, dtype=bool)
        used = np.zeros(n, dtype=bool)
        used[self.pairs.reshape(-1)] = True
        self.biased = has & used
        self._pair_bias_keys = [
            [bias_key(v) for v in (i, j) if self.biased[v]] for i, j in self.pairs.tolist()
        ]
        self._bias_idx = np.flatnonzero(self.biased)
        self._bias_keys = [bias_key(i) for i in self._bias_idx.tolist()]
        prior_noise = gtsam.noiseModel.Isotropic.Sigma(1, float(range_model.bias_prior_sigma))
        zero = np.zeros(1)
        self._bias_priors = [
            gtsam.PriorFactorVector(key, zero, prior_noise) for key in self._bias_keys
        ]

    @classmethod
    def for_network(
        cls,
        positions: np.ndarray,
        anchors: np.ndarray,
        sensing_radius: float,
        noise: RangeNoise,
        *,
        pairs: np.ndarray | None = None,
        lm: LMSettings | gtsam.LevenbergMarquardtParams | None = None,
        anchor_sigma: float = ANCHOR_SIGMA,
    ) -> Localizer:
        """The localizer of the network at true ``positions`` (n, d): the pairs closer than
        ``sensing_radius`` (or ``pairs``), sigmas ``noise.factor_sigma(true length)`` and the
        range factors of the noise's law (:meth:`RangeModel.unless_least_squares`), anchors at
        their true positions. Coincident robots within range raise ``InputError``."""
        pos = check_positions(positions)
        anc = check_anchors(anchors, pos.shape[0])
        r = check_radius(sensing_radius)
        pairs_arr = measured_pairs(pos, r) if pairs is None else _check_pairs(pairs, len(pos))
        lengths = pair_distances(pos, pairs_arr)
        check_not_coincident(pos, pairs_arr, lengths)
        sigmas = np.asarray(noise.factor_sigma(lengths), dtype=float).reshape(-1)
        model = RangeModel.unless_least_squares(noise)
        return cls(
            anc, pos[anc], pairs_arr, sigmas, lm=lm, anchor_sigma=anchor_sigma, range_model=model
        )

    @property
    def num_robots(self) -> int:
        return len(self.keys)

    @property
    def num_pairs(self) -> int:
        return int(self.pairs.shape[0])

    @property
    def nonanchors(self) -> np.ndarray:
        """Indices of the non-anchor robots (the rows of an (m, d) start or estimate)."""
        return self._nonanchors

    def graph(self, ranges: np.ndarray) -> gtsam.NonlinearFactorGraph:
        """The factor graph of measured ``ranges`` (k,): range factors, then anchor priors."""
        return self._graph(self._ranges(ranges))

    def start_values(self, init: np.ndarray) -> gtsam.Values:
        """``gtsam.Values`` of a start: (n, d) positions (anchor rows are ignored: anchors
        start at their known positions) or (m, d) non-anchor positions.

        A ``Values`` made once can be passed to :meth:`solve` many times (LM copies it).
        """
        start = np.asarray(init, dtype=float)
        m, n, d = self._nonanchors.shape[0], self.num_robots, self.dimension
        if start.shape == (n, d) and n != m:
            start = start[self._nonanchors]
        elif start.shape != (m, d):
            raise InputError("init", f"expected start positions of shape ({n}, {d}) or ({m}, {d})")
        if not np.all(np.isfinite(start)):
            raise InputError("init", "contains NaN or infinite coordinates")
        vals = gtsam.Values()
        insert = vals.insert
        for key, p in zip(self._anchor_keys, self._anchor_points, strict=True):
            insert(key, p)
        for key, p in zip(self._na_keys, start, strict=True):
            insert(key, p)
        if self._pair_bias_keys is not None:
            for key in self._bias_keys:
                insert(key, np.zeros(1))
        return vals

    def solve(
        self,
        ranges: np.ndarray,
        init: np.ndarray | gtsam.Values,
        *,
        marginals: bool = False,
    ) -> LocalizationResult:
        """MAP estimate from measured ``ranges`` (k,), aligned with ``pairs``, by LM from
        ``init``: (n, d) or (m, d) start positions (see :meth:`start_values`) or a ``Values``
        made by it. Never raises for a GTSAM failure: the status says what happened.
        ``marginals``: also compute the non-anchors' marginal covariances
        (``gtsam.Marginals``) into ``covariances``."""
        graph = self._graph(self._ranges(ranges))
        start = init if isinstance(init, gtsam.Values) else self.start_values(init)
        try:
            optimizer = gtsam.LevenbergMarquardtOptimizer(graph, start, self.params)
            result = optimizer.optimize()
        except RuntimeError as exc:  # GTSAM's exceptions arrive as RuntimeError
            status = (
                LocalizationStatus.UNLOCALIZABLE
                if _INDETERMINANT in str(exc)
                else LocalizationStatus.FAILED
            )
            return self._unsolved(status, 0)
        est = self._read(result)
        final_error = float(optimizer.error())
        iterations = int(optimizer.iterations())
        if not (_all_finite(est) and math.isfinite(final_error)):
            return self._unsolved(LocalizationStatus.FAILED, iterations)
        status = (
            LocalizationStatus.MAX_ITERATIONS
            if iterations >= self.max_iterations
            else LocalizationStatus.CONVERGED
        )
        out = LocalizationResult(est, final_error, iterations, status, self.anchors)
        if self._pair_bias_keys is not None:
            out.biases = self._read_biases(result)
        if marginals:
            out.covariances = self._marginals(graph, result)
        return out

    # ------------------------------------------------------------------ internals
    def _ranges(self, ranges: np.ndarray) -> list[float]:
        z = np.asarray(ranges, dtype=float)
        if z.shape != (self.num_pairs,):
            raise InputError(
                "ranges",
                f"expected {self.num_pairs} ranges aligned with the measured pairs, "
                f"got shape {z.shape}",
            )
        zl: list[float] = z.tolist()
        if not (math.isfinite(sum(zl)) or np.all(np.isfinite(z))):
            raise InputError("ranges", "contains NaN or infinite values")
        if self._known_bias != 0.0:
            zl = (z - self._known_bias).tolist()
        return zl

    def _graph(self, z: list[float]) -> gtsam.NonlinearFactorGraph:
        if self._pair_bias_keys is not None:
            return self._bias_graph(z)
        graph = gtsam.NonlinearFactorGraph()
        add = graph.add
        factor = self._factor
        for (ki, kj), zz, model in zip(self._keypairs, z, self._models, strict=True):
            add(factor(ki, kj, zz, model))
        for p in self._priors:
            add(p)
        return graph

    def _bias_graph(self, z: list[float]) -> gtsam.NonlinearFactorGraph:
        graph = gtsam.NonlinearFactorGraph()
        add = graph.add
        factor = self._factor
        assert self._pair_bias_keys is not None
        point = "atPoint2" if self.dimension == 2 else "atPoint3"
        for (ki, kj), zz, model, bkeys in zip(
            self._keypairs, z, self._models, self._pair_bias_keys, strict=True
        ):
            if bkeys:
                error = range_bias_error(zz, point, len(bkeys))
                add(gtsam.CustomFactor(model, [ki, kj, *bkeys], error))
            else:
                add(factor(ki, kj, zz, model))
        for p in self._priors:
            add(p)
        for p in self._bias_priors:
            add(p)
        return graph

    def _read_biases(self, values: gtsam.Values) -> np.ndarray:
        out = np.full(self.num_robots, np.nan)
        for i, key in zip(self._bias_idx.tolist(), self._bias_keys, strict=True):
            out[i] = float(values.atVector(key)[0]) + self._known_bias
        return out

    def covariances(self, ranges: np.ndarray, estimates: np.ndarray) -> np.ndarray:
        """(n, d, d) marginal covariances (``gtsam.Marginals``) of the non-anchors at
        ``estimates`` (n, d) for measured ``ranges``; NaN for anchors, all NaN when the
        information is singular. With estimated biases they start at zero (known bias added)."""
        return self._marginals(self.graph(ranges), self.start_values(estimates))

    def _marginals(self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values) -> np.ndarray:
        n, d = self.num_robots, self.dimension
        cov = np.full((n, d, d), np.nan)
        try:
            marg = gtsam.Marginals(graph, values)
            for i in self._nonanchors.tolist():
                cov[i] = marg.marginalCovariance(self.keys[i])
        except RuntimeError:  # singular information: no marginal exists
            cov[self._nonanchors] = np.nan
        return cov

    def read(self, values: gtsam.Values) -> np.ndarray:
        """(n, d) positions of the robots in ``values`` of this graph (anchors as known)."""
        return self._read(values)

    def _read(self, values: gtsam.Values) -> np.ndarray:
        """(n, d) positions of the robots in ``values``, anchors at their known positions.

        ``extractPoint2/3`` copies every point in key order, which is robot order because
        ``gtsam.symbol('x', i)`` grows with i; one call instead of one per robot.
        """
        if self._pair_bias_keys is not None:  # extractPoint2/3 misreads the 1-D bias vectors
            at = values.atPoint2 if self.dimension == 2 else values.atPoint3
            est = np.array([at(key) for key in self.keys], dtype=float)
        else:
            est = np.array(self._extract(values), dtype=float)
        if est.shape != self._unknown.shape:  # not the Values of this graph
            raise InputError("values", f"expected {self.num_robots} points, got {est.shape}")
        if self._anchor_idx.size:
            est[self._anchor_idx] = self._anchor_positions
        return est

    def _unsolved(self, status: LocalizationStatus, iterations: int) -> LocalizationResult:
        return LocalizationResult(
            self._unknown.copy(), float("nan"), iterations, status, self.anchors
        )
