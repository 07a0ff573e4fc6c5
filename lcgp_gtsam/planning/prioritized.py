"""Prioritized planning (paper Algorithm 1) with reordering on failure.

Robots are planned one after another in planning order, anchors first; each conditions on the
trajectories of the robots before it (a ``PlannedNetwork``). When a robot finds no valid path,
a new order is tried (see ``next_order``), never repeating an order,
up to ``max_orderings``; orders that repeat a prefix known to fail are skipped. Every
attempt is reported. Which robots are anchors never changes. A time limit (``Deadline``) ends
the loop at once: no further order is tried.

The per-robot planner is a callable, so LCGP, prioritized A* and RRT share this loop, and
their options (``PRIORITIZED_OPTIONS``) and result (``prioritized_result``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.planning.budget import TIME_LIMIT, Deadline
from lcgp_gtsam.planning.failure import FailureCause
from lcgp_gtsam.planning.network import PlannedNetwork
from lcgp_gtsam.planning.registry import OptionSpec
from lcgp_gtsam.planning.result import (
    OrderingAttempt,
    PlanningFailure,
    PlanResult,
    guarantee_profiles,
)

#: plan_robot(robot index, planned network) -> positions (T_i + 1, d); raises PlanningFailure
RobotPlanner = Callable[[int, PlannedNetwork], np.ndarray]

#: Order policies besides an explicit list of robot names (see ``resolve_order``).
ORDER_POLICIES = ("file", "auto")

#: The options every prioritized planner takes.
PRIORITIZED_OPTIONS: tuple[OptionSpec, ...] = (
    OptionSpec(
        "order",
        list,
        "auto",
        help="initial planning order: every robot's name once, 'file' (the scenario's order, "
        "the paper's rule) or 'auto' (localizable_order); anchors always go first",
        keywords=ORDER_POLICIES,
    ),
    OptionSpec(
        "max_orderings",
        int,
        10,
        help="planning orders to try before giving up (reordering on failure)",
        minimum=1,
    ),
    OptionSpec(
        "seed",
        int,
        None,
        help="seed of the random reorderings (and of the planner's own sampling, if any); "
        "None: the scenario's seed",
        nullable=True,
        minimum=0,
    ),
    TIME_LIMIT,
)


def next_order(
    scenario: Scenario,
    order: list[int],
    failed: int,
    hint: FailureCause,
    doomed: set[tuple[int, ...]],
    tried: set[tuple[int, ...]],
    rng: np.random.Generator,
) -> list[int] | None:
    """The next planning order to try after robot ``failed`` failed in ``order``; ``hint`` is
    what cut its valid sets most (``PlanningFailure.dominant``, else its cause).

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
    candidates = [back, front] if hint == FailureCause.LOCALIZABILITY else [front, back]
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
    together with the robots before it, where possible). Robot names must name every robot
    exactly once. Anchors never change.
    """
    if isinstance(order, str):
        if order == "file":
            return scenario.planning_order(None)
        if order == "auto":
            return scenario.planning_order(localizable_order(scenario))
        raise InputError(
            "order", f"unknown ordering policy {order!r} (give robot names, 'file' or 'auto')"
        )
    if order is None:
        return scenario.planning_order(None)
    names = list(order)
    check_order(scenario, names)
    return scenario.planning_order(names)


def check_order(scenario: Scenario, names: Sequence[str], field: str = "order") -> None:
    """``InputError`` (naming ``field``) unless ``names`` lists every robot exactly once."""
    known = set(scenario.robot_names)
    unknown = [n for n in names if n not in known]
    if unknown or sorted(names) != sorted(scenario.robot_names):
        missing = sorted(known - set(names))
        if unknown:
            detail = f"unknown: {', '.join(map(str, unknown))}"
        elif missing:
            detail = f"missing: {', '.join(missing)}"
        else:
            detail = "a robot is listed twice"
        raise InputError(field, f"must list every robot of {scenario.name} exactly once ({detail})")


def plan_prioritized(
    scenario: Scenario,
    plan_robot: RobotPlanner,
    *,
    order: str | Sequence[str] | None,
    max_orderings: int,
    seed: int | None,
    deadline: Deadline | None = None,
) -> tuple[PlannedNetwork | None, list[OrderingAttempt], PlannedNetwork]:
    """Run prioritized planning with reordering (the options as ``PRIORITIZED_OPTIONS``).

    Returns (the successful network or None, every attempt, the last attempt's network, which
    holds the robots planned before the failure). ``deadline`` is asked before every robot
    (``plan_robot`` asks it during its search too); once it has passed, planning stops.
    """
    deadline = deadline if deadline is not None else Deadline(None)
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
        cause = hint = FailureCause.UNKNOWN
        for k, i in enumerate(current):
            prefix = tuple(current[: k + 1])
            traj = cache.get(prefix)
            if traj is None:
                try:
                    if deadline.expired():
                        raise PlanningFailure(
                            names[i], None, deadline.reason, FailureCause.TIME_LIMIT
                        )
                    traj = plan_robot(i, network)
                except PlanningFailure as exc:
                    attempt.failed_robot = exc.robot
                    attempt.failed_timestep = exc.timestep
                    attempt.reason = exc.reason
                    attempt.cause = cause = exc.cause
                    hint = exc.dominant or exc.cause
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
        if cause in (FailureCause.TIME_LIMIT, FailureCause.UNREACHABLE):
            break  # no other order can help
        doomed.add(tuple(current[: current.index(failed) + 1]))
        current = next_order(scenario, current, failed, hint, doomed, tried, rng)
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


def prioritized_result(
    name: str,
    scenario: Scenario,
    outcome: tuple[PlannedNetwork | None, list[OrderingAttempt], PlannedNetwork],
    times: tuple[float, float, float],
    info: dict[str, Any],
) -> PlanResult:
    """The ``PlanResult`` of a ``plan_prioritized`` run (shared by every prioritized planner).

    ``times`` = (start, setup done, search done) from ``time.perf_counter``: the setup (world,
    roadmap) and the search of all orderings are reported separately.
    """
    ok, attempts, last = outcome
    t0, t1, t2 = times
    traj, planned = assemble(scenario, ok if ok is not None else last)
    reason = None
    if ok is None:
        a = attempts[-1]
        at = f" at t={a.failed_timestep}" if a.failed_timestep is not None else ""
        if a.cause == FailureCause.TIME_LIMIT:
            reason = (
                f"{a.reason} while planning robot {a.failed_robot}{at} in ordering "
                f"{len(attempts)} ({a.robots_planned} robot(s) planned before it)"
            )
        else:
            reason = (
                f"robot {a.failed_robot} failed{at}: {a.reason} (after {len(attempts)} ordering(s))"
            )
    lambda_min, crlb = guarantee_profiles(scenario, traj, planned)
    return PlanResult(
        planner=name,
        scenario=scenario,
        success=ok is not None,
        trajectories=traj,
        planned=planned,
        attempts=attempts,
        timing={"setup": t1 - t0, "search": t2 - t1, "total": t2 - t0},
        reason=reason,
        lambda_min=lambda_min,
        crlb=crlb,
        info={**info, "initial_order": attempts[0].order if attempts else None},
    )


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
            beta = float(c.e_bound) if c.e_active and c.e_bound is not None else 0.0
            margins.append(np.where(ok, np.maximum(lam - beta, 0.0), np.minimum(lam - beta, 0)))
        margin = np.minimum(margins[0], margins[1])
        feasible = np.flatnonzero(margin >= 0)
        k = int(feasible[0]) if len(feasible) else int(np.argmax(margin))
        chosen.append(remaining.pop(k))
    return [names[i] for i in chosen]
