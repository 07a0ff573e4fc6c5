"""The roadmap planners' registrations: LCGP and prioritized A*, their options and ``run``.

``run`` plans one scenario with :func:`planner.plan_on_roadmap`, or, for a ``"max"`` bound,
searches for the largest bound within the distance budget (``planning.max_guarantee``). The
planning itself is in :mod:`lcgp_gtsam.planning.roadmap_search.planner`, the options (declared
once, with their defaults and limits) in :mod:`lcgp_gtsam.planning.roadmap_search.options`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.planning.budget import Deadline
from lcgp_gtsam.planning.max_guarantee import plan_max_guarantee
from lcgp_gtsam.planning.prioritized import PRIORITIZED_OPTIONS
from lcgp_gtsam.planning.registry import PlannerSpec
from lcgp_gtsam.planning.result import PlanResult
from lcgp_gtsam.planning.roadmap_search.options import (
    ANCHOR_RELEASE,
    BOUND_OPTIONS,
    OBJECTIVE,
    search_option,
)
from lcgp_gtsam.planning.roadmap_search.planner import (
    RoadmapContext,
    plan_on_roadmap,
    with_bounds,
)


def roadmap_planner(name: str, enforce_lc: bool) -> Callable[..., PlanResult]:
    """The ``plan()`` function of a roadmap planner: LCGP (``enforce_lc``) or prioritized A*.

    Its options are those of its ``PlannerSpec``, defaults and limits there: ``plan()`` checks
    them and passes them all (``PlannerSpec.resolve``). LCGP's ``e_bound`` / ``a_bound``: a
    number replaces the scenario's bound, ``"max"`` plans for the largest bound within
    ``distance_budget`` (``planning.max_guarantee``). A* has no anchor release and no bounds.
    """

    def run(
        scenario: Scenario,
        *,
        order: str | Sequence[str] | None,
        max_orderings: int,
        seed: int | None,
        time_limit: float | None,
        objective: str,
        search: str,
        **lcgp: Any,
    ) -> PlanResult:
        deadline = Deadline(time_limit)
        common: dict[str, Any] = dict(
            order=order,
            max_orderings=max_orderings,
            seed=seed,
            objective=objective,
            search=search,
            # A* holds no anchor and has no bound options: it plans the scenario's bounds
            anchor_release=lcgp["anchor_release"] if enforce_lc else 0,
        )
        e_bound, a_bound = (lcgp["e_bound"], lcgp["a_bound"]) if enforce_lc else (None, None)
        if "max" in (e_bound, a_bound):
            return plan_max_guarantee(
                scenario,
                e_bound=e_bound,
                a_bound=a_bound,
                distance_budget=lcgp["distance_budget"],
                bound_tolerance=lcgp["bound_tolerance"],
                deadline=deadline,
                **common,
            )
        scenario = with_bounds(scenario, e_bound, a_bound)
        context = RoadmapContext.shared(scenario)
        return plan_on_roadmap(
            name, scenario, context, enforce_lc=enforce_lc, deadline=deadline, **common
        )

    run.__name__ = run.__qualname__ = f"plan_{name}"
    return run


# LCGP evaluates the LC over the whole forward reachable set anyway, which the vectorized sweep
# walks at once; A* without the LC explores far less than that, which label-setting A* on safe
# intervals exploits: hence their different default searches.
PLANNER_SPECS = (
    PlannerSpec(
        name="lcgp",
        function=roadmap_planner("lcgp", enforce_lc=True),
        motion="roadmap",
        prioritized=True,
        options=(
            *PRIORITIZED_OPTIONS,
            ANCHOR_RELEASE,
            search_option("sweep"),
            OBJECTIVE,
            *BOUND_OPTIONS,
        ),
        description="localizability-constrained prioritized planning on the roadmap "
        "(the paper's LCGP): the LC holds at every timestep",
    ),
    PlannerSpec(
        name="astar",
        function=roadmap_planner("astar", enforce_lc=False),
        motion="roadmap",
        prioritized=True,
        options=(*PRIORITIZED_OPTIONS, search_option("sipp"), OBJECTIVE),
        description="prioritized A* on the same roadmap, without the localizability constraint",
    ),
)
