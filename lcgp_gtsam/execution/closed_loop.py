"""Closed-loop runs: a team that follows its plan from its own estimates.

Run k uses the generator ``default_rng(SeedSequence(seed).spawn(runs)[k])`` and nothing else.
Every timestep t of a run, in this order:

1. **Measure** at the true positions ``X_t``: the measured pairs are those within the sensing
   radius; their ranges are drawn by the scenario's ``noise:`` (``RangeNoise.sample``, with the
   NLOS mask of the pairs whose segment crosses an obstacle when the noise has NLOS effects:
   bias, outliers and NLOS as in the Monte Carlo evaluation). The LC is measured on the FIM of
   ``X_t`` (``fim_profile`` of the true configuration).
2. **Estimate**. ``snapshot``: the MAP solve of that timestep's ranges (the
   :class:`~lcgp_gtsam.estimation.localizer.Localizer`'s graph, the scenario's ``estimator:``
   range model) started from the dead-reckoned prediction; where the plain Gaussian model
   holds, the same Levenberg-Marquardt runs compiled and batched over the runs of a chunk
   (:func:`~lcgp_gtsam.montecarlo.batched.solve_range_batch`, GTSAM's rules). A timestep
   whose true FIM is singular, or whose solve fails, is not localized: the team keeps its
   prediction. ``isam2``: :class:`~lcgp_gtsam.execution.online_isam2.OnlineISAM2`, the
   ranges fused with simulated odometry over a window of recent timesteps. Anchors know
   their positions.
3. **Replan** (when asked): see :mod:`lcgp_gtsam.execution.replanning`.
4. **Move** (not after the last timestep): each non-anchor commands a displacement, clipped to
   the roadmap's ``max_edge``: ``controller "waypoint"`` the displacement from its estimate to
   its next waypoint, ``p_{t+1} - x^_t``; ``controller "tracking"`` the planned displacement
   plus a correction toward the plan proportional to the estimated deviation,
   ``(p_{t+1} - p_t) + g (p_t - x^_t)`` with gain ``g`` (:mod:`lcgp_gtsam.model.tracking`;
   ``g = 1`` is the waypoint controller). A robot whose plan has ended stays at its goal by
   the same rule (``p_{t+1} = p_t`` = goal). It moves by the command plus Gaussian motion noise, one
   ``rng.standard_normal((m, d)) * motion_noise`` draw; with ``isam2`` the odometry of the move
   follows, one ``rng.standard_normal((m, d)) * odometry_sigma`` draw. The prediction of the
   next timestep is the estimate plus the command. Anchors move exactly along their plan.

The runs of a chunk advance in lockstep, one timestep at a time, so that the batched solver
gets all their solves of a timestep at once; each run draws only from its own generator and
each LM problem is solved on its own, so a run's numbers do not depend on the chunk it is in.
A run lasts as long as the plan it follows (a replan may lengthen it).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lcgp_gtsam._blas_threads import single_threaded_blas
from lcgp_gtsam.estimation.fim import fim_profile
from lcgp_gtsam.estimation.graph import measured_pairs, pair_distances
from lcgp_gtsam.estimation.localizer import LMSettings, Localizer
from lcgp_gtsam.execution.online_isam2 import DEFAULT_ISAM2_WINDOW, OnlineISAM2
from lcgp_gtsam.execution.replanning import Replan, ReplanPolicy, replan_due, replan_from
from lcgp_gtsam.model.noise import RangeModel
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.montecarlo.batched import solve_range_batch
from lcgp_gtsam.montecarlo.line_of_sight import blocked_pairs

ESTIMATORS: tuple[str, ...] = ("snapshot", "isam2")
CONTROLLERS: tuple[str, ...] = ("waypoint", "tracking")


@dataclass(frozen=True)
class ExecutionSetup:
    """Everything a worker needs to simulate runs (pickled once per worker).

    ``plan`` (n, T, d) the planned trajectories; ``range_model`` the estimator's model when it
    is not the one matched to the noise (else None); ``batched``: solve snapshots with the
    compiled solver (the model is plain least squares); ``obstacles``: the footprints NLOS
    ranges cross (None when the noise has no NLOS effect); ``max_step`` the controller's
    largest command (the roadmap's ``max_edge`` or the slowest robot's step limit); ``gain``
    the tracking controller's gain (1 for the waypoint controller); ``isam2_window`` the
    timesteps the isam2 estimator keeps (None: the whole history).
    """

    scenario: Scenario
    plan: np.ndarray
    estimator: str
    odometry_sigma: float
    motion_noise: float
    controller: str
    range_model: RangeModel | None
    batched: bool
    obstacles: Any
    max_step: float
    replanning: ReplanPolicy | None = None
    gain: float = 1.0
    isam2_window: int | None = DEFAULT_ISAM2_WINDOW


@dataclass
class RunRecord:
    """What one run did, timestep by timestep (T_r timesteps; every array in time order).

    ``true`` (T_r, n, d) true positions; ``belief`` (T_r, n, d) the team's estimate (its
    prediction where it did not localize; anchors exact); ``localized`` (T_r,) whether the
    estimator produced an estimate; ``planned`` (T_r, n, d) the waypoint of the plan in force
    at each timestep; ``lambda_min``/``trace_inv`` (T_r,) the FIM measures of the true
    configuration (``fim_profile``: trace +inf where singular); ``replans`` the replans made.
    """

    run: int
    true: np.ndarray
    belief: np.ndarray
    localized: np.ndarray
    planned: np.ndarray
    lambda_min: np.ndarray
    trace_inv: np.ndarray
    replans: list[Replan] = field(default_factory=list)
    #: The run's :class:`~lcgp_gtsam.execution.run_measures.RunMeasures` once measured.
    measures: Any = field(default=None, repr=False, compare=False)

    @property
    def timesteps(self) -> int:
        return int(self.true.shape[0])


class _Run:
    """The state of one run while it is simulated."""

    def __init__(self, setup: ExecutionSetup, run: int, seed: np.random.SeedSequence) -> None:
        sc = setup.scenario
        self.setup = setup
        self.run = run
        self.rng = np.random.default_rng(seed)
        self.anchors = sc.anchors
        self.na = np.flatnonzero(~self.anchors)
        self.plan = np.ascontiguousarray(np.transpose(setup.plan, (1, 0, 2)))  # (T, n, d)
        #: Replans are made only within the original plan's duration, so every run ends.
        self.horizon = self.plan.shape[0]
        self.x = self.plan[0].copy()  # the true positions (the team starts on its plan)
        self.prediction = self.x.copy()
        self.t = 0
        self.done = False
        self.true: list[np.ndarray] = []
        self.belief: list[np.ndarray] = []
        self.localized: list[bool] = []
        self.planned: list[np.ndarray] = []
        self.lam: list[float] = []
        self.trace: list[float] = []
        self.replans: list[Replan] = []
        self.isam = None
        if setup.estimator == "isam2":
            self.isam = OnlineISAM2(
                self.anchors,
                sc.dimension,
                setup.odometry_sigma,
                setup.range_model,
                window=setup.isam2_window,
            )
        self.odometry: np.ndarray | None = None

    # -- 1. measure
    def measure(self) -> None:
        sc = self.setup.scenario
        self.pairs = measured_pairs(self.x, sc.sensing_radius)
        lengths = pair_distances(self.x, self.pairs)
        blocked = None
        if self.setup.obstacles is not None:
            blocked = blocked_pairs(self.setup.obstacles, self.x, self.pairs)
        self.ranges = sc.noise.sample(lengths, self.rng, blocked=blocked)
        model = sc.noise if self.setup.range_model is None else self.setup.range_model
        self.sigmas = np.asarray(model.factor_sigma(lengths), dtype=float).reshape(-1)

    # -- 2. estimate (the GTSAM paths; the batched one is in run_chunk)
    def estimate_gtsam(self, singular: bool) -> None:
        if self.isam is not None:
            est = self.isam.update(
                self.t,
                self.x,
                self.pairs,
                self.ranges,
                self.sigmas,
                self.prediction,
                self.odometry,
            )
            self.settle(est)
            return
        if singular or self.pairs.shape[0] == 0:
            self.settle(None)
            return
        loc = Localizer(
            self.anchors,
            self.x[self.anchors],
            self.pairs,
            self.sigmas,
            range_model=self.setup.range_model,
        )
        res = loc.solve(self.ranges, self.prediction)
        self.settle(res.estimates if res.status.localized else None)

    def settle(self, estimate: np.ndarray | None) -> None:
        """Record timestep t with ``estimate`` (n, d) (None: not localized)."""
        belief = self.prediction.copy()
        if estimate is not None and np.all(np.isfinite(estimate[self.na])):
            belief[self.na] = estimate[self.na]
            self.localized.append(True)
        else:
            self.localized.append(False)
        belief[self.anchors] = self.x[self.anchors]
        self.true.append(self.x.copy())
        self.belief.append(belief)
        self.planned.append(self.plan[self.t].copy())

    # -- 3. replan, 4. move
    def advance(self) -> None:
        setup = self.setup
        belief = self.belief[-1]
        policy = setup.replanning
        if policy is not None and self.t < min(self.horizon, self.plan.shape[0]) - 1:
            trigger = replan_due(policy, self.t, belief[self.na], self.plan[self.t, self.na])
            if trigger is not None:
                new, record = replan_from(policy, setup.scenario, belief, self.t, trigger)
                self.replans.append(record)
                if new is not None:
                    self.plan = np.concatenate([self.plan[: self.t], new], axis=0)
        if self.t >= self.plan.shape[0] - 1:
            self.done = True
            return
        target = self.plan[self.t + 1]
        if setup.controller == "tracking":
            here = self.plan[self.t, self.na]
            command = (target[self.na] - here) + setup.gain * (here - belief[self.na])
        else:
            command = target[self.na] - belief[self.na]
        norm = np.sqrt(np.sum(command * command, axis=1))
        scale = np.where(norm > setup.max_step, setup.max_step / np.maximum(norm, 1e-300), 1.0)
        command = command * scale[:, None]
        m, d = self.na.shape[0], self.x.shape[1]
        motion = self.rng.standard_normal((m, d)) * setup.motion_noise
        new_x = target.copy()  # anchors: exactly their plan
        new_x[self.na] = self.x[self.na] + command + motion
        if self.isam is not None:
            odo = np.full_like(self.x, np.nan)
            odo[self.na] = (
                new_x[self.na]
                - self.x[self.na]
                + self.rng.standard_normal((m, d)) * setup.odometry_sigma
            )
            self.odometry = odo
            prediction = belief.copy()
            prediction[self.na] = belief[self.na] + odo[self.na]
        else:
            prediction = belief.copy()
            prediction[self.na] = belief[self.na] + command
        prediction[self.anchors] = new_x[self.anchors]
        self.x, self.prediction = new_x, prediction
        self.t += 1

    def record(self) -> RunRecord:
        return RunRecord(
            run=self.run,
            true=np.stack(self.true),
            belief=np.stack(self.belief),
            localized=np.array(self.localized, dtype=bool),
            planned=np.stack(self.planned),
            lambda_min=np.array(self.lam, dtype=float),
            trace_inv=np.array(self.trace, dtype=float),
            replans=self.replans,
        )


def _true_measures(setup: ExecutionSetup, runs: list[_Run]) -> None:
    """lambda_min and trace(F^-1) of the true configurations of ``runs`` (one FIM call)."""
    sc = setup.scenario
    configs = np.stack([r.x for r in runs], axis=1)  # (n, B, d): fim_profile's "timesteps"
    lam, trace = fim_profile(
        configs, sc.anchors, sc.sensing_radius, sc.noise, coincident="singular"
    )
    for r, a, b in zip(runs, lam.tolist(), trace.tolist(), strict=True):
        r.lam.append(a)
        r.trace.append(b)


def _solve_batched(setup: ExecutionSetup, runs: list[_Run]) -> list[np.ndarray | None]:
    """The snapshot solves of ``runs`` at their current timestep in one compiled call."""
    out: list[np.ndarray | None] = [None] * len(runs)
    todo = [k for k, r in enumerate(runs) if np.isfinite(r.trace[-1]) and r.pairs.shape[0]]
    if not todo:
        return out
    first = runs[todo[0]]
    n, d = first.x.shape
    K = max(runs[k].pairs.shape[0] for k in todo)
    B = len(todo)
    known = np.stack([runs[k].x for k in todo])
    pairs = np.zeros((B, K, 2), dtype=np.int64)
    pairs[:, :, 1] = 1 if n > 1 else 0
    weights = np.zeros((B, K))
    ranges = np.zeros((B, K))
    for b, k in enumerate(todo):
        r = runs[k]
        e = r.pairs.shape[0]
        pairs[b, :e] = r.pairs
        weights[b, :e] = 1.0 / r.sigmas
        ranges[b, :e] = r.ranges
    na = first.na
    start = np.stack([runs[k].prediction[na] for k in todo])
    lm = LMSettings()
    sol = solve_range_batch(
        known,
        na,
        pairs,
        weights,
        np.arange(B, dtype=np.int64),
        ranges,
        start,
        max_iterations=lm.max_iterations,
        relative_tolerance=lm.relative_tolerance,
        absolute_tolerance=lm.absolute_tolerance,
    )
    finite = sol.finite
    for b, k in enumerate(todo):
        if finite[b]:
            est = np.full((n, d), np.nan)
            est[na] = sol.estimates[b]
            out[k] = est
    return out


def run_chunk(
    setup: ExecutionSetup, runs: Sequence[int], seeds: Sequence[np.random.SeedSequence]
) -> list[RunRecord]:
    """Simulate the runs ``runs`` (their seeds ``seeds``) in lockstep; one record per run."""
    states = [_Run(setup, k, s) for k, s in zip(runs, seeds, strict=True)]
    with single_threaded_blas():  # small matrices, often beside other workers
        while True:
            active = [r for r in states if not r.done]
            if not active:
                break
            for r in active:
                r.measure()
            _true_measures(setup, active)
            if setup.batched and setup.estimator == "snapshot":
                for r, est in zip(active, _solve_batched(setup, active), strict=True):
                    r.settle(est)
            else:
                for r in active:
                    r.estimate_gtsam(not np.isfinite(r.trace[-1]))
            for r in active:
                r.advance()
    return [r.record() for r in states]
