"""Prioritized, time-aware RRT baseline (the paper's "RRT", Kuffner & LaValle 2000), without LC.

The paper's own RRT baseline planned every robot independently and checked obstacles at points
only (docs/paper-cases.md, last section). This one is an honest baseline for the same comparison:

- It is *prioritized* exactly like LCGP and prioritized A* (``plan_prioritized``: anchors first,
  reordering on failure), so the three differ only in how one robot is planned.
- One tree per robot grows in continuous space, and every tree node carries its timestep (its
  depth). Growing a node at t to a child at t + 1 is one timestep of constant-velocity straight
  motion of at most ``step`` metres, so a root-to-leaf branch *is* a trajectory, one position
  per timestep, that can be checked against the robots planned before it during that very step.
- An extension is kept only if its segment is obstacle free (``World.segments_free``, obstacles
  inflated by the robot radius) and it keeps ``2 * robot_radius`` from every planned robot
  during the step (``motion.motions_clear``, the same inter-robot model the roadmap planners
  use). When only a planned robot blocks it, the robot may wait one timestep instead (useless,
  and therefore not tried, once the planned network is at rest).
- The goal is reached from a node within one step of it whose final segment is free and clear,
  and only if staying at the goal is clear of the planned robots up to ``network.end`` (the rule
  LCGP's search uses), so the assembled plan holds every robot at its goal collision free. The
  connection may first wait at that node (``earliest_goal_entry``): a planned robot that passes
  through this robot's goal late would otherwise leave the tree to hit a late enough arrival
  by chance (case 4 then needed a second ordering).

Nothing is smoothed or shortcut: RRT's detours are part of what the comparison measures. The
tree is single-directional: RRT-Connect's second tree would have to be rooted at the goal at an
unknown arrival time, which a time-aware, prioritized search cannot fix in advance.

Determinism: each call plans with a fresh ``numpy`` generator seeded by
``SeedSequence([seed, robot index])``, so a robot's tree depends only on the seed and on the
robots planned before it.

Budget: ``max_iterations`` per tree, and the shared ``time_limit`` of the whole call (asked
every ``DEADLINE_EVERY`` iterations).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lcgp_gtsam.model.motion_limits import step_limits
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.model.world import World
from lcgp_gtsam.planning.budget import Deadline
from lcgp_gtsam.planning.failure import FailureCause
from lcgp_gtsam.planning.motion import closest_approach, motions_clear
from lcgp_gtsam.planning.network import PlannedNetwork
from lcgp_gtsam.planning.prioritized import (
    PRIORITIZED_OPTIONS,
    RobotPlanner,
    plan_prioritized,
    prioritized_result,
)
from lcgp_gtsam.planning.registry import OptionSpec, PlannerSpec
from lcgp_gtsam.planning.result import PlanningFailure, PlanResult

#: Iterations between two looks at the clock.
DEADLINE_EVERY = 32


@dataclass
class RRTStats:
    """Counters over every tree grown during one ``plan`` call (all orderings)."""

    iterations: int = 0
    nodes: int = 0
    waits: int = 0
    trees: int = 0
    per_robot: dict[str, dict[str, int]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "iterations": self.iterations,
            "nodes": self.nodes,
            "waits": self.waits,
            "trees": self.trees,
            "per_robot": self.per_robot,
        }


class _Tree:
    """Growable arrays of node positions, timesteps and parents (amortized O(1) appends)."""

    def __init__(self, root: np.ndarray, capacity: int = 1024) -> None:
        d = root.shape[0]
        self.pos = np.empty((capacity, d))
        self.t = np.empty(capacity, dtype=np.int64)
        self.parent = np.empty(capacity, dtype=np.int64)
        self.size = 0
        self.add(root, 0, -1)

    def add(self, p: np.ndarray, t: int, parent: int) -> int:
        if self.size == len(self.t):
            cap = 2 * len(self.t)
            self.pos = np.resize(self.pos, (cap, self.pos.shape[1]))
            self.t = np.resize(self.t, cap)
            self.parent = np.resize(self.parent, cap)
        k = self.size
        self.pos[k], self.t[k], self.parent[k] = p, t, parent
        self.size += 1
        return k

    def nearest(self, q: np.ndarray) -> int:
        """The node closest to q in space; among equally close nodes (a node and the waits
        grown from it) the latest added, so that a blocked branch retries after its wait."""
        diff = self.pos[: self.size] - q
        d2 = np.einsum("ij,ij->i", diff, diff)
        rev = d2[::-1]
        return int(self.size - 1 - np.argmin(rev))

    def branch(self, k: int) -> np.ndarray:
        """Positions from the root to node k, one per timestep."""
        out = []
        while k >= 0:
            out.append(self.pos[k])
            k = int(self.parent[k])
        return np.array(out[::-1])


def goal_stay_clear(goal: np.ndarray, network: PlannedNetwork, min_separation: float) -> np.ndarray:
    """``ok[t]`` for t = 0 .. end: resting at ``goal`` from t on never comes closer than
    ``min_separation`` to a planned robot (at t, during every later step, and after ``end``,
    when the network is at rest). One vectorized closest-approach query for all steps."""
    end = network.end
    if len(network) == 0:
        return np.ones(end + 1, dtype=bool)
    stack = network.stacked()  # (m, end + 1, d)
    ok_t = np.linalg.norm(stack - goal, axis=2).min(axis=0) >= min_separation  # (end + 1,)
    if end > 0:
        dist = closest_approach(goal, goal, stack[:, :-1, :], stack[:, 1:, :])  # (m, end)
        ok_step = dist.min(axis=0) >= min_separation
        ok_t[:-1] &= ok_step
    # suffix "all": resting from t on needs every later step clear too
    return np.flip(np.logical_and.accumulate(np.flip(ok_t)))


def earliest_goal_entry(
    p: np.ndarray,
    t: int,
    goal: np.ndarray,
    network: PlannedNetwork,
    min_separation: float,
    stay_ok: np.ndarray,
) -> int | None:
    """The earliest s >= t such that a robot at ``p`` at t can wait there until s, move
    straight to ``goal`` during s -> s + 1 and rest there for good, all clear of the planned
    robots; None if there is none. (The segment's obstacle check is the caller's.)

    Why a wait: a planned robot may pass through this robot's goal late in its own plan, and a
    tree that reaches the goal region early could otherwise only arrive later by chance. After
    ``network.end`` nothing moves, so s never needs to exceed max(t, end).
    """
    end = network.end
    if len(network) == 0:
        return t
    stack = network.stacked()
    s_all = np.arange(t, max(t, end) + 1)
    a0 = stack[:, np.minimum(s_all, end), :]  # (m, S, d): planned robots at s
    a1 = stack[:, np.minimum(s_all + 1, end), :]  # ... and at s + 1
    move_ok = closest_approach(p, goal, a0, a1).min(axis=0) >= min_separation
    wait_ok = closest_approach(p, p, a0, a1).min(axis=0) >= min_separation
    # waiting until s needs every wait step t .. s - 1 clear
    waited = np.concatenate(([True], np.logical_and.accumulate(wait_ok)[:-1]))
    rest_ok = stay_ok[np.minimum(s_all + 1, end)]
    hit = np.flatnonzero(waited & move_ok & rest_ok)
    return int(s_all[hit[0]]) if len(hit) else None


def rrt_robot_planner(
    scenario: Scenario,
    world: World,
    *,
    step: float,
    goal_bias: float,
    max_iterations: int,
    seed: int | None,
    stats: RRTStats | None = None,
    deadline: Deadline | None = None,
) -> RobotPlanner:
    """A per-robot planner for ``plan_prioritized``: one time-aware RRT per call (the options
    as ``PLANNER_SPECS`` declares and ``plan()`` checks them).

    Raises ``PlanningFailure`` (robot name, deepest timestep reached, reason) when the
    iteration budget or the ``deadline`` runs out before the goal is connected.
    """
    deadline = deadline if deadline is not None else Deadline(None)
    base_seed = scenario.seed if seed is None else int(seed)
    min_sep = 2.0 * scenario.robot_radius
    lo, hi = world.bounds[:, 0], world.bounds[:, 1]
    stats = stats if stats is not None else RRTStats()
    limits = step_limits(scenario)

    def plan_robot(i: int, network: PlannedNetwork) -> np.ndarray:
        robot = scenario.robots[i]
        robot_step = min(step, float(limits[i]))  # the robot's speed limit x dt, if lower
        rng = np.random.default_rng(np.random.SeedSequence([base_seed, i]))
        start = np.asarray(robot.start, dtype=float)
        goal = np.asarray(robot.goal, dtype=float)
        end = network.end
        stay_ok = goal_stay_clear(goal, network, min_sep)
        tree = _Tree(start)
        best_dist = float(np.linalg.norm(goal - start))
        waits = 0

        def record(it: int) -> None:
            stats.iterations += it
            stats.nodes += tree.size
            stats.waits += waits
            stats.trees += 1
            stats.per_robot[robot.name] = {"iterations": it, "nodes": tree.size, "waits": waits}

        def try_goal(k: int) -> np.ndarray | None:
            """Connect node k to the goal: wait at the node as long as needed, then one step."""
            p, t = tree.pos[k], int(tree.t[k])
            if np.any(goal != p):
                if np.linalg.norm(goal - p) > robot_step or not world.segment_free(p, goal):
                    return None
            elif not stay_ok[min(t, end)]:
                return None
            else:
                return tree.branch(k)
            s = earliest_goal_entry(p, t, goal, network, min_sep, stay_ok)
            if s is None:
                return None
            nonlocal waits
            for tw in range(t + 1, s + 1):
                k = tree.add(p, tw, k)
                waits += 1
            return tree.branch(tree.add(goal, s + 1, k))

        if np.linalg.norm(goal - start) == 0.0 and stay_ok[0]:
            record(0)
            return start[None].copy()
        for it in range(1, max_iterations + 1):
            if it % DEADLINE_EVERY == 0 and deadline.expired():
                record(it)
                deepest = int(tree.t[: tree.size].max())
                raise PlanningFailure(robot.name, deepest, deadline.reason, FailureCause.TIME_LIMIT)
            q = goal if rng.random() < goal_bias else rng.uniform(lo, hi)
            k = tree.nearest(q)
            p, t = tree.pos[k], int(tree.t[k])
            delta = q - p
            dist = float(np.linalg.norm(delta))
            new = q.copy() if dist <= robot_step else p + delta * (robot_step / dist)
            if dist > 0.0 and not world.segment_free(p, new):
                continue
            if (
                dist == 0.0
                or not motions_clear(p, new[None], network.at(t), network.at(t + 1), min_sep)[0]
            ):
                # The sample is the node itself (typically a goal the robot may not rest at
                # yet), or only a planned robot is in the way: extend by zero, i.e. wait one
                # timestep, which can help only while the planned network still moves.
                if (
                    t < end
                    and motions_clear(p, p[None], network.at(t), network.at(t + 1), min_sep)[0]
                ):
                    w = tree.add(p, t + 1, k)
                    waits += 1
                    found = try_goal(w)
                    if found is not None:
                        record(it)
                        return found
                continue
            c = tree.add(new, t + 1, k)
            best_dist = min(best_dist, float(np.linalg.norm(goal - new)))
            found = try_goal(c)
            if found is not None:
                record(it)
                return found
        record(max_iterations)
        deepest = int(tree.t[: tree.size].max())
        raise PlanningFailure(
            robot.name,
            deepest,
            f"iteration budget of {max_iterations} exhausted (tree of {tree.size} nodes, deepest "
            f"t={deepest}, closest approach {best_dist:.2f} m to the goal)",
            FailureCause.ITERATION_LIMIT,
        )

    return plan_robot


def plan_rrt(
    scenario: Scenario,
    *,
    seed: int | None,
    order: str | Sequence[str] | None,
    max_orderings: int,
    time_limit: float | None,
    step: float,
    goal_bias: float,
    max_iterations: int,
) -> PlanResult:
    """Prioritized time-aware RRT for every robot of ``scenario`` (no localizability term).

    ``step`` is the longest motion per timestep (m; a robot's speed limit x ``dt`` lowers it
    for that robot), ``goal_bias`` the probability of sampling
    the goal, ``max_iterations`` the sampling budget of one robot's tree. ``seed`` defaults to
    the scenario's; it seeds the trees and the reordering. Timing: ``roadmap`` is the world's
    construction (RRT has no roadmap), ``search`` the tree growth of all orderings. The
    defaults are in ``PLANNER_SPECS`` (``plan()`` passes every option).
    """
    deadline = Deadline(time_limit)
    t0 = time.perf_counter()
    world = World.from_scenario(scenario)
    t1 = time.perf_counter()
    stats = RRTStats()
    robot_planner = rrt_robot_planner(
        scenario,
        world,
        step=step,
        goal_bias=goal_bias,
        max_iterations=max_iterations,
        seed=seed,
        stats=stats,
        deadline=deadline,
    )
    outcome = plan_prioritized(
        scenario,
        robot_planner,
        order=order,
        max_orderings=max_orderings,
        seed=seed,
        deadline=deadline,
    )
    t2 = time.perf_counter()
    info = {
        "rrt": {
            "step": step,
            "goal_bias": goal_bias,
            "max_iterations": max_iterations,
            "seed": scenario.seed if seed is None else int(seed),
        },
        "search": stats.to_dict(),
    }
    return prioritized_result("rrt", scenario, outcome, (t0, t1, t2), info)


PLANNER_SPECS = (
    PlannerSpec(
        name="rrt",
        function=plan_rrt,
        motion="continuous",
        prioritized=True,
        options=(
            *PRIORITIZED_OPTIONS,
            OptionSpec("step", float, 1.0, help="longest motion per timestep (m)", above=0.0),
            OptionSpec(
                "goal_bias",
                float,
                0.1,
                help="probability of sampling the goal",
                minimum=0.0,
                maximum=1.0,
            ),
            OptionSpec(
                "max_iterations",
                int,
                20_000,
                help="sampling budget of one robot's tree",
                minimum=1,
            ),
        ),
        description="prioritized time-aware RRT in continuous space, without the "
        "localizability constraint",
    ),
)
