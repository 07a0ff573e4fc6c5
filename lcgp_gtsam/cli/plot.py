"""``lcgp plot``: the figures of a plan directory (and of its evaluation, when there is one).

    lcgp plot PLAN_DIR [-o OUT_DIR] [--format png|pdf|svg]

writes into OUT_DIR (default PLAN_DIR/figures):

    snapshots.FMT      the plan at a few timesteps, range edges coloured by the LC
    lambda_min.FMT     lambda_min(F) over time with the E-optimality bound
    errors.FMT         (with PLAN_DIR/evaluation) mean error per timestep, its 95% CI, the CRLB
    robot_errors.FMT   (with PLAN_DIR/evaluation) each robot's mean error per timestep

The figures come from :mod:`lcgp_gtsam.report.figures`, the same functions as in Python. A new
OUT_DIR is written as a temporary folder beside it and renamed when complete; into an existing
folder every file is written under a temporary name and renamed, so no file is ever half written.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from lcgp_gtsam.cli.main import command
from lcgp_gtsam.errors import InputError

logger = logging.getLogger(__name__)

PLOT_FORMATS = ("png", "pdf", "svg")
EVALUATION = "evaluation"


def load_plan(plan_dir: str) -> tuple[Any, Any, dict[str, Any]]:
    """(scenario, trajectories, plan.json) of a plan directory; warns about a failed plan."""
    from lcgp_gtsam.io.plan_dir import load_plan_dir

    scenario, traj, meta = load_plan_dir(plan_dir)
    if meta.get("success") is False:
        reason = meta.get("reason") or "no reason given"
        logger.warning("%s holds a failed plan (%s); drawing what it has", plan_dir, reason)
    logger.info(
        "%s: %s, %d robots, %d timesteps",
        plan_dir,
        scenario.name,
        traj.shape[0],
        traj.shape[1],
    )
    return scenario, traj, meta


def _read_csv(path: Path, columns: list[str]) -> Any:
    import pandas as pd

    try:
        frame = pd.read_csv(path, usecols=lambda c: c in columns)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise InputError(str(path), f"not a readable CSV ({str(exc).splitlines()[0]})") from None
    return frame


@contextlib.contextmanager
def output_folder(out: Path) -> Iterator[Path]:
    """The folder to write into: a temporary one renamed to ``out`` on success if ``out`` is new.

    An existing ``out`` is written into directly (every file is itself written atomically).
    On an exception a temporary folder is removed and ``out`` is left as it was.
    """
    if out.exists():
        if not out.is_dir():
            raise InputError("--output", f"{out} exists and is not a folder")
        yield out
        return
    from lcgp_gtsam.report.canvas import temporary_name

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_name(out)
    tmp.mkdir()
    try:
        yield tmp
        os.rename(tmp, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _plot_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("plan_dir", metavar="PLAN_DIR", help="plan directory, as `lcgp plan` writes")
    p.add_argument(
        "-o",
        "--output",
        metavar="OUT_DIR",
        help="folder for the figures (default PLAN_DIR/figures)",
    )
    p.add_argument(
        "--format", choices=PLOT_FORMATS, default="png", help="image format (default png)"
    )


@command(
    "plot",
    "figures of a plan directory: snapshots, lambda_min, and the evaluation's errors",
    _plot_args,
)
def cmd_plot(args: argparse.Namespace) -> int:
    from lcgp_gtsam.report import figures

    scenario, traj, meta = load_plan(args.plan_dir)
    plan_dir = Path(args.plan_dir)
    out = Path(args.output) if args.output else plan_dir / "figures"
    label = f"{figures.planner_label(str(meta.get('planner', 'plan')))}, {scenario.name}"
    planner = str(meta.get("planner", "plan"))
    fmt = args.format

    evaluation = plan_dir / EVALUATION
    timesteps = errors = None
    if evaluation.is_dir():
        ts_file, err_file = evaluation / "timesteps.csv", evaluation / "errors.csv"
        if ts_file.is_file():
            timesteps = _read_csv(ts_file, ["t", "mean_error", "ci95", "crlb", "lc_ok"])
        else:
            logger.warning("%s has no timesteps.csv (unfinished?); no error plots", evaluation)
        if err_file.is_file():
            errors = _read_csv(err_file, ["t", "robot", "error"])

    written: list[str] = []
    with output_folder(out) as folder:

        def name(stem: str) -> Path:
            written.append(f"{stem}.{fmt}")
            return folder / f"{stem}.{fmt}"

        logger.info("drawing the snapshots")
        figures.snapshots(scenario, traj, title=label, path=name("snapshots"))
        logger.info("drawing lambda_min")
        lam = figures.lambda_min_series(scenario, traj)
        figures.lambda_min_plot(
            {planner: lam},
            scenario.constraints.e_bound,
            title=scenario.name,
            path=name("lambda_min"),
        )
        for stem, frame, draw, source in (
            ("errors", timesteps, figures.error_plot, "timesteps.csv"),
            ("robot_errors", errors, figures.robot_error_plot, "errors.csv"),
        ):
            if frame is None:
                continue
            logger.info("drawing %s from %s", stem, source)
            try:
                draw(frame, title=label, path=name(stem))
            except InputError as exc:  # name the file, not the parameter
                raise InputError(str(evaluation / source), exc.problem) from None
    for file in written:
        print(f"wrote {out / file}")
    return 0
