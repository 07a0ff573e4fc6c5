"""The roadmap planners' registrations: LCGP and prioritized A*, their options and ``run``.

``run`` plans one scenario with :func:`planner.plan_on_roadmap`, or, for a ``"max"`` bound,
searches for the largest bound within the distance budget (``planning.max_guarantee``), or,
for ``risk="min"``, the smallest risk within it (``planning.min_risk``). The planning itself is
in :mod:`lcgp_gtsam.planning.roadmap_search.planner`, the options (declared once, with their
defaults and limits) in :mod:`lcgp_gtsam.planning.roadmap_search.options` and
:mod:`lcgp_gtsam.planning.risk`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.planning.budget import Deadline
from lcgp_gtsam.planning.max_guarantee import plan_max_guarantee
from lcgp_gtsam.planning.min_risk import plan_min_risk
from lcgp_gtsam.planning.prioritized import PRIORITIZED_OPTIONS
from lcgp_gtsam.planning.registry import PlannerSpec
from lcgp_gtsam.planning.result import PlanResult
from lcgp_gtsam.planning.risk import (
    EXECUTION_OPTION_NAMES,
    RISK_OPTIONS,
    RiskSettings,
    risk_settings,
)
from lcgp_gtsam.planning.risk_certified import plan_certified
from lcgp_gtsam.planning.roadmap_search.options import (
    ANCHOR_RELEASE,
    BOUND_OPTIONS,
    OBJECTIVE,
    RISK_BUDGET,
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
    ``distance_budget`` (``planning.max_guarantee``); ``risk="min"`` the smallest risk within
    it (``planning.min_risk``). A* has no anchor release and no bound options.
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
        risk: float | str | None,
        crlb_max: float | None,
        lc_margin: bool,
        pair_margin: str,
        distance_budget: float | None,
        **lcgp: Any,
    ) -> PlanResult:
        deadline = Deadline(time_limit)
        risk_values = {k: lcgp.pop(k) for k in EXECUTION_OPTION_NAMES if k in lcgp}
        settings = risk_settings(
            {
                "risk": risk,
                "crlb_max": crlb_max,
                "lc_margin": lc_margin,
                "pair_margin": pair_margin,
                **risk_values,
            }
        )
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
        if risk == "min":
            if "max" in (e_bound, a_bound):
                raise InputError("risk", "'min' cannot be combined with a 'max' bound")
            return plan_min_risk(
                name,
                with_bounds(scenario, e_bound, a_bound),
                enforce_lc=enforce_lc,
                settings=settings or RiskSettings(),
                distance_budget=distance_budget,
                deadline=deadline,
                **common,
            )
        if "max" in (e_bound, a_bound):
            if settings is not None:
                raise InputError("risk", "risk options cannot be combined with a 'max' bound")
            return plan_max_guarantee(
                scenario,
                e_bound=e_bound,
                a_bound=a_bound,
                distance_budget=distance_budget,
                bound_tolerance=lcgp["bound_tolerance"],
                deadline=deadline,
                **common,
            )
        scenario = with_bounds(scenario, e_bound, a_bound)
        context = RoadmapContext.shared(scenario)

        def plan_once(risk_settings: RiskSettings | None, **overrides: Any) -> PlanResult:
            return plan_on_roadmap(
                name,
                scenario,
                context,
                enforce_lc=enforce_lc,
                deadline=deadline,
                risk=risk_settings,
                **{**common, **overrides},
            )

        if settings is not None and settings.delta is not None:
            return plan_certified(plan_once, scenario, context.world, settings, deadline)
        return plan_once(settings)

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
            *RISK_OPTIONS,
        ),
        description="localizability-constrained prioritized planning on the roadmap "
        "(the paper's LCGP): the LC holds at every timestep",
    ),
    PlannerSpec(
        name="astar",
        function=roadmap_planner("astar", enforce_lc=False),
        motion="roadmap",
        prioritized=True,
        options=(
            *PRIORITIZED_OPTIONS,
            search_option("sipp"),
            OBJECTIVE,
            *RISK_OPTIONS,
            RISK_BUDGET,
        ),
        description="prioritized A* on the same roadmap, without the localizability constraint",
    ),
)
