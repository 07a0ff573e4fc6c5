"""Risk-bounded planning as search-then-certify: plan with uniform margins, certify the plan.

The search keeps, at every state and motion, the margins k u (u the deviation sigma the search
predicts, :meth:`~lcgp_gtsam.planning.risk_deviation.DeviationModel.search_sigma`) with one
multiplier k for every event. The finished plan is then certified
(:func:`~lcgp_gtsam.planning.risk_certificate.certify`: the sum of every event's Gaussian tail
with the deviation predicted from the whole team's final network); the plan succeeds only when
that bound is <= delta. Otherwise k is raised and the search repeated:

* the first k has tail delta / m (m the non-anchors): about one tight event per robot;
* after a certificate R > delta, the events that count were about R / tail(k) at tail(k);
  the next k has tail delta / (``SAFETY`` x that count);
* when a search fails outright, a smaller k cannot be certified more easily than the
  failing one, except when no certificate was computed yet: then k with tail delta is tried
  once (a single tight event may use all of delta), on the one planning order of the failed
  search that planned the most robots (the reordering there has already been paid for).

At most ``MAX_ATTEMPTS`` searches; ``info["risk"]`` records each attempt (k, outcome, bound)
and the certificate of the plan returned.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from scipy.stats import chi2

from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.model.world import World
from lcgp_gtsam.planning.budget import Deadline
from lcgp_gtsam.planning.failure import FailureCause
from lcgp_gtsam.planning.result import PlanResult
from lcgp_gtsam.planning.risk import RiskSettings
from lcgp_gtsam.planning.risk_certificate import certify, round_up

MAX_ATTEMPTS = 3
SAFETY = 1.5


def _k_of_tail(p: float, dof: int) -> float:
    return float(math.sqrt(chi2.isf(min(max(p, 1e-300), 1.0), dof)))


def _tail_of_k(k: float, dof: int) -> float:
    return float(chi2.sf(k * k, dof))


def plan_certified(
    plan_once: Callable[..., PlanResult],
    scenario: Scenario,
    world: World,
    settings: RiskSettings,
    deadline: Deadline,
) -> PlanResult:
    """Search with uniform margins, certify, raise k until certified (module docstring).
    ``plan_once(settings, **overrides)`` plans with ``settings.k_search`` as the margin
    multiplier, ``overrides`` replacing planner options (``order``, ``max_orderings``)."""
    assert settings.delta is not None
    t0 = time.perf_counter()
    settings = settings.resolved(scenario)
    delta = settings.delta
    assert delta is not None and settings.deviation is not None
    dof = scenario.dimension
    m = max(int((~scenario.anchors).sum()), 1)
    k = _k_of_tail(delta / m, dof)
    attempts: list[dict[str, Any]] = []
    last: PlanResult | None = None
    certified_any = False
    tried_small = False
    #: (bound, k, largest events) of the plan with the smallest certified bound so far
    best: tuple[float, float, str] | None = None
    overrides: dict[str, Any] = {}
    while len(attempts) < MAX_ATTEMPTS:
        result = plan_once(replace(settings, k_search=k), **overrides)
        overrides = {}
        last = result
        entry: dict[str, Any] = {"k": round(k, 6), "success": result.success, "bound": None}
        attempts.append(entry)
        if not result.success:
            entry["reason"] = result.reason
            small = _k_of_tail(delta, dof)
            if certified_any or tried_small or small >= k or deadline.expired():
                break
            tried_small, k = True, small
            if result.attempts:
                furthest = max(reversed(result.attempts), key=lambda a: a.robots_planned)
                overrides = {"order": list(furthest.order), "max_orderings": 1}
            continue
        cert = certify(
            scenario, world, result.trajectories, settings.deviation, settings.pair_margin
        )
        certified_any = True
        entry["bound"] = cert.to_dict()["bound"]
        if best is None or cert.total < best[0]:
            best = (cert.total, k, cert.text())
        risk_info = {**result.info.get("risk", {}), "certificate": cert.to_dict()}
        if cert.total <= delta:
            return _finish(replace(result, info={**result.info, "risk": risk_info}), attempts, t0)
        entry["reason"] = f"certified bound {cert.total:.3g} > delta {delta:g}: {cert.text()}"
        last = replace(
            result,
            success=False,
            reason=f"risk not certified: P(any collision or intrusion) <= {cert.total:.3g} "
            f"> delta {delta:g} (largest: {cert.text()})",
            cause=FailureCause.RISK_BOUND,
            info={**result.info, "risk": risk_info},
        )
        if deadline.expired():
            break
        count = cert.total / max(_tail_of_k(k, dof), 1e-300)
        k_next = _k_of_tail(delta / (SAFETY * max(count, 1.0)), dof)
        k = max(k_next, k * 1.05)
    assert last is not None
    if last.success:  # the search succeeded but its certificate was too large
        last = replace(last, success=False)
    tried = ", ".join(f"{a['k']:.3g}" for a in attempts)
    reason = last.reason or "no plan"
    if not reason.startswith("risk not certified"):
        reason = f"{reason} (risk margins k tried: {tried})"
        if best is not None:
            reason += (
                f"; the best plan found (k {best[1]:.3g}) has certified P(any collision or "
                f"intrusion) <= {best[0]:.3g} > delta {delta:g} (largest: {best[2]})"
            )
    else:
        reason = f"{reason}; k tried: {tried}"
    info = dict(last.info)
    if best is not None:
        info["risk"] = {**info.get("risk", {}), "best_bound": round_up(best[0])}
    return _finish(replace(last, reason=reason, info=info), attempts, t0)


def _finish(result: PlanResult, attempts: list[dict[str, Any]], t0: float) -> PlanResult:
    info = dict(result.info)
    info["risk"] = {**info.get("risk", {}), "attempts": attempts}
    total = time.perf_counter() - t0
    setup = float(result.timing.get("setup", 0.0))
    timing = {**result.timing, "search": max(total - setup, 0.0), "total": total}
    return replace(result, info=info, timing=timing)
