"""The roadmap planners' registrations: LCGP and prioritized A*, their options and ``run``.

``run`` plans one scenario with :func:`planner.plan_on_roadmap`, or, for a ``"max"`` bound,
searches for the largest bound within the distance budget (``planning.max_guarantee``), or,
for ``risk="min"``, the smallest risk within it (``planning.min_risk``). The
planning itself is in :mod:`lcgp_gtsam.planning.roadmap_search.planner`.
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
from lcgp_gtsam.planning.registry import OptionSpec, PlannerSpec
from lcgp_gtsam.planning.result import PlanResult
from lcgp_gtsam.planning.risk import RISK_OPTIONS, RiskSettings, risk_settings
from lcgp_gtsam.planning.roadmap_search.planner import (
    SEARCHES,
    RoadmapContext,
    plan_on_roadmap,
    with_bounds,
)
from lcgp_gtsam.planning.roadmap_search.sipp import OBJECTIVES


def roadmap_planner(name: str, enforce_lc: bool) -> Callable[..., PlanResult]:
    """The ``plan()`` function of a roadmap planner: LCGP (``enforce_lc``) or prioritized A*.

    Its options are those of its ``PlannerSpec`` (defaults there); ``plan()`` passes them all.
    LCGP's ``e_bound`` / ``a_bound``: a number replaces the scenario's bound, ``"max"`` plans
    for the largest bound within ``distance_budget`` (``planning.max_guarantee``).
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
        anchor_release: int | str = 0,
        e_bound: float | str | None = None,
        a_bound: float | str | None = None,
        distance_budget: float | None = None,
        bound_tolerance: float = 0.1,
        risk: float | str | None = None,
        crlb_max: float | None = None,
        lc_margin: bool = False,
        pair_margin: str = "rss",
    ) -> PlanResult:
        deadline = Deadline(time_limit)
        settings = risk_settings(
            {
                "risk": risk,
                "crlb_max": crlb_max,
                "lc_margin": lc_margin,
                "pair_margin": pair_margin,
            }
        )
        common: dict[str, Any] = dict(
            order=order,
            max_orderings=max_orderings,
            seed=seed,
            objective=objective,
            search=search,
            anchor_release=anchor_release,
        )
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
                bound_tolerance=bound_tolerance,
                deadline=deadline,
                **common,
            )
        scenario = with_bounds(scenario, e_bound, a_bound)
        context = RoadmapContext.shared(scenario)
        return plan_on_roadmap(
            name,
            scenario,
            context,
            enforce_lc=enforce_lc,
            deadline=deadline,
            risk=settings,
            **common,
        )

    run.__name__ = run.__qualname__ = f"plan_{name}"
    return run


def _search_option(default: str) -> OptionSpec:
    return OptionSpec(
        "search",
        str,
        default,
        SEARCHES,
        help="the exact (node, t) search: a vectorized time sweep or A* on safe intervals "
        "(SIPP); the same optimal costs",
    )


_OBJECTIVE = OptionSpec(
    "objective",
    str,
    "distance",
    OBJECTIVES,
    help="lexicographic cost: distance travelled then arrival time, or the reverse",
)
_ANCHOR_RELEASE = OptionSpec(
    "anchor_release",
    int,
    "auto",
    help="hold the anchors at their starts for k timesteps so the network forms around "
    "them; 'auto': one sensing radius of travel; 0: the paper's free anchors",
    keywords=("auto",),
    minimum=0,
)

#: LCGP's bound options: a number replaces the scenario's bound, "max" searches for the largest
#: one within the distance budget (``planning.max_guarantee``).
BOUND_OPTIONS: tuple[OptionSpec, ...] = (
    OptionSpec(
        "e_bound",
        float,
        None,
        help="E-optimality bound beta (lambda_min(F) >= beta): a number replaces the "
        "scenario's constraints.e_bound; 'max': the largest bound LCGP meets within "
        "distance_budget; None: the scenario's",
        keywords=("max",),
        nullable=True,
    ),
    OptionSpec(
        "a_bound",
        float,
        None,
        help="A-optimality bound alpha (-trace(F^-1) >= alpha, so <= 0): a number replaces "
        "the scenario's constraints.a_bound; 'max': the largest alpha LCGP meets within "
        "distance_budget (with e_bound 'max' too: E first, then A at the E bound reached); "
        "None: the scenario's",
        keywords=("max",),
        nullable=True,
    ),
    OptionSpec(
        "distance_budget",
        float,
        1.10,
        help="with a 'max' bound or risk 'min': the mean path length may be at most this "
        "times that of prioritized A* on the same roadmap; None: unlimited",
        nullable=True,
        minimum=1.0,
    ),
    OptionSpec(
        "bound_tolerance",
        float,
        0.1,
        help="with a 'max' bound: stop when the bracket of the largest bound is narrower "
        "than this fraction of its upper end",
        above=0.0,
        maximum=1.0,
    ),
)

#: A*'s distance budget: only used by risk 'min' (LCGP's is among its bound options).
_RISK_BUDGET = OptionSpec(
    "distance_budget",
    float,
    1.10,
    help="with risk 'min': the mean path length may be at most this times that of plain "
    "prioritized A* on the same roadmap; None: unlimited",
    nullable=True,
    minimum=1.0,
)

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
            _ANCHOR_RELEASE,
            _search_option("sweep"),
            _OBJECTIVE,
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
            _search_option("sipp"),
            _OBJECTIVE,
            *RISK_OPTIONS,
            _RISK_BUDGET,
        ),
        description="prioritized A* on the same roadmap, without the localizability constraint",
    ),
)
