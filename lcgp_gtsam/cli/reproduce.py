"""``lcgp reproduce``: the paper's Table I and figures from one command."""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Callable
from typing import Any

from lcgp_gtsam.cli.main import command
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.report.style import FIGURE_FORMATS, STYLES

#: Bounds of the trade-off study when neither --tradeoff-bounds nor its old name is given.
DEFAULT_TRADEOFF_BOUNDS = "0,0.1,0.25,0.5,1,2,4,8"


def _int_list(text: str, flag: str) -> list[int]:
    try:
        return [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(flag, f"expected comma-separated integers, got {text!r}") from None


def _float_list(text: str, flag: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(flag, f"expected comma-separated numbers, got {text!r}") from None


def _release(text: str) -> int | str:
    """An --anchor-release value, parsed with LCGP's own option."""
    from lcgp_gtsam.planning import get_planner

    value: int | str = get_planner("lcgp").option("anchor_release").parse(text, "--anchor-release")
    return value


class _DeprecatedAlias(argparse.Action):
    """Stores like the option it stands for and remembers that the old name was used."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        setattr(namespace, self.dest, values)
        namespace.deprecated_flags = [*getattr(namespace, "deprecated_flags", []), option_string]


def _reproduce_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="results", help="output directory (default: results)")
    p.add_argument(
        "--trials",
        type=int,
        default=20,
        help="Monte Carlo trials per plan (default 20; the full study uses 100)",
    )
    p.add_argument(
        "--paper-trials",
        type=int,
        help="trials of the paper's metric variant (default trials // 4)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        help="local worker processes for the plans and the Monte Carlo trials (default 1: "
        "plans one after the other, their times measured without other work beside them)",
    )
    p.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="run the plans and the trials on a Dask cluster, e.g. tcp://127.0.0.1:8786 "
        "(the same table, planning times aside)",
    )
    p.add_argument("--cases", default="1,2,3,4,5", help="comma-separated case numbers")
    p.add_argument(
        "--planners",
        help="comma-separated planner names (default: every registered planner; "
        "see `lcgp plan --help`)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-orderings", type=int, default=10)
    p.add_argument(
        "--order",
        choices=["file", "auto"],
        help="initial planning order of the prioritized planners: localizable_order "
        "(auto, default) or file order (the paper's rule)",
    )
    p.add_argument(
        "--anchor-release",
        help="LCGP anchors wait k timesteps at their start ('auto', default; 0 = "
        "the paper's unconstrained anchors)",
    )
    p.add_argument(
        "--paper-rules",
        action="store_true",
        help="the paper's rules: file order and free anchors (anchor release 0); "
        "--order and --anchor-release still override them",
    )
    p.add_argument(
        "--tradeoff-bounds",
        default=DEFAULT_TRADEOFF_BOUNDS,
        help="E-optimality bounds of the case-3 trade-off study ('' to skip)",
    )
    p.add_argument(
        "--sweep-bounds",
        dest="tradeoff_bounds",
        default=argparse.SUPPRESS,
        action=_DeprecatedAlias,
        help=argparse.SUPPRESS,
    )
    p.add_argument("--no-figures", action="store_true")
    p.add_argument(
        "--style",
        choices=tuple(STYLES),
        default="screen",
        help="figures for the screen (PNG, default) or a paper (serif, column width, PDF)",
    )
    p.add_argument(
        "--format",
        choices=FIGURE_FORMATS,
        help="file type of the figures (default png; pdf with --style paper); the animation "
        "is a GIF",
    )
    p.add_argument(
        "--solver",
        choices=("gtsam", "batched"),
        default="gtsam",
        help="Monte Carlo MAP solver: gtsam (the reference, default) or batched (compiled, faster)",
    )
    p.add_argument(
        "--resume", action="store_true", help="reuse the plans and finished trials already in --out"
    )
    p.add_argument(
        "--scenarios", help="folder of the case files (default: the bundled paper cases)"
    )


@command(
    "reproduce",
    "plan, check and evaluate the paper's five cases: Table I and figures",
    _reproduce_args,
)
def cmd_reproduce(args: argparse.Namespace) -> int:
    for flag in getattr(args, "deprecated_flags", []):
        warnings.warn(f"{flag} is deprecated; use --tradeoff-bounds", FutureWarning, stacklevel=1)
    if args.workers < 1:
        raise InputError("--workers", f"must be at least 1, got {args.workers}")
    planners = [p.strip() for p in args.planners.split(",") if p.strip()] if args.planners else None
    bounds = _float_list(args.tradeoff_bounds, "--tradeoff-bounds") if args.tradeoff_bounds else []
    try:
        result = _run(args, planners, bounds)
    except InputError as exc:
        if exc.field == "dask":  # name the option the user typed
            raise InputError("--dask", exc.problem) from None
        raise
    print(
        f"wrote {result.out}/table1.md, table1.csv"
        + (", tradeoff.csv" if result.tradeoff is not None else "")
        + f" and {len(result.figures)} figures in {result.elapsed:.0f} s"
    )
    lcgp = result.table[result.table["planner"] == "lcgp"]
    bad = lcgp[lcgp["lc_violating_timesteps"] > 0]
    if len(bad):
        print(f"warning: LCGP violates the LC in case(s) {', '.join(map(str, bad['case']))}")
    return 0


def _run(args: argparse.Namespace, planners: list[str] | None, bounds: list[float]) -> Any:
    from lcgp_gtsam.report.paper_reproduction import reproduce

    return reproduce(
        args.out,
        cases=_int_list(args.cases, "--cases"),
        planners=planners,
        trials=args.trials,
        paper_trials=args.paper_trials,
        seed=args.seed,
        workers=args.workers,
        dask_address=args.dask,
        scenario_dir=args.scenarios,
        tradeoff=bounds,
        figures=not args.no_figures,
        max_orderings=args.max_orderings,
        order=args.order,
        anchor_release=None if args.anchor_release is None else _release(args.anchor_release),
        rules="paper" if args.paper_rules else "default",
        resume=args.resume,
        solver=args.solver,
        figure_style=args.style,
        figure_format=args.format,
        log=_progress_log(args.quiet),
    )


def _progress_log(quiet: bool) -> Callable[[str], None]:
    """One line per finished row on stderr (results go to stdout); nothing with -q."""
    if quiet:
        return lambda line: None
    return lambda line: print(line, file=sys.stderr, flush=True)
