"""Minimal-risk planning: the smallest delta a roadmap planner meets within a path-length budget.

``plan(scenario, "lcgp", risk="min", distance_budget=1.10)`` searches for the smallest risk
delta (``planning.risk``) at which the planner succeeds while the mean path length stays within
``distance_budget`` times that of plain prioritized A* planned once on the same roadmap (as in
``planning.max_guarantee``). A smaller delta only enlarges every margin (k grows as delta
shrinks), so success is monotone in delta and the search brackets it:

* the first attempt is at ``DELTA_MAX``: if that fails, no delta plans within the budget;
* then delta is divided by 10 per attempt while the attempts succeed, down to ``DELTA_MIN``;
* then the bracket (a failing delta below a succeeding one) is halved in log(delta) until
  the ratio of its ends is at most ``RESOLUTION``.

The result is the successful plan at the smallest delta; ``info["min_risk"]`` records every
delta tried with its outcome, the A* reference and why the search stopped (``"resolution
reached"``, ``"smallest delta reached"``, ``"infeasible at the largest delta"`` or
``"time limit"``). ``crlb_max`` and ``lc_margin`` are held at the caller's values.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any

from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.planning.budget import Deadline
from lcgp_gtsam.planning.failure import FailureCause
from lcgp_gtsam.planning.result import PlanResult
from lcgp_gtsam.planning.risk import RiskSettings
from lcgp_gtsam.planning.risk_certified import plan_certified
from lcgp_gtsam.planning.roadmap_search.planner import RoadmapContext, plan_on_roadmap

#: The largest and smallest delta tried.
DELTA_MAX = 0.5
DELTA_MIN = 1e-9
#: The search stops when the bracket's ends are within this ratio.
RESOLUTION = 2.0


def plan_min_risk(
    name: str,
    scenario: Scenario,
    *,
    enforce_lc: bool,
    settings: RiskSettings,
    distance_budget: float | None,
    deadline: Deadline,
    order: Any,
    max_orderings: int,
    seed: int | None,
    objective: str,
    search: str,
    anchor_release: int | str,
) -> PlanResult:
    """The plan at the smallest delta within the budget (see the module docstring)."""
    t0 = time.perf_counter()
    context = RoadmapContext.shared(scenario)
    common: dict[str, Any] = dict(
        order=order, max_orderings=max_orderings, seed=seed, objective=objective
    )
    reference = plan_on_roadmap(  # plain A* holds no anchor
        "astar",
        scenario,
        context,
        enforce_lc=False,
        deadline=deadline,
        search="sipp",
        anchor_release=0,
        **common,
    )
    ref_ad = float(reference.path_lengths().mean()) if reference.success else None
    limit = math.inf if distance_budget is None or ref_ad is None else distance_budget * ref_ad
    attempts: list[dict[str, Any]] = []
    best: PlanResult | None = None
    last: PlanResult | None = None

    def plan_once(risk: RiskSettings | None, **overrides: Any) -> PlanResult:
        return plan_on_roadmap(
            name,
            scenario,
            context,
            enforce_lc=enforce_lc,
            deadline=deadline,
            search=search,
            anchor_release=anchor_release,
            risk=risk,
            **{**common, **overrides},
        )

    def attempt(delta: float) -> bool:
        nonlocal best, last
        result = plan_certified(
            plan_once, scenario, context.world, replace(settings, delta=delta), deadline
        )
        last = result
        ad = float(result.path_lengths().mean()) if result.success else None
        within = ad is not None and ad <= limit
        attempts.append(
            {
                "delta": delta,
                "success": result.success,
                "mean_path_length_m": round(ad, 6) if ad is not None else None,
                "within_budget": within,
                "reason": result.reason
                if not result.success
                else (None if within else "over the distance budget"),
            }
        )
        if within:
            best = result
        return within

    stop = "resolution reached"
    good, bad = None, None  # the smallest delta that planned, the largest that did not
    delta = DELTA_MAX
    while True:
        if deadline.expired():
            stop = "time limit"
            break
        if good is None and bad is not None:
            stop = "infeasible at the largest delta"
            break
        if good is not None and bad is None and good <= DELTA_MIN:
            stop = "smallest delta reached"
            break
        if good is not None and bad is not None and bad * RESOLUTION >= good:
            break
        if good is not None and bad is not None:
            delta = math.sqrt(good * bad)
        elif good is not None:
            delta = max(good / 10.0, DELTA_MIN)
        if attempt(delta):
            good = delta
        else:
            bad = delta
    total = time.perf_counter() - t0
    info = {
        "reference": {
            "planner": "astar",
            "success": reference.success,
            "mean_path_length_m": round(ref_ad, 6) if ref_ad is not None else None,
        },
        "distance_budget": distance_budget,
        "delta_reached": good,
        "stop_reason": stop,
        "attempts": attempts,
    }
    timing = {"setup": context.setup_time, "search": total - context.setup_time, "total": total}
    if best is not None:
        return replace(best, timing=timing, info={**best.info, "min_risk": info})
    fallback = last if last is not None else reference
    why = attempts[-1]["reason"] if attempts else "no delta could be tried"
    if stop == "time limit":
        cause = FailureCause.TIME_LIMIT
    elif not fallback.success and fallback.cause is not None:
        cause = fallback.cause  # the last attempt failed: why it did
    else:
        cause = FailureCause.DISTANCE_BUDGET  # it planned, over the budget
    return replace(
        fallback,
        planner=name,
        success=False,
        reason=f"no risk delta met within the distance budget: {why}",
        cause=cause,
        timing=timing,
        info={**fallback.info, "min_risk": info},
    )
