"""``lcgp plan``: plan a scenario with any registered planner into a plan directory.

The planner and its options come from the registry (``lcgp_gtsam.planning.registry``): the
common options have flags of their own (``OPTION_FLAGS``: only the flag's name is chosen
here; its help, default, limits and choices are read from the planners' ``OptionSpec``), and
every option of the chosen planner, a third-party planner's too, is reachable as
``-O NAME=VALUE``, parsed with its ``OptionSpec``. A flag left out means the chosen planner's
default; a flag the chosen planner does not take is an error naming the flag. ``lcgp plan
--help`` ends with the list of planners and their options; the registry is read only when the
help is printed.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path
from typing import Any

from lcgp_gtsam.cli.main import SCENARIO_HELP, command
from lcgp_gtsam.errors import InputError

#: Planner options with a flag of their own (option name -> flag).
OPTION_FLAGS = {
    "order": "--order",
    "anchor_release": "--anchor-release",
    "search": "--search",
    "objective": "--objective",
    "max_orderings": "--max-orderings",
    "seed": "--seed",
    "time_limit": "--time-limit",
    "e_bound": "--beta",
    "a_bound": "--alpha",
    "distance_budget": "--distance-budget",
    "bound_tolerance": "--bound-tolerance",
    "risk": "--risk",
    "crlb_max": "--crlb-max",
}

_PLANNER_LIST = "<the registered planners>"


def planner_listing(width: int = 96) -> str:
    """The registered planners with their options, for ``--help``, ``width`` columns wide."""
    from lcgp_gtsam.planning.registry import planners

    head = textwrap.fill(
        "planners (--planner NAME) and their options (a flag above, or -O NAME=VALUE; "
        "a list of robot names is comma-separated):",
        width,
    )
    specs = planners().values()
    return "\n\n".join([head, *(spec.help_text(indent="  ", width=width) for spec in specs)])


def flag_help(name: str) -> str:
    """The help of the flag of option ``name``, from the specs of the planners that take it:
    its help line, what it takes and its default (per planner where they differ)."""
    from lcgp_gtsam.planning.registry import planners

    taking = [(p.name, p.option(name)) for p in planners().values() if p.has_option(name)]
    if not taking:
        return "(no registered planner takes this option)"

    def per_planner(text: Any) -> str:
        """``text`` of each planner's spec, once when they all agree, else per planner."""
        values = [text(o) for _, o in taking]
        if len(set(values)) == 1:
            return values[0]
        return "; ".join(f"{n}: {v}" for (n, _), v in zip(taking, values, strict=True))

    who = ", ".join(n for n, _ in taking)
    helps = per_planner(lambda o: o.help)
    kind = per_planner(lambda o: o.kind())
    defaults = {repr(o.default) for _, o in taking}
    if len(defaults) == 1:
        default = f"default {taking[0][1].default!r}"
    else:
        default = "default " + ", ".join(f"{o.default!r} ({n})" for n, o in taking)
    return f"{who}: {helps} ({kind}; {default})"


def flag_metavar(name: str) -> str:
    """What the flag of option ``name`` takes, from its spec (the first planner's)."""
    from lcgp_gtsam.planning.registry import planners

    spec = next((p.option(name) for p in planners().values() if p.has_option(name)), None)
    if spec is None:
        return "VALUE"
    if spec.choices is not None:
        words = [str(c) for c in spec.choices]
    else:
        words = [{int: "N", float: "X", list: "NAMES", bool: "BOOL"}.get(spec.type, "VALUE")]
    words += list(spec.keywords)
    return "|".join(words)


class _PlanHelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Builds the planner listing and the option flags' help and metavars from the registry,
    only when the help is printed."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        if text == _PLANNER_LIST:
            text = planner_listing(max(width, 40))
        return super()._fill_text(text, width, indent)

    def _expand_help(self, action: argparse.Action) -> str:
        name = getattr(action, "planner_option", None)
        return flag_help(name) if name is not None else super()._expand_help(action)

    def _metavar_formatter(self, action: argparse.Action, default_metavar: str) -> Any:
        name = getattr(action, "planner_option", None)
        if name is not None and action.metavar is None:
            metavar = flag_metavar(name)
            return lambda size: (metavar,) * size if isinstance(size, int) else (metavar,)
        return super()._metavar_formatter(action, default_metavar)


def _plan_args(p: argparse.ArgumentParser) -> None:
    p.formatter_class = _PlanHelpFormatter
    p.epilog = _PLANNER_LIST
    p.add_argument("scenario", help=SCENARIO_HELP)
    p.add_argument(
        "--planner", default="lcgp", help="a registered planner (default lcgp; listed below)"
    )
    p.add_argument("--out", required=True, help="plan directory to write")
    p.add_argument(
        "--force",
        action="store_true",
        help="write into --out even when it holds files lcgp plan did not write (they are left; "
        "the plan's files and the old plan's results are replaced); without it such a folder "
        "is refused",
    )
    for name, flag in OPTION_FLAGS.items():
        # no argparse default: a flag left out is the chosen planner's default (plan() fills
        # it in from the spec), and a flag given is checked against that planner's spec
        action = p.add_argument(flag, dest=name, help="(from the planner registry)")
        action.planner_option = name  # type: ignore[attr-defined]
    p.add_argument(
        "--paper-rules",
        action="store_true",
        help="the paper's rules: file order and free anchors (anchor release 0); explicit "
        "options still override them",
    )
    p.add_argument(
        "-O",
        "--option",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="any option of the planner (repeatable), e.g. -O goal_bias=0.2",
    )


def planner_options(args: argparse.Namespace, spec: Any, scenario: Any) -> dict[str, Any]:
    """The planner options of parsed ``lcgp plan`` arguments, checked against ``spec``.

    Errors name the flag (``--search``) or the ``-O`` option (``-O goal_bias``).
    """
    from lcgp_gtsam.planning.prioritized import check_order

    options: dict[str, Any] = {}
    given_as: dict[str, str] = {}
    for name, flag in OPTION_FLAGS.items():
        text = getattr(args, name, None)
        if text is not None:
            options[name] = spec.option(name, flag).parse(text, flag)
            given_as[name] = flag
    for item in args.option:
        key, sep, text = item.partition("=")
        name = key.strip().replace("-", "_")
        if not sep or not name:
            raise InputError("-O", f"expected NAME=VALUE, got {item!r}")
        field = f"-O {name}"
        if name in given_as:
            raise InputError(field, f"given twice (also as {given_as[name]})")
        options[name] = spec.option(name, field).parse(text, field)
        given_as[name] = field
    order = options.get("order")
    if isinstance(order, list):
        check_order(scenario, order, given_as["order"])
    if args.paper_rules:
        options["rules"] = "paper"
    return options


def scenario_text(source: str) -> str | None:
    """The text of the scenario named on the command line (a file or a bundled name)."""
    from lcgp_gtsam.model.bundled import find_bundled

    path = Path(source)
    if path.is_file():
        return path.read_text(encoding="utf-8")
    bundled = find_bundled(source)
    return bundled.read_text(encoding="utf-8") if bundled is not None else None


def max_guarantee_line(info: dict[str, Any]) -> str:
    """One line on a maximal-guarantee search: the bounds reached, attempts, why it stopped."""
    names = {"e": "beta", "a": "alpha"}
    reached = ", ".join(f"{names[k]} {v}" for k, v in info["bound_reached"].items())
    return (
        f"max guarantee: {reached or 'no bound'} reached after {len(info['attempts'])} "
        f"attempt(s) ({info['stop_reason']}; budget {info['distance_budget']} x A* "
        f"{info['reference']['mean_path_length_m']} m)"
    )


@command(
    "plan", "plan trajectories and write DIR/{trajectories.csv,plan.json,scenario.yaml}", _plan_args
)
def cmd_plan(args: argparse.Namespace) -> int:
    from lcgp_gtsam.io.plan_dir import check_plan_target, plan_lock
    from lcgp_gtsam.model.scenario import load_scenario
    from lcgp_gtsam.planning import get_planner

    spec = get_planner(args.planner, field="--planner")
    scn = load_scenario(args.scenario)
    options = planner_options(args, spec, scn)
    out = Path(args.out)
    with plan_lock(out, "--out"):  # from before planning: a second writer is refused at once
        try:
            check_plan_target(out, force=args.force)
        except InputError as exc:
            named = exc.problem.startswith(str(out))  # the message names the folder already
            raise InputError("--out", exc.problem if named else f"{out}: {exc.problem}") from None
        return _plan_into(args, spec, scn, options)


def _plan_into(args: argparse.Namespace, spec: Any, scn: Any, options: dict[str, Any]) -> int:
    """Plan and write the plan folder (under its lock), then print the outcome."""
    from lcgp_gtsam.io.plan_dir import stale_results, write_plan
    from lcgp_gtsam.planning import plan

    try:
        result = plan(scn, spec.name, **options)
    except InputError as exc:
        if exc.field in OPTION_FLAGS:  # name the flag the user typed, not the option
            raise InputError(OPTION_FLAGS[exc.field], exc.problem) from None
        raise
    stale = stale_results(args.out)
    # a bound option changes the constraints: the folder's scenario.yaml carries the planned ones
    same = result.scenario.constraints == scn.constraints
    out = write_plan(
        args.out, result, scenario_text(args.scenario) if same else None, force=args.force
    )
    if stale:
        print(
            f"note: removed {', '.join(stale)} from {out}/ (results of the plan it replaced)",
            file=sys.stderr,
        )
    print(result.summary())
    if result.info.get("max_guarantee"):
        print(max_guarantee_line(result.info["max_guarantee"]))
    if result.info.get("min_risk"):
        mr = result.info["min_risk"]
        print(
            f"min risk: delta {mr['delta_reached']} reached after {len(mr['attempts'])} "
            f"attempt(s) ({mr['stop_reason']}; budget {mr['distance_budget']} x A* "
            f"{mr['reference']['mean_path_length_m']} m)"
        )
    cert = result.info.get("risk", {}).get("certificate")
    if cert is not None:
        print(risk_line(result.info["risk"]))
    if result.success:
        lam = result.lambda_min
        if lam is not None and len(lam):
            print(
                f"min lambda_min {max(float(lam.min()), 0.0):.4f} (bound "
                f"{result.scenario.constraints.e_bound}); wrote {out}/"
            )
        else:
            print(f"wrote {out}/")
        return 0
    infeasible = result.info.get("infeasible")
    if infeasible:  # proven before any ordering was tried (planning/feasibility.py)
        if all(r["blocks"] == "lc" for r in infeasible):
            print("only LCGP is blocked: the baselines (--planner astar, ...) ignore the LC")
        print(f"no ordering tried; wrote {out}/ (no robot planned)")
        return 1
    print(f"wrote the partial plan to {out}/")
    return 1


def risk_line(risk: dict[str, Any]) -> str:
    """One line on a risk-bounded plan: its certified bound and the executing team assumed."""
    team = f"{risk['estimator']} estimator, {risk['controller']} controller"
    if risk["controller"] == "tracking":
        team += f" (gain {risk['gain']:g})"
    if risk.get("odometry_sigma") is not None:
        team += f", odometry {risk['odometry_sigma']:g} m"
    if risk.get("start_sigma"):
        team += f", start deviation sd {risk['start_sigma']:g} m"
    bound = risk["certificate"]["bound"]
    shown = "unbounded" if bound is None else f"<= {bound:.3g}"
    return (
        f"risk: certified P(any collision or intrusion) {shown} (delta {risk['delta']:g}; "
        f"{team}, motion noise {risk['motion_noise']:g} m)"
    )
