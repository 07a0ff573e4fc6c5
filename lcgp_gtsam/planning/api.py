"""``plan(scenario, planner=...)``: one entry point for LCGP and every baseline.

The planners and their options live in the registry (``planning.registry``): ``plan`` looks the
planner up, checks every option against its ``OptionSpec`` (an unknown name, a wrong type or a
value outside the choices is an ``InputError`` naming the option), fills in the defaults,
applies a preset (``rules="paper"``) and runs it. Every planner returns a ``PlanResult`` with
the same fields and timing split, so results are comparable like for like; the options it ran
with are recorded in ``PlanResult.info`` (and so in ``plan.json``). The guarantee profiles of
the plan (``lambda_min`` and the predicted ``crlb`` per timestep) are filled in afterwards for
every planner that did not compute them, outside the timed planning.

``plan.__doc__`` (``help(plan)``) lists every registered planner with its options, read from
the registry when it is asked for, so third-party planners appear too.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Generic, ParamSpec, TypeVar

from lcgp_gtsam._blas_threads import single_threaded_blas
from lcgp_gtsam.errors import InputError, LCGPError
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.planning.feasibility import check_feasibility, infeasible_result
from lcgp_gtsam.planning.registry import ENTRY_POINT_GROUP, RULES, get_planner, planners
from lcgp_gtsam.planning.registry import rules_preset as _rules_preset
from lcgp_gtsam.planning.result import PlanResult, guarantee_profiles
from lcgp_gtsam.planning.risk import recorded_options, risk_settings
from lcgp_gtsam.planning.roadmap_search.planner import RoadmapContext
from lcgp_gtsam.planning.warmup import warm_up

_P = ParamSpec("_P")
_R = TypeVar("_R")


def _plan(scenario: Scenario, planner: str = "lcgp", **options: Any) -> PlanResult:
    if not isinstance(scenario, Scenario):  # the options are checked by their specs
        raise InputError(
            "scenario",
            f"expected a Scenario (load_scenario or Scenario.from_dict), "
            f"got {type(scenario).__name__}",
        )
    spec = get_planner(planner)
    rules = options.pop("rules", "default")
    preset = {k: v for k, v in _rules_preset(rules).items() if spec.has_option(k)}
    values = spec.resolve({**preset, **options})
    if values.get("seed", 0) is None and spec.has_option("seed"):
        values["seed"] = scenario.seed  # what None means, recorded as the value used
    warm_up()  # compile the kernels outside the timed planning
    with single_threaded_blas():  # small matrices: see lcgp_gtsam._blas_threads
        # proven infeasibility (planning/feasibility.py) fails at once: no ordering can help
        t0 = time.perf_counter()
        constrained = _as_constrained(scenario, values)
        shared: dict[str, Any] = {}
        if spec.motion == "roadmap":  # the planner then reuses this world and roadmap
            context = RoadmapContext.shared(constrained)
            shared = {"world": context.world, "roadmap": context.roadmap}
        risk = risk_settings(values) if spec.has_option("risk") else None
        report = check_feasibility(constrained, planner=spec.name, risk=risk, **shared)
        if report.blocking(spec.name, spec.motion):
            elapsed = time.perf_counter() - t0
            result = infeasible_result(constrained, spec.name, report, elapsed)
        else:
            result = spec.function(scenario, **values)
        if not isinstance(result, PlanResult):
            raise LCGPError(
                f"planner {spec.name} returned {type(result).__name__}, not a PlanResult"
            )
        if result.lambda_min is None or result.crlb is None:  # outside the timed planning
            lam, crlb = guarantee_profiles(result.scenario, result.trajectories, result.planned)
            result.lambda_min = lam if result.lambda_min is None else result.lambda_min
            result.crlb = crlb if result.crlb is None else result.crlb
    result.info = {**result.info, "rules": rules, "options": recorded_options(values)}
    return result


def _as_constrained(scenario: Scenario, values: dict[str, Any]) -> Scenario:
    """The scenario with the bounds the planner is asked to meet: numeric ``e_bound`` /
    ``a_bound`` options replace the scenario's, a ``"max"`` bound is searched for (none)."""
    if values.get("e_bound") is None and values.get("a_bound") is None:
        return scenario
    from lcgp_gtsam.planning.roadmap_search.planner import with_bounds

    return with_bounds(scenario, values.get("e_bound"), values.get("a_bound"))


_INTRO = """Plan trajectories for every robot of ``scenario`` with the named planner.

``options`` are the planner's own, listed below with their types and defaults; an option the
planner does not take, a value of the wrong type or outside its choices raises ``InputError``
naming the option. ``rules`` selects a preset applied before the given options (which
override it), to the planners that take them: {rules}. ``time_limit`` (seconds, every
ordering included) is the one planning budget of every built-in planner: when it runs out the
plan fails and its reason says so. The options used are recorded in ``PlanResult.info``
(``"rules"``, ``"options"``).

Planners (``lcgp_gtsam.planning.planners()``; third-party planners register under the
entry-point group ``{group}``):

"""


def plan_docstring() -> str:
    """``plan``'s docstring: the introduction and every registered planner with its options."""
    rules = "; ".join(
        f"{name!r} ({', '.join(f'{k}={v!r}' for k, v in preset.items()) or 'the defaults'})"
        for name, preset in RULES.items()
    )
    body = "\n\n".join(spec.help_text(indent="    ") for spec in planners().values())
    return _INTRO.format(rules=rules, group=ENTRY_POINT_GROUP) + body + "\n"


class _Documented(Generic[_P, _R]):
    """A function whose docstring is computed when asked for (the registry may grow).

    ``__get__`` makes ``help()`` and ``inspect`` treat it as a routine, with the wrapped
    function's signature.
    """

    def __init__(self, fn: Callable[_P, _R], doc: Callable[[], str]) -> None:
        self.__wrapped__ = fn
        self.__name__ = "plan"
        self.__qualname__ = "plan"
        self.__module__ = fn.__module__
        self._doc = doc

    @property
    def __doc__(self) -> str:  # type: ignore[override]
        return self._doc()

    def __call__(self, *args: _P.args, **kwargs: _P.kwargs) -> _R:
        return self.__wrapped__(*args, **kwargs)

    def __get__(self, obj: object, owner: type | None = None) -> _Documented[_P, _R]:
        return self

    def __repr__(self) -> str:
        return f"<function {self.__module__}.plan>"


_plan.__name__ = _plan.__qualname__ = "plan"
plan = _Documented(_plan, plan_docstring)
