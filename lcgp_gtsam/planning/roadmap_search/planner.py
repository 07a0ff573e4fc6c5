"""Roadmap planners: LCGP (paper section IV) and prioritized A*, one planner, two settings.

LCGP restricts each non-anchor to its valid sets (connected and LC-SAT at every timestep);
anchors only need reachability, as in the paper. Prioritized A* is the same planner with no
localizability term at all, so its planning time contains no LC work. Both share the
(node, timestep) problem, the inter-robot collision model and the reordering loop; each robot
is solved exactly by either of two searches with the same optimal costs (``search``): the time
sweep (LCGP's default) or A* on safe intervals (A*'s default).

Anchor release (LCGP option, ``"auto"`` by default, 0 under the paper's rules): the paper's
footnote allows heuristic constraints on anchors. Planned first and unconstrained, the anchors
race ahead at full speed and every non-anchor must trail behind them, so the network strings out
into a long, nearly collinear chain behind its only grounding; the robots at its back lose
localizability when the chain turns (paper cases 4 and 5). ``anchor_release=k`` holds each
anchor at its start for k timesteps (waits, with the usual validity and collision checks), so
that robots leaving at once can travel ahead of the anchors and the network forms around them.
``"auto"`` picks k = ceil(sensing_radius / mean roadmap edge length): the time a robot needs to
cover one sensing radius: when the anchors set off, the robots that left first are about one
sensing radius ahead of them, so the anchors travel in the middle of the network rather than
near its head. If an anchor has no path under its release time
(never seen), it is planned without it. Which robots are anchors and their trajectories never
depend on the planning order.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from lcgp_gtsam.model.motion_limits import roadmap_step
from lcgp_gtsam.model.roadmap import Roadmap, build_roadmap
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.model.world import World
from lcgp_gtsam.planning.budget import Deadline, TimeLimitReached
from lcgp_gtsam.planning.failure import FailureCause
from lcgp_gtsam.planning.network import PlannedNetwork
from lcgp_gtsam.planning.prioritized import (
    RobotPlanner,
    plan_prioritized,
    prioritized_result,
)
from lcgp_gtsam.planning.result import PlanningFailure, PlanResult
from lcgp_gtsam.planning.risk import (
    RiskPlanning,
    RiskSettings,
    RobotRisk,
    roadmap_clearance,
)
from lcgp_gtsam.planning.roadmap_search.occupancy import NetworkOccupancy
from lcgp_gtsam.planning.roadmap_search.options import (
    ANCHOR_RELEASE,
    OBJECTIVE,
    search_option,
)
from lcgp_gtsam.planning.roadmap_search.sipp import NoPath, SearchStats, search_path
from lcgp_gtsam.planning.roadmap_search.sweep import sweep_path
from lcgp_gtsam.planning.roadmap_search.validity import CheckerChain, ValidSets


def roadmap_robot_planner(
    scenario: Scenario,
    roadmap: Roadmap,
    *,
    enforce_lc: bool,
    objective: str,
    anchor_release: int | str,
    search: str,
    stats: dict | None = None,
    deadline: Deadline | None = None,
    risk: RiskPlanning | None = None,
) -> RobotPlanner:
    """A per-robot planner for ``plan_prioritized`` searching (node, t) on ``roadmap``.

    ``search``: ``"sweep"`` (``sweep.sweep_path``, vectorized over the roadmap's edges per
    timestep) or ``"sipp"`` (``sipp.search_path``, label-setting on safe intervals). Both
    return optimal paths for the same objective and both honour ``deadline``; ties between
    equally good paths may be broken differently. ``risk``: plan with the chance-constraint
    margins of ``planning.risk``; it records every robot's predicted rho and sigma. The
    options are those of the planner's ``PlannerSpec`` (checked here against it too).
    """
    search = search_option(search).validate(search)
    objective = OBJECTIVE.validate(objective)
    heuristics: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    min_sep = 2.0 * scenario.robot_radius
    release = resolve_anchor_release(scenario, roadmap, anchor_release) if enforce_lc else 0
    occupancy = NetworkOccupancy(
        roadmap.positions,
        roadmap.neighbors,
        min_separation=min_sep,
        sensing_radius=scenario.sensing_radius,
    )
    checkers = CheckerChain()
    planning = risk
    if stats is not None:
        stats.setdefault("expanded", 0)
        stats.setdefault("lc_checks", 0)

    def plan_robot(i: int, network: PlannedNetwork) -> np.ndarray:
        robot = scenario.robots[i]
        goal = roadmap.goal_nodes[i]
        if goal not in heuristics:
            heuristics[goal] = (roadmap.distances_to(goal), roadmap.hops_to(goal))
        constrained = enforce_lc and not robot.anchor
        robot_risk = None
        if planning is not None:
            c = scenario.constraints
            robot_risk = RobotRisk(
                planning,
                roadmap.positions,
                network,
                i,
                lc_bound=float(c.e_bound) if constrained and c.e_active else None,  # type: ignore[arg-type]
            )
        valid = ValidSets(
            roadmap.positions,
            network,
            min_separation=min_sep,
            constraint=scenario.constraints if constrained else None,
            sensing_radius=scenario.sensing_radius,
            noise=scenario.noise,
            require_connected=constrained,
            occupancy=occupancy,
            # the label-setting search asks one state at a time: batch its questions over the
            # forward reachable set (the sweep asks exactly that set, one batch per timestep)
            start=roadmap.start_nodes[i] if constrained and search == "sipp" else None,
            adjacency=roadmap.adjacency if constrained and search == "sipp" else None,
            checkers=checkers,
            risk=robot_risk,
        )

        def run(hold: int) -> tuple[list[int], SearchStats]:
            if search == "sweep":
                return sweep_path(
                    roadmap.positions,
                    roadmap.start_nodes[i],
                    goal,
                    heuristics[goal][0],
                    valid,
                    network,
                    occupancy,
                    objective=objective,
                    release=hold,
                    from_start=roadmap.distances_to(roadmap.start_nodes[i]),
                    deadline=deadline,
                )
            return search_path(
                roadmap.positions,
                roadmap.neighbors,
                roadmap.start_nodes[i],
                goal,
                *heuristics[goal],
                valid,
                network,
                occupancy,
                objective=objective,
                release=hold,
                deadline=deadline,
            )

        try:
            if robot.anchor and release:
                try:
                    nodes, st = run(release)
                except NoPath:
                    nodes, st = run(0)
            else:
                nodes, st = run(0)
        except TimeLimitReached as exc:
            if stats is not None:
                stats["lc_checks"] += valid.lc_checks
                _add_risk_stats(stats, robot_risk)
            raise PlanningFailure(
                robot.name, exc.timestep, exc.reason, FailureCause.TIME_LIMIT
            ) from None
        except NoPath as exc:
            if stats is not None:
                stats["expanded"] += exc.stats.expanded
                stats["lc_checks"] += valid.lc_checks
                _add_risk_stats(stats, robot_risk)
            cause = failure_cause(
                scenario,
                roadmap,
                i,
                network,
                occupancy,
                constrained or robot_risk is not None,
                heuristics[goal][0],
                deadline,
            )
            blocked = valid.separation_rejections + exc.stats.motion_rejections
            margins = sum(robot_risk.rejections.values()) if robot_risk is not None else 0
            dominant = (
                FailureCause.LOCALIZABILITY
                if valid.lc_rejections + margins > blocked
                else FailureCause.COLLISION
            )
            reason = exc.reason
            if robot_risk is not None:
                reason += "; risk margins rejected " + ", ".join(
                    f"{k} {v}" for k, v in robot_risk.rejections.items()
                )
                at_t = (
                    robot_risk.rejections_text(valid.row_of(exc.timestep))
                    if exc.timestep is not None
                    else ""
                )
                if at_t:
                    reason += f" (at t={exc.timestep}: {at_t})"
                narrow = robot_risk.bottleneck_text(roadmap, int(roadmap.start_nodes[i]), int(goal))
                if narrow:
                    reason += f"; {narrow}"
            raise PlanningFailure(robot.name, exc.timestep, reason, cause, dominant) from None
        if stats is not None:
            stats["expanded"] += st.expanded
            stats["lc_checks"] += valid.lc_checks
            _add_risk_stats(stats, robot_risk)
        if planning is not None and robot_risk is not None:
            planning.store_path(valid, robot_risk, network, i, nodes)
        return roadmap.positions[np.asarray(nodes)]

    return plan_robot


def _add_risk_stats(stats: dict, robot_risk: RobotRisk | None) -> None:
    if robot_risk is None:
        return
    total = stats.setdefault("risk_rejections", {})
    for k, v in robot_risk.rejections.items():
        total[k] = total.get(k, 0) + v


def failure_cause(
    scenario: Scenario,
    roadmap: Roadmap,
    i: int,
    network: PlannedNetwork,
    occupancy: NetworkOccupancy,
    constrained: bool,
    heuristic: np.ndarray,
    deadline: Deadline | None,
) -> FailureCause:
    """Why robot i found no path: UNREACHABLE (its goal is not connected to its start on the
    roadmap: no order helps), LOCALIZABILITY (a path that only avoids the planned robots
    exists, so the LC cut it off) or COLLISION (the planned robots block every path). Decided
    by a second search without the LC, for a robot planned under it.
    """
    start, goal = roadmap.start_nodes[i], roadmap.goal_nodes[i]
    if not np.isfinite(heuristic[start]):
        return FailureCause.UNREACHABLE
    if not constrained:
        return FailureCause.COLLISION
    free = ValidSets(
        roadmap.positions,
        network,
        min_separation=2.0 * scenario.robot_radius,
        constraint=None,
        sensing_radius=scenario.sensing_radius,
        noise=scenario.noise,
        require_connected=False,
        occupancy=occupancy,
    )
    try:
        sweep_path(
            roadmap.positions,
            start,
            goal,
            heuristic,
            free,
            network,
            occupancy,
            deadline=deadline,
        )
    except NoPath:
        return FailureCause.COLLISION
    except TimeLimitReached:
        return FailureCause.UNKNOWN  # the time ran out while finding out
    return FailureCause.LOCALIZABILITY


def resolve_anchor_release(scenario: Scenario, roadmap: Roadmap, value: int | str) -> int:
    """The anchors' release time in timesteps for ``anchor_release`` (an int or ``"auto"``,
    checked against the option's spec)."""
    value = ANCHOR_RELEASE.validate(value)
    if value == "auto":
        edges = roadmap.graph.edges(data="length")
        lengths = np.array([w for _, _, w in edges], dtype=float)
        if not len(lengths):
            return 0
        return math.ceil(scenario.sensing_radius / float(lengths.mean()))
    return int(value)


@dataclass(frozen=True)
class RoadmapContext:
    """The world and roadmap of a scenario, built once and shared by several plans on them.

    The roadmap depends on the scenario's geometry and seed, not on its constraints, so plans of
    the same scenario at other LC bounds (``planning.max_guarantee``) reuse it.
    """

    scenario: Scenario
    world: World
    roadmap: Roadmap
    #: seconds spent building the world and the roadmap
    setup_time: float

    @classmethod
    def build(cls, scenario: Scenario) -> RoadmapContext:
        t0 = time.perf_counter()
        world = World.from_scenario(scenario)
        roadmap = build_roadmap(scenario, world)
        return cls(scenario, world, roadmap, time.perf_counter() - t0)

    @classmethod
    def shared(cls, scenario: Scenario) -> RoadmapContext:
        """The context of the last scenario with the same geometry, else a new one.

        ``plan()`` checks feasibility on the roadmap and then plans on it: both ask here, so
        the roadmap is built once. ``setup_time`` stays the time its building took.
        """
        global _LAST_CONTEXT
        key = _geometry_key(scenario)
        # read the global once: another thread (a Dask worker's) may replace it meanwhile
        entry = _LAST_CONTEXT
        if entry is None or entry[0] != key:
            entry = (key, cls.build(scenario))
            _LAST_CONTEXT = entry
        return entry[1]


def _geometry_key(scenario: Scenario) -> tuple[Any, ...]:
    """What the world and the roadmap depend on (not the constraints, noise or name): the
    geometry and the longest sub-edge that the speed limits allow."""
    s = scenario
    step = roadmap_step(s)
    return (s.dimension, s.bounds, s.obstacles, s.robots, s.robot_radius, s.roadmap, s.seed, step)


_LAST_CONTEXT: tuple[tuple[Any, ...], RoadmapContext] | None = None


def plan_on_roadmap(
    name: str,
    scenario: Scenario,
    context: RoadmapContext,
    *,
    enforce_lc: bool,
    deadline: Deadline,
    order: str | Sequence[str] | None,
    max_orderings: int,
    seed: int | None,
    objective: str,
    search: str,
    anchor_release: int | str,
    risk: RiskSettings | None = None,
) -> PlanResult:
    """One prioritized roadmap plan of ``scenario`` on ``context``'s roadmap (built for the same
    geometry; ``scenario`` may carry other constraints). Timing: the context's setup time, then
    the search of all orderings. ``risk``: the chance-constraint margins (``planning.risk``)."""
    roadmap = context.roadmap
    t1 = time.perf_counter()
    stats: dict[str, Any] = {}
    planning = None
    if risk is not None and risk.active:
        planning = RiskPlanning(scenario, risk, roadmap_clearance(context.world, roadmap))
    robot_planner = roadmap_robot_planner(
        scenario,
        roadmap,
        enforce_lc=enforce_lc,
        objective=objective,
        stats=stats,
        anchor_release=anchor_release,
        search=search,
        deadline=deadline,
        risk=planning,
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
    info: dict[str, Any] = {
        "roadmap": {"nodes": roadmap.num_nodes, "edges": roadmap.num_edges},
        "search": {"method": search, **stats},
    }
    if enforce_lc:
        info["anchor_release_timesteps"] = resolve_anchor_release(scenario, roadmap, anchor_release)
    result = prioritized_result(name, scenario, outcome, (t1 - context.setup_time, t1, t2), info)
    if planning is not None:
        result.info["risk"] = planning.record(outcome[2])
    return result


def with_bounds(
    scenario: Scenario, e_bound: float | str | None, a_bound: float | str | None
) -> Scenario:
    """``scenario`` with its E / A bound replaced by the numbers given (None: kept; ``"max"``:
    removed, the bound a maximal-guarantee search looks for)."""
    changes: dict[str, float | None] = {}
    for key, value in (("e_bound", e_bound), ("a_bound", a_bound)):
        if value is not None:
            changes[key] = None if value == "max" else float(value)
    if not changes:
        return scenario
    c = scenario.constraints
    return scenario.with_changes(
        constraints={"e_bound": c.e_bound, "a_bound": c.a_bound, **changes}
    )
