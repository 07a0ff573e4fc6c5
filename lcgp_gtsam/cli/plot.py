"""``lcgp plot``: the figures of a plan directory (and of its evaluation, when there is one),
of an evaluation folder inside a plan directory, or of a localization folder.

    lcgp plot PLAN_DIR [-o OUT_DIR] [--format png|pdf|svg] [--style screen|paper]
    lcgp plot PLAN_DIR/evaluation [-o OUT_DIR] [--format png|pdf|svg] [--style screen|paper]
    lcgp plot LOCALIZE_DIR [--scenario S] [-o OUT_DIR] [--format png|pdf|svg] [--style ...]
    lcgp plot EXEC_DIR [--run K] [-o OUT_DIR] [--format png|pdf|svg] [--style ...]

writes into OUT_DIR (default PLAN_DIR/figures):

    snapshots.FMT      the plan at a few timesteps, range edges coloured by the LC
    lambda_min.FMT     lambda_min(F) over time with the E-optimality bound
    errors.FMT         (with PLAN_DIR/evaluation) mean error per timestep, its 95% CI, the CRLB
    robot_errors.FMT   (with PLAN_DIR/evaluation) each robot's mean error per timestep
    localization.FMT   (a localize result folder, with estimates.csv) estimated and true
                       trajectories with 2-sigma covariance ellipses
    execution_runK.FMT (an execution folder, `lcgp execute`) planned against executed tracks
                       of run K with its collisions, intrusions and LC violations marked

``--style paper`` draws the figures for a paper (serif fonts, one or two columns wide;
:mod:`lcgp_gtsam.report.style`) and writes them as PDF unless ``--format`` says otherwise.

A localization folder (``lcgp localize``, of a range log or of a bundled dataset) is drawn in
its scenario: ``--scenario``, else LOCALIZE_DIR/scenario.yaml, else (a folder written before it
kept one) the ``scenario`` recorded in LOCALIZE_DIR/summary.json. Other folders (a study, an
export, a range log) are refused in one line naming the kinds plot takes.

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
from lcgp_gtsam.report.style import FIGURE_FORMATS, STYLES

logger = logging.getLogger(__name__)

PLOT_FORMATS = FIGURE_FORMATS
#: The figure styles (:data:`lcgp_gtsam.report.style.STYLES`).
FIGURE_STYLES = tuple(STYLES)


def image_format(args: argparse.Namespace) -> str:
    """``--format``, else the file type of ``--style``."""
    if args.format:
        return str(args.format)
    from lcgp_gtsam.report.style import get_style

    return get_style(args.style, "--style").image_format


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


def check_figures_target(out: Path, force: bool) -> None:
    """Refuse an output folder holding files ``lcgp plot`` did not write (a user's own
    snapshots.png: any file its manifest does not list), unless ``force``."""
    from lcgp_gtsam.io import folders
    from lcgp_gtsam.io.figures_dir import MANIFEST, manifest_files
    from lcgp_gtsam.io.output_check import check_output_folder

    check_output_folder(
        out,
        command="lcgp plot",
        field="--output",
        own={MANIFEST, *(manifest_files(out) or [])},
        written_by_us=lambda d: manifest_files(d) is not None,
        force=force,
        kind_of=folders.folder_kind,
    )


@contextlib.contextmanager
def output_folder(out: Path, force: bool = False) -> Iterator[tuple[Path, list[str]]]:
    """The folder to write into, and the list to append the names of the files written to.

    ``out`` is checked first (:func:`check_figures_target`). A new ``out`` is a temporary
    folder renamed to ``out`` on success; an existing one is written into directly, under its
    lock (every file is itself written atomically). Either way the manifest
    (:mod:`lcgp_gtsam.io.figures_dir`) lists every file written there. On an exception a
    temporary folder is removed and ``out`` is left as it was.
    """
    from lcgp_gtsam._atomic import FolderLock
    from lcgp_gtsam.io.figures_dir import record_written

    check_figures_target(out, force)
    written: list[str] = []
    if out.exists():
        with FolderLock(out, field="--output"):
            check_figures_target(out, force)  # again, now that no one else writes there
            yield out, written
            record_written(out, written)
        return
    from lcgp_gtsam.report.canvas import temporary_name

    out.parent.mkdir(parents=True, exist_ok=True)
    with FolderLock.beside(out, field="--output"):  # the lock of a folder not there yet
        tmp = temporary_name(out)
        tmp.mkdir()
        try:
            yield tmp, written
            record_written(tmp, written)
            if out.exists():
                raise InputError("--output", f"{out} was created by another process meanwhile")
            os.rename(tmp, out)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)


def _plot_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "plan_dir",
        metavar="PLAN_DIR",
        help="plan directory (lcgp plan), its evaluation folder, or a localization folder "
        "(lcgp localize)",
    )
    p.add_argument(
        "-o",
        "--output",
        metavar="OUT_DIR",
        help="folder for the figures (default PLAN_DIR/figures)",
    )
    p.add_argument(
        "--format",
        choices=PLOT_FORMATS,
        help="image format (default png; pdf with --style paper)",
    )
    p.add_argument(
        "--style",
        choices=FIGURE_STYLES,
        default="screen",
        help="screen: PNGs for looking at (default); paper: serif fonts at a paper's column "
        "width, vector PDF",
    )
    p.add_argument(
        "--scenario",
        help="scenario of a localize result folder that holds no scenario.yaml "
        "(file or bundled name)",
    )
    p.add_argument(
        "--run",
        metavar="K",
        help="the run drawn from an execution folder (`lcgp execute`; default 0)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="write into OUT_DIR even when it holds files lcgp plot did not write (figures of "
        "the same names are replaced); without it such a folder is refused",
    )


@command(
    "plot",
    "figures of a plan directory (snapshots, lambda_min, the evaluation's errors) or of a "
    "localize result folder (estimates with covariance ellipses)",
    _plot_args,
)
def cmd_plot(args: argparse.Namespace) -> int:
    from lcgp_gtsam.io import folders
    from lcgp_gtsam.io.evaluation_dir import (
        ERRORS,
        EVALUATION,
        TIMESTEPS,
        is_evaluation_dir,
        read_evaluation,
    )
    from lcgp_gtsam.io.plan_dir import FIGURES
    from lcgp_gtsam.report import figures

    accepted = (folders.PLAN, folders.EVALUATION, folders.LOCALIZATION, folders.EXECUTION)
    kind = folders.require_kind(args.plan_dir, accepted, "lcgp plot")
    if kind == folders.EXECUTION:
        return plot_execution(args)
    if args.run is not None:
        raise InputError("--run", "is for an execution folder (`lcgp execute`)")
    if kind == folders.LOCALIZATION:
        return plot_localization(args)
    if args.scenario is not None:
        raise InputError("--scenario", "is for a localization folder; a plan holds its own")
    plan_dir = Path(args.plan_dir)
    evaluation = plan_dir / EVALUATION
    if kind == folders.EVALUATION:  # drawn with the plan it evaluated
        evaluation, plan_dir = plan_dir, plan_dir.parent
    scenario, traj, meta = load_plan(str(plan_dir))
    out = Path(args.output) if args.output else plan_dir / FIGURES
    label = f"{figures.planner_label(str(meta.get('planner', 'plan')))}, {scenario.name}"
    planner = str(meta.get("planner", "plan"))
    fmt = image_format(args)

    timesteps = errors = None
    trials = None
    if evaluation.is_dir() and is_evaluation_dir(evaluation):
        ev = read_evaluation(evaluation)
        if _of_this_plan(ev.summary, plan_dir, scenario, meta, evaluation, kind):
            timesteps, errors = ev.timesteps, ev.errors
            if isinstance(ev.summary.get("trials"), int):
                trials = int(ev.summary["trials"])
            if timesteps is None:
                logger.warning("%s has no %s (unfinished?); no error plots", evaluation, TIMESTEPS)

    from lcgp_gtsam.report.style import use_style

    with output_folder(out, args.force) as (folder, written), use_style(args.style):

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
        for stem, frame, draw, source, extra in (
            ("errors", timesteps, figures.error_plot, TIMESTEPS, {"trials": trials}),
            ("robot_errors", errors, figures.robot_error_plot, ERRORS, {"scenario": scenario}),
        ):
            if frame is None:
                continue
            logger.info("drawing %s from %s", stem, source)
            try:
                draw(frame, title=label, path=name(stem), **extra)
            except InputError as exc:  # name the file, not the parameter
                raise InputError(str(evaluation / source), exc.problem) from None
    for file in written:
        print(f"wrote {out / file}")
    from lcgp_gtsam.io.figures_dir import forget_figures

    if timesteps is None:  # error figures of an earlier evaluation would now be stale
        for file in forget_figures(out, [f"errors.{fmt}", f"robot_errors.{fmt}"]):
            print(f"removed {out / file} (no evaluation of this plan to draw it from)")
    return 0


def _of_this_plan(
    summary: dict[str, Any],
    plan_dir: Path,
    scenario: Any,
    meta: dict[str, Any],
    evaluation: Path,
    kind: str,
) -> bool:
    """Whether an evaluation is of the plan the folder holds now (its ``plan_fingerprint`` is
    one of :func:`lcgp_gtsam.io.plan_dir.plan_identities`). An evaluation of another plan (the
    plan was edited or replaced since) is refused when it was named, else left out with a
    warning, so that its errors are never drawn beside another plan."""
    from lcgp_gtsam.io import folders
    from lcgp_gtsam.io.evaluation_dir import ERRORS
    from lcgp_gtsam.io.plan_dir import plan_identities

    if not summary and not (evaluation / ERRORS).is_file():
        return True  # an unfinished run: only its chunk files, nothing to draw
    recorded = summary.get("plan_fingerprint")
    if isinstance(recorded, str) and recorded in plan_identities(plan_dir, scenario, meta):
        return True
    why = (
        f"its plan_fingerprint is not the one of {plan_dir}'s files (the plan changed since)"
        if isinstance(recorded, str)
        else "it records no plan_fingerprint"
    )
    if kind == folders.EVALUATION:
        raise InputError(
            str(evaluation), f"is not an evaluation of this plan: {why}; run lcgp evaluate again"
        )
    logger.warning("%s is left out: %s; run lcgp evaluate again", evaluation, why)
    return False


# -- execution folders -------------------------------------------------------------------------


def execution_run(folder: Any, text: str | None) -> int:
    """``--run``: a run of the execution folder (default: its first)."""
    runs = folder.run_ids()
    if text is None:
        return runs[0]
    try:
        run = int(text)
    except ValueError:
        raise InputError("--run", f"expected an integer, got {text!r}") from None
    if run not in runs:
        raise InputError(
            "--run", f"no run {run} in {folder.directory} (runs {runs[0]}..{runs[-1]})"
        )
    return run


def plot_execution(args: argparse.Namespace) -> int:
    """``lcgp plot`` of an execution folder: figures/execution_run<K>.FMT."""
    from lcgp_gtsam.io.execution_dir import read_execution
    from lcgp_gtsam.io.plan_dir import FIGURES
    from lcgp_gtsam.report.execution_figure import execution_figure

    if args.scenario is not None:
        raise InputError(
            "--scenario", "is for a localize result folder; an execution holds its own"
        )
    folder = read_execution(args.plan_dir)
    run = execution_run(folder, args.run)
    out = Path(args.output) if args.output else Path(args.plan_dir) / FIGURES
    name = f"execution_run{run}.{image_format(args)}"
    from lcgp_gtsam.report.style import use_style

    with output_folder(out, args.force) as (tmp, written), use_style(args.style):
        written.append(name)
        logger.info("drawing run %d of %s", run, folder.scenario.name)
        execution_figure(folder.scenario, folder.executed, folder.events, run, path=tmp / name)
    print(f"wrote {out / name}")
    return 0


# -- localize result folders ------------------------------------------------------------------


def is_localization_dir(directory: Path) -> bool:
    """A localize result folder: estimates.csv, and no trajectories.csv of a plan."""
    from lcgp_gtsam.io.plan_dir import TRAJECTORIES
    from lcgp_gtsam.io.tum import ESTIMATES

    return (directory / ESTIMATES).is_file() and not (directory / TRAJECTORIES).is_file()


def localization_scenario(directory: Path, given: str | None) -> Any:
    """The scenario of a localize result folder: its scenario.yaml, ``--scenario``, or the
    ``scenario`` its summary.json records (a file or bundled name)."""
    import json

    from lcgp_gtsam.io.plan_dir import SCENARIO
    from lcgp_gtsam.io.tum import SUMMARY
    from lcgp_gtsam.model.scenario import load_scenario

    if given is not None:
        return load_scenario(given)
    if (directory / SCENARIO).is_file():
        return load_scenario(directory / SCENARIO)
    recorded = None
    with contextlib.suppress(OSError, ValueError, RecursionError):
        summary = json.loads((directory / SUMMARY).read_text(encoding="utf-8"))
        if isinstance(summary, dict) and isinstance(summary.get("scenario"), str):
            recorded = summary["scenario"]
    if recorded is not None:
        with contextlib.suppress(InputError):
            return load_scenario(recorded)
    where = f" ({SUMMARY} names {recorded!r}, which cannot be loaded)" if recorded else ""
    raise InputError(str(directory), f"has no {SCENARIO}{where}: give the scenario with --scenario")


def plot_localization(args: argparse.Namespace) -> int:
    """``lcgp plot`` of a localization folder: figures/localization.FMT."""
    from lcgp_gtsam.io.localization_dir import ESTIMATES, read_localization
    from lcgp_gtsam.io.plan_dir import FIGURES
    from lcgp_gtsam.report.localization_figure import localization_figure

    directory = Path(args.plan_dir)
    folder_read = read_localization(directory, args.scenario)
    out = Path(args.output) if args.output else directory / FIGURES
    name = f"localization.{image_format(args)}"
    from lcgp_gtsam.report.style import use_style

    with output_folder(out, args.force) as (folder, written), use_style(args.style):
        written.append(name)
        logger.info("drawing the localization of %s", folder_read.scenario.name)
        try:
            localization_figure(folder_read.scenario, folder_read.estimates, path=folder / name)
        except InputError as exc:  # name the file, not the parameter
            raise InputError(str(directory / ESTIMATES), exc.problem) from None
    print(f"wrote {out / name}")
    return 0
