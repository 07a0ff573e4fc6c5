"""Prioritized planning (paper Algorithm 1) with reordering on failure.

Robots are planned one after another in planning order, anchors first; each conditions on the
trajectories of the robots before it (a ``PlannedNetwork``). When a robot finds no valid path,
a new order is tried (see ``next_order``), never repeating an order,
up to ``max_orderings``; orders that repeat a prefix known to fail are skipped. Every
attempt is reported. Which robots are anchors never changes.

The per-robot planner is a callable, so LCGP, prioritized A* and RRT share this loop.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.planning.network import PlannedNetwork
from lcgp_gtsam.planning.result import OrderingAttempt, PlanningFailure

#: plan_robot(robot index, planned network) -> positions (T_i + 1, d); raises PlanningFailure
RobotPlanner = Callable[[int, PlannedNetwork], np.ndarray]


def next_order(
    scenario: Scenario,
    order: list[int],
    failed: int,
    cause: str,
    doomed: set[tuple[int, ...]],
    tried: set[tuple[int, ...]],
    rng: np.random.Generator,
) -> list[int] | None:
    """The next planning order to try after robot ``failed`` failed in ``order``.

    Planning is deterministic, so an order that starts with a prefix that already failed (the
    robots up to and including a failing one) would fail the same way: such orders are skipped.
    Tried first: when the failing robot was short of localizability (its valid sets were cut
    by the LC more than by other robots), it is moved to the back of its group, where more
    planned robots support it; when it was blocked by other robots, it is moved to the front.
    Then the other of the two; then seeded random permutations.
    """
    anchors = [i for i in order if scenario.robots[i].anchor]
    others = [i for i in order if not scenario.robots[i].anchor]
    is_anchor = scenario.robots[failed].anchor
    group = anchors if is_anchor else others
    rest = [i for i in group if i != failed]

    def with_group(g: list[int]) -> list[int]:
        return g + others if is_anchor else anchors + g

    front, back = with_group([failed, *rest]), with_group([*rest, failed])
    candidates = [back, front] if cause == "localizability" else [front, back]
    candidates += [with_group(list(rng.permutation(group))) for _ in range(500)]
    for cand in candidates:
        cand = [int(i) for i in cand]
        key = tuple(cand)
        if key in tried or any(key[: len(p)] == p for p in doomed):
            continue
        return cand
    return None


def resolve_order(scenario: Scenario, order: str | Sequence[str] | None) -> list[int]:
    """Planning order (robot indices, anchors first) from robot names or a named policy.

    ``None`` or ``"file"``: the scenario's own order, else file order (the paper's rule).
    ``"auto"``: ``localizable_order`` (greedy: each non-anchor's start and goal satisfy the LC
    together with the robots before it, where possible). Anchors never change.
    """
    if isinstance(order, str):
        if order == "file":
            return scenario.planning_order(None)
        if order == "auto":
            return scenario.planning_order(localizable_order(scenario))
        raise InputError(
            "order", f"unknown ordering policy {order!r} (give robot names, 'file' or 'auto')"
        )
    return scenario.planning_order(order)


def plan_prioritized(
    scenario: Scenario,
    plan_robot: RobotPlanner,
    *,
    order: str | Sequence[str] | None = None,
    max_orderings: int = 10,
    seed: int | None = None,
) -> tuple[PlannedNetwork | None, list[OrderingAttempt], PlannedNetwork]:
    """Run prioritized planning with reordering.

    Returns (the successful network or None, every attempt, the last attempt's network, which
    holds the robots planned before the failure).
    """
    rng = np.random.default_rng(scenario.seed if seed is None else seed)
    current: list[int] | None = resolve_order(scenario, order)
    tried: set[tuple[int, ...]] = set()
    doomed: set[tuple[int, ...]] = set()  # order prefixes known to fail
    # Planning is deterministic: a robot's trajectory depends only on the robots before it,
    # so an order sharing a prefix with an earlier attempt reuses those trajectories.
    cache: dict[tuple[int, ...], np.ndarray] = {}
    attempts: list[OrderingAttempt] = []
    names = scenario.robot_names
    network = PlannedNetwork(scenario.dimension)
    while current is not None and len(attempts) < max_orderings:
        tried.add(tuple(current))
        network = PlannedNetwork(scenario.dimension)
        attempt = OrderingAttempt(order=[names[i] for i in current], success=False)
        t0 = time.perf_counter()
        failed: int | None = None
        cause = "unknown"
        for k, i in enumerate(current):
            prefix = tuple(current[: k + 1])
            traj = cache.get(prefix)
            if traj is None:
                try:
                    traj = plan_robot(i, network)
                except PlanningFailure as exc:
                    attempt.failed_robot = exc.robot
                    attempt.failed_timestep = exc.timestep
                    attempt.reason = exc.reason
                    attempt.cause = cause = exc.cause
                    failed = i
                    break
                cache[prefix] = traj
            network.add(i, scenario.robots[i].anchor, traj)
        attempt.search_time = time.perf_counter() - t0
        attempt.robots_planned = len(network)
        attempts.append(attempt)
        if failed is None:
            attempt.success = True
            return network, attempts, network
        doomed.add(tuple(current[: current.index(failed) + 1]))
        current = next_order(scenario, current, failed, cause, doomed, tried, rng)
    return None, attempts, network


def assemble(scenario: Scenario, network: PlannedNetwork) -> tuple[np.ndarray, np.ndarray]:
    """Trajectories (n, T + 1, d) in file order and the planned mask; unplanned robots wait at
    their start."""
    n = len(scenario.robots)
    T = network.end + 1
    traj = np.repeat(scenario.starts[:, None, :], T, axis=1)
    planned = np.zeros(n, dtype=bool)
    if len(network):
        stacked = network.stacked()
        for k, i in enumerate(network.robots):
            traj[i] = stacked[k]
            planned[i] = True
    return traj, planned


def localizable_order(scenario: Scenario) -> list[str]:
    """A planning order in which every non-anchor's start and goal satisfy the LC together
    with the robots ordered before it (at their starts, resp. goals), where possible.

    Greedy: anchors in file order, then repeatedly the first remaining non-anchor (file order)
    whose start and goal both pass; if none does, the one with the largest smaller margin.
    A plan in file order is doomed when a non-anchor's start already violates the LC (paper
    case 5 at beta = 0.25); this order avoids that failure before any search is run.
    """
    from lcgp_gtsam.estimation.lc import IncrementalLCChecker

    c = scenario.constraints
    names = scenario.robot_names
    anchors = [i for i in range(len(names)) if scenario.robots[i].anchor]
    remaining = [i for i in range(len(names)) if not scenario.robots[i].anchor]
    if c.is_trivial:
        return [names[i] for i in anchors + remaining]
    chosen = list(anchors)
    while remaining:
        mask = scenario.anchors[chosen]
        margins = []
        for pts in (scenario.starts, scenario.goals):
            chk = IncrementalLCChecker(
                pts[chosen], mask, scenario.sensing_radius, scenario.noise, c
            )
            cand = pts[remaining]
            ok = chk.check(cand)
            # lambda_min only where the check failed: a passing candidate's margin is >= 0
            # whatever its value, which is all the choice below looks at
            lam = np.where(ok, np.inf, -1.0)
            if c.e_active and not ok.all():
                lam[~ok] = chk.lambda_min(cand[~ok])
            beta = float(c.e_bound) if c.e_active else 0.0
            margins.append(np.where(ok, np.maximum(lam - beta, 0.0), np.minimum(lam - beta, 0)))
        margin = np.minimum(margins[0], margins[1])
        feasible = np.flatnonzero(margin >= 0)
        k = int(feasible[0]) if len(feasible) else int(np.argmax(margin))
        chosen.append(remaining.pop(k))
    return [names[i] for i in chosen]
