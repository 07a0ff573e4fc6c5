"""Maximal-guarantee planning: the strongest LC bound LCGP meets within a path-length budget.

``plan(scenario, "lcgp", e_bound="max", distance_budget=1.10)`` searches for the largest
E-optimality bound beta for which LCGP succeeds while the mean path length (AD: the mean over
robots of the distance travelled) stays within ``distance_budget`` times that of prioritized A*
planned once on the same roadmap with the same options. ``a_bound="max"`` does the same for the
A-optimality bound alpha (-trace(F^-1) >= alpha, maximized, so the worst trace(F^-1) is
minimized). With both, E is maximized first, then A with beta held at the E bound reached.

The search runs on a "strength" s that grows with the guarantee: s = beta for E and
s = 1 / trace(F^-1) = -1 / alpha for A, and keeps a bracket [lo, hi]:

* hi starts at the start/goal limit: the LC must hold with every robot at its start and at its
  goal, so no bound above the smaller strength of those two configurations can be met;
* lo is what a plan is known to achieve: the A* plan's own strength (its min over t, when it
  meets the other, fixed bound) and, after each successful attempt within budget, the
  strength that plan achieves (at least the bound it was planned at, often more), since a plan
  satisfies every bound up to its own;
* an attempt that fails (or succeeds over budget) at s sets hi = s.

The first attempt is at the scenario's own bound (the user's guess), then at midpoints:
geometric while hi / lo is large, arithmetic after. Once the bracket is a few resolution steps
wide, the next attempt is one step above lo: an attempt that fails near the limit tries every
ordering and is the expensive kind, and plans often achieve more than they were asked for, so
this usually closes the bracket with one failure instead of several; for the same reason an
attempt made once a plan is in hand may try only ``PROBE_ORDERINGS_SHARE`` of
``max_orderings`` orderings (a bound that needs more counts as out of reach). The search stops when
hi - lo <= bound_tolerance * hi and says why, after the tightest hi: ``"infeasible above"``
(LCGP failed just above), ``"budget exceeded"`` (planned just above but over budget),
``"resolution reached"`` (closed on the start/goal limit) or ``"time limit"`` (the
``time_limit`` of the whole call ran out). The world, roadmap and A* plan are built once and
shared by every attempt (``RoadmapContext``).

The result is the best successful plan; its scenario carries the bound reached (the achieved
strength rounded down to 6 decimals, so the plan meets it) and ``info["max_guarantee"]``
records every bound tried with its outcome, the A* reference and the stop reasons.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any

import numpy as np

from lcgp_gtsam.estimation.fim import fim_profile
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.planning.budget import Deadline
from lcgp_gtsam.planning.failure import FailureCause
from lcgp_gtsam.planning.result import PlanResult
from lcgp_gtsam.planning.roadmap_search.planner import (
    RoadmapContext,
    plan_on_roadmap,
    with_bounds,
)

#: Why a search stopped (see the module docstring).
STOP_REASONS = ("infeasible above", "budget exceeded", "resolution reached", "time limit")

#: Decimals of a reached bound (rounded towards the weaker side).
BOUND_DECIMALS = 6

#: Above this ratio hi / lo the next bound tried is the geometric midpoint.
_GEOMETRIC_RATIO = 4.0

#: A bracket narrower than this many resolution steps is closed from below (see ``maximize``).
_PROBE_BRACKETS = 4.0


def strength(kind: str, scenario: Scenario, trajectories: np.ndarray) -> float:
    """The strongest ``kind`` ("e" or "a") bound the trajectories meet at every timestep, as
    a strength: min_t lambda_min(F_t) for E, 1 / max_t trace(F_t^-1) for A (0: singular)."""
    lam, trace_inv = fim_profile(
        trajectories,
        scenario.anchors,
        scenario.sensing_radius,
        scenario.noise,
        coincident="singular",
    )
    if kind == "e":
        return float(lam.min())
    worst = float(trace_inv.max())
    return math.inf if worst == 0.0 else 1.0 / worst  # 1 / inf = 0: a singular timestep


def bound_of(kind: str, s: float) -> float:
    """The constraint value of strength ``s``: beta = s (E) or alpha = -1 / s (A)."""
    return s if kind == "e" else -1.0 / s


def _reached_bound(kind: str, s: float) -> float:
    """``bound_of(s)`` rounded down to ``BOUND_DECIMALS``: a bound the plan certainly meets."""
    scale = 10.0**BOUND_DECIMALS
    return math.floor(bound_of(kind, s) * scale) / scale


def _constrained(scenario: Scenario, kind: str, s: float) -> Scenario:
    c = scenario.constraints
    bounds = {"e_bound": c.e_bound, "a_bound": c.a_bound}
    bounds["e_bound" if kind == "e" else "a_bound"] = bound_of(kind, s)
    return scenario.with_changes(constraints=bounds)


def _meets(scenario: Scenario, trajectories: np.ndarray) -> bool:
    """Whether the trajectories meet the scenario's constraints at every timestep."""
    lam, trace_inv = fim_profile(
        trajectories,
        scenario.anchors,
        scenario.sensing_radius,
        scenario.noise,
        coincident="singular",
    )
    return bool(scenario.constraints.satisfied_measures(lam, trace_inv).all())


def _mean_distance(result: PlanResult) -> float:
    return float(result.path_lengths().mean())


def _midpoint(lo: float, hi: float) -> float:
    """The next strength to try in (lo, hi): the geometric mean while the bracket spans a large
    ratio, the arithmetic mean after (a quarter of hi while nothing is known below)."""
    if lo <= 0.0:
        return hi / _GEOMETRIC_RATIO
    if hi / lo > _GEOMETRIC_RATIO:
        return math.sqrt(lo * hi)
    return 0.5 * (lo + hi)


#: Share of ``max_orderings`` an attempt may use once the search holds a plan.
PROBE_ORDERINGS_SHARE = 0.5


class _Search:
    """The attempts of one maximal-guarantee call, sharing the roadmap and the A* reference."""

    def __init__(
        self,
        context: RoadmapContext,
        options: dict[str, Any],
        deadline: Deadline,
        max_distance: float,
    ) -> None:
        self.context = context
        self.options = options
        self.deadline = deadline
        self.max_distance = max_distance
        self.attempts: list[dict[str, Any]] = []
        #: orderings an attempt may try once a plan is in hand: a bound that needs more of them
        #: than this is treated as out of reach (the attempts near the limit, which fail, are
        #: what the search spends its time on)
        self.probe_orderings = max(1, math.ceil(PROBE_ORDERINGS_SHARE * options["max_orderings"]))
        #: the last LCGP attempt's result
        self.last: PlanResult | None = None

    def attempt(self, base: Scenario, kind: str, s: float) -> tuple[PlanResult, bool, bool]:
        """LCGP at strength ``s``: (result, within budget, ran out of time)."""
        scenario = _constrained(base, kind, s)
        options = dict(self.options)
        if any(a["success"] for a in self.attempts):
            options["max_orderings"] = min(options["max_orderings"], self.probe_orderings)
        t0 = time.perf_counter()
        result = plan_on_roadmap(
            "lcgp",
            scenario,
            self.context,
            enforce_lc=True,
            deadline=self.deadline,
            **options,
        )
        elapsed = time.perf_counter() - t0
        self.last = result
        timed_out = bool(result.attempts) and result.attempts[-1].cause == FailureCause.TIME_LIMIT
        record: dict[str, Any] = {
            "kind": kind,
            "bound": bound_of(kind, s),
            "success": result.success,
            "within_budget": None,
            "planning_time_s": round(elapsed, 6),
            "mean_path_length_m": None,
            "min_lambda_min": None,
            "max_trace_inv": None,
            "orderings": result.orderings_tried,
            "reason": result.reason,
        }
        within = False
        if result.success:
            ad = _mean_distance(result)
            within = ad <= self.max_distance
            lam, trace_inv = fim_profile(
                result.trajectories,
                scenario.anchors,
                scenario.sensing_radius,
                scenario.noise,
                coincident="singular",
            )
            record.update(
                within_budget=within,
                mean_path_length_m=round(ad, 6),
                min_lambda_min=float(lam.min()) if np.isfinite(lam.min()) else None,
                max_trace_inv=float(trace_inv.max()) if np.isfinite(trace_inv.max()) else None,
            )
            if not within:
                record["reason"] = (
                    f"mean path length {ad:.3f} m over the budget of {self.max_distance:.3f} m"
                )
        self.attempts.append(record)
        return result, within, timed_out

    def maximize(
        self,
        base: Scenario,
        kind: str,
        lo: float,
        best: PlanResult | None,
        first_guess: float | None,
        tolerance: float,
    ) -> tuple[PlanResult | None, float, dict[str, Any]]:
        """Bisect the ``kind`` strength from certificate ``lo`` (achieved by ``best`` when it is
        given) up to the start/goal limit; returns (best plan, its strength, the summary)."""
        ends = np.stack([base.starts, base.goals], axis=1)
        upper = strength(kind, base, ends)
        hi, cause = upper, "resolution reached"
        lo = min(lo, upper)
        certificate = lo
        stop = "resolution reached"
        guess = first_guess
        limits: list[tuple[float, str]] = []  # every strength that failed or went over budget
        tried: set[float] = set()
        while True:
            if best is not None and lo >= upper:
                stop = "resolution reached"
                break
            closed = hi - lo <= tolerance * hi * (1.0 + 1e-9)
            if closed and (best is not None or lo <= 0.0):
                stop = cause
                break
            if closed:  # no LCGP plan yet: plan at the certificate itself
                s = lo
            elif guess is not None and lo < guess < hi:
                s = guess
            elif best is not None and hi - lo <= _PROBE_BRACKETS * tolerance * hi:
                # a narrow bracket: try just one resolution step above the plan in hand; a
                # failure there ends the search, a success lifts lo by at least that step
                s = lo / (1.0 - tolerance)
            else:
                s = _midpoint(lo, hi)
            guess = None
            if s in tried:  # nothing new to learn (a safeguard: the bracket always shrinks)
                stop = cause
                break
            tried.add(s)
            if self.deadline.expired():
                stop = "time limit"
                break
            result, within, timed_out = self.attempt(base, kind, s)
            if timed_out:
                stop = "time limit"
                break
            if result.success and within:
                achieved = strength(kind, base, result.trajectories)
                if best is None or achieved > lo:
                    best, lo = result, max(lo, achieved)
                if achieved < s:  # planned, yet the whole network misses s somewhere
                    limits.append((s, "infeasible above"))
                    hi, cause = min(hi, s), "infeasible above"
                if lo >= hi:  # a plan beyond earlier failures: the next one above is the limit
                    hi, cause = min(
                        ((b, c) for b, c in limits if b > lo), default=(upper, "resolution reached")
                    )
            else:
                if s <= lo:  # the certificate itself did not give an LCGP plan
                    stop = cause if result.success else "infeasible above"
                    break
                limits.append((s, "budget exceeded" if result.success else "infeasible above"))
                hi, cause = limits[-1]
        summary = {
            "reached": _reached_bound(kind, lo) if best is not None and lo > 0 else None,
            "achieved_strength": lo if best is not None else None,
            "start_goal_limit": bound_of(kind, upper) if upper > 0 else None,
            "lower_certificate": bound_of(kind, certificate) if certificate > 0 else None,
            "upper_end": bound_of(kind, hi) if hi > 0 else None,
            "stop_reason": stop,
        }
        return best, lo, summary


def plan_max_guarantee(
    scenario: Scenario,
    *,
    e_bound: float | str | None,
    a_bound: float | str | None,
    distance_budget: float | None,
    bound_tolerance: float,
    deadline: Deadline,
    order: Any,
    max_orderings: int,
    seed: int | None,
    objective: str,
    search: str,
    anchor_release: int | str,
) -> PlanResult:
    """LCGP at the largest ``"max"`` bound(s) within the budget (see the module docstring).

    ``e_bound`` / ``a_bound``: ``"max"`` to maximize, a number to fix, None for the
    scenario's. ``deadline`` covers the whole search.
    """
    t0 = time.perf_counter()
    original = scenario.constraints
    base = with_bounds(scenario, e_bound, a_bound)
    context = RoadmapContext.build(base)
    options: dict[str, Any] = dict(
        order=order, max_orderings=max_orderings, seed=seed, objective=objective, search=search
    )
    reference = plan_on_roadmap(  # A* holds no anchor
        "astar", base, context, enforce_lc=False, deadline=deadline, anchor_release=0, **options
    )
    ref_ad = _mean_distance(reference) if reference.success else None
    max_distance = (
        math.inf if distance_budget is None or ref_ad is None else distance_budget * ref_ad
    )
    run = _Search(context, {**options, "anchor_release": anchor_release}, deadline, max_distance)
    kinds = [k for k, v in (("e", e_bound), ("a", a_bound)) if v == "max"]
    best: PlanResult | None = None
    summaries: dict[str, Any] = {}
    current = base
    for kind in kinds:
        lo = 0.0
        if best is not None:
            lo = strength(kind, current, best.trajectories)
        elif reference.success and _meets(current, reference.trajectories):
            lo = strength(kind, current, reference.trajectories)
        wanted = original.e_bound if kind == "e" else original.a_bound
        guess = None
        if wanted is not None and (kind == "a" or wanted > 0):
            guess = float(wanted) if kind == "e" else (-1.0 / wanted if wanted < 0 else None)
        found, _, summary = run.maximize(current, kind, lo, best, guess, bound_tolerance)
        summaries[kind] = summary
        if found is None:
            best = None
            break
        best = found
        current = current.with_changes(
            constraints={
                "e_bound": current.constraints.e_bound,
                "a_bound": current.constraints.a_bound,
                "e_bound" if kind == "e" else "a_bound": summary["reached"],
            }
        )
        if summary["stop_reason"] == "time limit":
            break
    total = time.perf_counter() - t0
    info: dict[str, Any] = {
        "searched": kinds,
        "sequence": "E first, then A at the E bound reached" if len(kinds) == 2 else None,
        "reference": {
            "planner": "astar",
            "success": reference.success,
            "mean_path_length_m": round(ref_ad, 6) if ref_ad is not None else None,
            "planning_time_s": round(reference.timing["search"], 6),
        },
        "distance_budget": distance_budget,
        "max_mean_path_length_m": round(max_distance, 6) if math.isfinite(max_distance) else None,
        "bound_tolerance": bound_tolerance,
        "bounds": summaries,
        "bound_reached": {k: s["reached"] for k, s in summaries.items()},
        "stop_reason": next(
            (s["stop_reason"] for s in reversed(summaries.values()) if s), "time limit"
        ),
        "attempts": run.attempts,
    }
    timing = {"setup": context.setup_time, "search": total - context.setup_time, "total": total}
    if best is not None:
        return replace(
            best,
            scenario=current,
            timing=timing,
            info={**best.info, "max_guarantee": info},
        )
    # no plan within the budget: the last LCGP attempt (or the A* reference), as a failure
    last = run.last if run.last is not None else reference
    why = run.attempts[-1]["reason"] if run.attempts else "no bound could be tried"
    if info["stop_reason"] == "time limit":
        cause = FailureCause.TIME_LIMIT
    elif not last.success and last.cause is not None:
        cause = last.cause  # the last attempt failed: why it did
    else:
        cause = FailureCause.DISTANCE_BUDGET  # it planned, over the budget
    return replace(
        last,
        planner="lcgp",
        success=False,
        reason=f"no bound met within the distance budget: {why}",
        cause=cause,
        timing=timing,
        info={**last.info, "max_guarantee": info},
    )
