"""``plan(scenario, planner=...)``: one entry point for LCGP and every baseline.

Planners register themselves in ``PLANNERS`` under their command-line name. Each receives the
scenario and options and returns a ``PlanResult`` with the same fields and timing split, so
results are comparable like for like. The LC profile of the plan (lambda_min per timestep) is
computed afterwards, outside the timed planning.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from lcgp_gtsam._blas_threads import single_threaded_blas
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.fim import fim_batch, spectral_measures
from lcgp_gtsam.model.roadmap import build_roadmap
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.model.world import World
from lcgp_gtsam.planning.network import PlannedNetwork
from lcgp_gtsam.planning.prioritized import assemble, plan_prioritized
from lcgp_gtsam.planning.result import OrderingAttempt, PlanResult
from lcgp_gtsam.planning.roadmap_search.planner import roadmap_robot_planner

PlannerFn = Callable[..., PlanResult]
PLANNERS: dict[str, PlannerFn] = {}


def register_planner(name: str) -> Callable[[PlannerFn], PlannerFn]:
    def wrap(fn: PlannerFn) -> PlannerFn:
        PLANNERS[name] = fn
        return fn

    return wrap


def lambda_min_profile(
    scenario: Scenario, trajectories: np.ndarray, planned: np.ndarray | None = None
) -> np.ndarray:
    """lambda_min(F) at every timestep of (n, T, d) trajectories (inf with no non-anchors).

    With ``planned``, only those robots form the network (the partial plan of a failure).
    """
    anchors = scenario.anchors
    if planned is not None:
        trajectories, anchors = trajectories[planned], anchors[planned]
    if anchors.all():
        return np.full(trajectories.shape[1], np.inf)
    batch = np.transpose(trajectories, (1, 0, 2))
    fims = fim_batch(batch, anchors, scenario.sensing_radius, scenario.noise)
    return spectral_measures(fims)[0]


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
        reason = (
            f"robot {a.failed_robot} failed at t={a.failed_timestep}: {a.reason} "
            f"(after {len(attempts)} ordering(s))"
        )
    return PlanResult(
        planner=name,
        scenario=scenario,
        success=ok is not None,
        trajectories=traj,
        planned=planned,
        attempts=attempts,
        timing={"roadmap": t1 - t0, "search": t2 - t1, "total": t2 - t0},
        reason=reason,
        lambda_min=lambda_min_profile(scenario, traj, planned),
        info={**info, "initial_order": attempts[0].order if attempts else None},
    )


def _roadmap_planner(name: str, enforce_lc: bool, default_search: str) -> PlannerFn:
    def run(
        scenario: Scenario,
        *,
        order: str | Sequence[str] | None = None,
        max_orderings: int = 10,
        seed: int | None = None,
        max_expansions: int | None = None,
        objective: str = "distance",
        anchor_release: int | str = 0,
        search: str | None = None,
    ) -> PlanResult:
        search = default_search if search is None else search
        t0 = time.perf_counter()
        world = World.from_scenario(scenario)
        roadmap = build_roadmap(scenario, world)
        t1 = time.perf_counter()
        stats: dict[str, Any] = {}
        robot_planner = roadmap_robot_planner(
            scenario,
            roadmap,
            enforce_lc=enforce_lc,
            max_expansions=max_expansions,
            objective=objective,
            stats=stats,
            anchor_release=anchor_release,
            search=search,
        )
        outcome = plan_prioritized(
            scenario, robot_planner, order=order, max_orderings=max_orderings, seed=seed
        )
        t2 = time.perf_counter()
        info = {
            "roadmap": {"nodes": roadmap.num_nodes, "edges": roadmap.num_edges},
            "search": {"method": search, **stats},
            "anchor_release": anchor_release,
            "objective": objective,
        }
        return prioritized_result(name, scenario, outcome, (t0, t1, t2), info)

    return run


# LCGP evaluates the LC over the whole forward reachable set anyway, which the vectorized sweep
# walks at once; A* without the LC explores far less than that, which label-setting A* on safe
# intervals exploits (at 100 robots: 17 s as a sweep, 11 s as SIPP).
register_planner("lcgp")(_roadmap_planner("lcgp", enforce_lc=True, default_search="sweep"))
register_planner("astar")(_roadmap_planner("astar", enforce_lc=False, default_search="sipp"))


def plan(scenario: Scenario, planner: str = "lcgp", **options: Any) -> PlanResult:
    """Plan trajectories for every robot of ``scenario`` with the named planner.

    Options common to all planners: ``seed`` (defaults to the scenario's), ``order`` (robot
    names, or a policy, see ``prioritized.resolve_order``; anchors always go first),
    ``max_orderings`` (prioritized planners). LCGP also takes ``anchor_release`` (int or
    ``"auto"``, default 0: the paper's unconstrained anchors; see ``planning.graph``). LCGP
    and A* take ``search`` (``"sweep"``, LCGP's default, or ``"sipp"``, A*'s default; the same
    optimal costs, see ``planning.graph.roadmap_robot_planner``) and ``objective``.
    """
    _load_baselines()
    if planner not in PLANNERS:
        raise InputError(
            "planner", f"unknown planner {planner!r} (choose from {', '.join(sorted(PLANNERS))})"
        )
    with single_threaded_blas():  # small matrices: see lcgp_gtsam._blas_threads
        return PLANNERS[planner](scenario, **options)


def _load_baselines() -> None:
    import importlib

    for mod in (
        "lcgp_gtsam.planning.baselines.rrt",
        "lcgp_gtsam.planning.baselines.potential_field",
    ):
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name != mod:
                raise
