"""What every planner returns: trajectories, timing, every ordering tried, and why it failed.

One result type for LCGP and the baselines keeps comparisons like for like: the same fields,
whatever produced them (and the same plan folder, :mod:`lcgp_gtsam.io.plan_dir`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.planning.failure import FailureCause


def lambda_min_profile(
    scenario: Scenario, trajectories: np.ndarray, planned: np.ndarray | None = None
) -> np.ndarray:
    """lambda_min(F) at every timestep of (n, T, d) trajectories (inf with no non-anchors).

    With ``planned``, only those robots form the network (the partial plan of a failure).
    Computed after planning, outside its timing, for every planner alike.
    """
    from lcgp_gtsam.estimation.fim import fim_profile

    anchors = scenario.anchors
    if planned is not None:
        trajectories, anchors = trajectories[planned], anchors[planned]
    return fim_profile(trajectories, anchors, scenario.sensing_radius, scenario.noise)[0]


def crlb_profile(
    scenario: Scenario, trajectories: np.ndarray, planned: np.ndarray | None = None
) -> np.ndarray:
    """The predicted CRLB at every timestep: sqrt(trace(F_t^-1) / m), m the non-anchors.

    The Cramer-Rao bound on the per-robot RMS position error (``model.measures.crlb``): inf
    where F_t is singular, 0 with no non-anchors. ``planned`` as in ``lambda_min_profile``.
    """
    return guarantee_profiles(scenario, trajectories, planned)[1]


def guarantee_profiles(
    scenario: Scenario, trajectories: np.ndarray, planned: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``lambda_min_profile`` and ``crlb_profile`` together, from one eigendecomposition per
    timestep (a timestep where two robots coincide is singular: lambda_min 0, CRLB inf)."""
    from lcgp_gtsam.estimation.fim import fim_profile

    anchors = scenario.anchors
    if planned is not None:
        trajectories, anchors = trajectories[planned], anchors[planned]
    if len(trajectories) == 0:  # nobody planned (a plan refused before any search)
        T = np.asarray(trajectories).shape[1] if np.ndim(trajectories) == 3 else 0
        return np.zeros(T), np.zeros(T)
    lam, trace_inv = fim_profile(
        trajectories, anchors, scenario.sensing_radius, scenario.noise, coincident="singular"
    )
    m = int(np.count_nonzero(~np.asarray(anchors, dtype=bool)))
    crlb = np.zeros(len(trace_inv)) if m == 0 else np.sqrt(trace_inv / m)
    return lam, crlb


class PlanningFailure(Exception):
    """A robot found no valid path. Carries who, when and why, for the report."""

    def __init__(
        self,
        robot: str,
        timestep: int | None,
        reason: str,
        cause: FailureCause | str = FailureCause.UNKNOWN,
        dominant: FailureCause | str | None = None,
    ) -> None:
        self.robot = robot
        self.timestep = timestep
        self.reason = reason
        #: why (``FailureCause``): LOCALIZABILITY (a path avoiding the planned robots exists,
        #: the LC cut it off), COLLISION (the planned robots block every path), UNREACHABLE
        #: (the goal is not connected to the start: no order helps), TIME_LIMIT (the planning
        #: budget ran out), ITERATION_LIMIT (the planner's own budget ran out) or UNKNOWN
        self.cause: FailureCause = FailureCause.of(cause) or FailureCause.UNKNOWN
        #: what cut the robot's valid sets most, LOCALIZABILITY or COLLISION (counted
        #: rejections): the reordering's hint, which may differ from the cause (the LC can
        #: cut a path off even where the planned robots rejected more states)
        self.dominant: FailureCause | None = FailureCause.of(dominant)
        at = f" at t={timestep}" if timestep is not None else ""
        super().__init__(f"robot {robot} failed{at}: {reason}")


@dataclass
class OrderingAttempt:
    """One pass of prioritized planning over one planning order."""

    order: list[str]
    success: bool
    failed_robot: str | None = None
    failed_timestep: int | None = None
    reason: str | None = None
    #: why it failed (None on success); a text (plan.json's) is read as its ``FailureCause``
    cause: FailureCause | None = None
    search_time: float = 0.0
    robots_planned: int = 0

    def __post_init__(self) -> None:
        self.cause = FailureCause.of(self.cause)


@dataclass
class PlanResult:
    """A multi-robot plan (or the best partial one, when planning failed).

    ``trajectories`` has shape (n_robots, T + 1, d) in the scenario's file order, every robot
    padded to the common length by holding its last position (its goal, when it arrived).
    ``planned`` flags the robots that have a trajectory (all of them on success); rows of the
    others hold their start position.
    """

    planner: str
    scenario: Scenario
    success: bool
    trajectories: np.ndarray
    planned: np.ndarray
    attempts: list[OrderingAttempt]
    timing: dict[str, float]
    reason: str | None = None
    lambda_min: np.ndarray | None = None
    info: dict[str, Any] = field(default_factory=dict)
    #: predicted CRLB per timestep (``crlb_profile``), filled in by ``plan()`` after planning
    crlb: np.ndarray | None = None
    #: why the plan failed (None on success); when not given, that of the proven
    #: infeasibility (``info["infeasible"]``) or of the last ordering tried
    cause: FailureCause | None = None

    def __post_init__(self) -> None:
        self.cause = None if self.success else FailureCause.of(self.cause) or self._cause()

    def _cause(self) -> FailureCause:
        infeasible = self.info.get("infeasible")
        if infeasible:
            return FailureCause.of(infeasible[0].get("kind")) or FailureCause.UNKNOWN
        if self.attempts and self.attempts[-1].cause is not None:
            return self.attempts[-1].cause
        return FailureCause.UNKNOWN

    @property
    def num_timesteps(self) -> int:
        """Number of configurations, start and goal included (T + 1)."""
        return int(self.trajectories.shape[1])

    @property
    def orderings_tried(self) -> int:
        return len(self.attempts)

    def path_lengths(self) -> np.ndarray:
        """Distance travelled by each robot (straight segments between timesteps)."""
        steps = np.diff(self.trajectories, axis=1)
        return np.linalg.norm(steps, axis=2).sum(axis=1)

    def arrival_times(self) -> np.ndarray:
        """First timestep from which each robot stays at its final position."""
        traj = self.trajectories
        last = traj[:, -1:, :]
        moving = np.any(np.abs(traj - last) > 0, axis=2)
        out = np.zeros(len(traj), dtype=int)
        for i, row in enumerate(moving):
            idx = np.flatnonzero(row)
            out[i] = idx[-1] + 1 if len(idx) else 0
        return out

    def summary(self) -> str:
        """One line: what happened, for the command line."""
        if self.success:
            ad = float(self.path_lengths().mean())
            return (
                f"{self.planner}: planned {len(self.trajectories)} robots in "
                f"{self.timing.get('total', 0.0):.3f} s, {self.num_timesteps} timesteps "
                f"({self.num_timesteps - 1} moves), "
                f"{self.orderings_tried} ordering(s), mean distance {ad:.2f} m"
            )
        return f"{self.planner}: planning failed: {self.reason}"
