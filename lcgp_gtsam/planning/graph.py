"""Roadmap planners: LCGP (paper section IV) and prioritized A*, one search, two settings.

LCGP restricts each non-anchor to its valid sets (connected and LC-SAT at every timestep);
anchors only need reachability, as in the paper. Prioritized A* is the same search with no
localizability term at all, so its planning time contains no LC work. Both share the
(node, timestep) search, the inter-robot collision model and the reordering loop.
"""

from __future__ import annotations

import numpy as np

from lcgp_gtsam.planning.network import PlannedNetwork
from lcgp_gtsam.planning.prioritized import RobotPlanner
from lcgp_gtsam.planning.result import PlanningFailure
from lcgp_gtsam.planning.search import NoPath, search_path
from lcgp_gtsam.planning.validity import ValidSets
from lcgp_gtsam.roadmap import Roadmap
from lcgp_gtsam.scenario import Scenario


def roadmap_robot_planner(
    scenario: Scenario,
    roadmap: Roadmap,
    *,
    enforce_lc: bool,
    max_expansions: int | None = None,
    objective: str = "distance",
    stats: dict | None = None,
) -> RobotPlanner:
    """A per-robot planner for ``plan_prioritized`` searching (node, t) on ``roadmap``."""
    heuristics: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    min_sep = 2.0 * scenario.robot_radius
    if stats is not None:
        stats.setdefault("expanded", 0)
        stats.setdefault("lc_checks", 0)

    def plan_robot(i: int, network: PlannedNetwork) -> np.ndarray:
        robot = scenario.robots[i]
        goal = roadmap.goal_nodes[i]
        if goal not in heuristics:
            heuristics[goal] = (roadmap.distances_to(goal), roadmap.hops_to(goal))
        constrained = enforce_lc and not robot.anchor
        valid = ValidSets(
            roadmap.positions,
            network,
            min_separation=min_sep,
            constraint=scenario.constraints if constrained else None,
            sensing_radius=scenario.sensing_radius,
            noise=scenario.noise,
            require_connected=constrained,
        )
        try:
            nodes, st = search_path(
                roadmap.positions,
                roadmap.neighbors,
                roadmap.start_nodes[i],
                goal,
                *heuristics[goal],
                valid,
                network,
                min_sep,
                max_expansions=max_expansions,
                objective=objective,
            )
        except NoPath as exc:
            if stats is not None:
                stats["expanded"] += exc.stats.expanded
                stats["lc_checks"] += valid.lc_checks
            blocked = valid.separation_rejections + exc.stats.motion_rejections
            cause = "localizability" if valid.lc_rejections > blocked else "collision"
            raise PlanningFailure(robot.name, exc.timestep, exc.reason, cause) from None
        if stats is not None:
            stats["expanded"] += st.expanded
            stats["lc_checks"] += valid.lc_checks
        return roadmap.positions[np.asarray(nodes)]

    return plan_robot
