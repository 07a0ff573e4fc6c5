"""``lcgp study GRID --out DIR``: run a study grid (scenarios x planners x settings x seeds)."""

from __future__ import annotations

import argparse
import sys

from lcgp_gtsam.cli.main import command
from lcgp_gtsam.errors import InputError


def _study_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "grid", help="study grid YAML file, or a bundled study (beta-sweep); see docs/studies.md"
    )
    p.add_argument("--out", required=True, help="output folder (study.csv, summary.json, ...)")
    p.add_argument(
        "--workers", type=int, default=1, help="local worker processes, one plan each (default 1)"
    )
    p.add_argument(
        "--dask", metavar="ADDRESS", help="run on a Dask cluster, e.g. tcp://127.0.0.1:8786"
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="read back the points already finished in --out (same fingerprint) instead of "
        "computing them again",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="write into --out even when it holds files lcgp study did not write (they are "
        "left, or replaced where the names match); without it such a folder is refused",
    )


@command("study", "run a study grid: plan, check and evaluate every grid point", _study_args)
def cmd_study(args: argparse.Namespace) -> int:
    from lcgp_gtsam.study import load_grid, run_study

    if args.workers < 1:
        raise InputError("--workers", f"must be at least 1, got {args.workers}")
    if args.dask is not None and args.workers != 1:
        raise InputError("--workers", "give --workers or --dask, not both")
    grid = load_grid(args.grid)
    try:
        result = run_study(
            grid,
            args.out,
            workers=args.workers,
            dask=args.dask,
            resume=args.resume,
            progress=args.progress,
            force=args.force,
            command=["lcgp", *sys.argv[1:]] if sys.argv else None,
        )
    except InputError as exc:
        if exc.field in ("dask", "out", "workers"):  # name the option the user typed
            raise InputError(f"--{exc.field}", exc.problem) from None
        raise
    table = result.table
    ok = int(table["success"].sum()) if len(table) else 0
    print(
        f"wrote {result.out}/study.csv: {len(table)} points ({ok} planned, "
        f"{result.computed_points} computed, {result.reused_points} reused) "
        f"in {result.elapsed:.0f} s"
    )
    return 0
