"""``run_study``: every point of a grid planned, checked and evaluated, into one tidy table.

The output folder is a study folder (:mod:`lcgp_gtsam.io.study_dir`: study.csv, summary.json,
grid.yaml, points/, plans/).

Tasks (one plan and its seeds) run here, on local processes or on Dask; rows are assembled in
grid order from the point files, so the table does not depend on where or in which order the
points ran, nor on whether the run was resumed. Planning times are measured where the plan ran.
"""

from __future__ import annotations

import contextlib
import json
import logging
import shutil
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from lcgp_gtsam._atomic import FolderLock, atomic_write_text
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.io.columns import current_name
from lcgp_gtsam.io.evaluation_dir import csv_text
from lcgp_gtsam.io.plan_dir import CHECK_TXT, PLAN
from lcgp_gtsam.io.study_dir import (
    PLANS,
    POINTS,
    check_study_folder,
    table_of_text,
    write_study,
)
from lcgp_gtsam.montecarlo.files import json_ready
from lcgp_gtsam.study.dispatch import run_tasks
from lcgp_gtsam.study.grid import GridPoint, StudyGrid
from lcgp_gtsam.study.tasks import METRIC_COLUMNS, PlanOutcome, PlanTask, run_plan_task

log = logging.getLogger(__name__)

#: Columns whose values depend on the machine, not on the grid.
TIME_COLUMNS = ("planning_time_s",)


@dataclass
class StudyResult:
    """Outcome of :func:`run_study`: the table (what study.csv holds) and the summary."""

    out: Path
    table: pd.DataFrame
    summary: dict[str, Any]
    computed_points: int
    reused_points: int
    elapsed: float


def run_study(
    grid: StudyGrid,
    out_dir: str | Path,
    *,
    workers: int = 1,
    dask: Any = None,
    resume: bool = False,
    progress: bool = False,
    command: Sequence[str] | None = None,
    force: bool = False,
) -> StudyResult:
    """Run every point of ``grid`` and write the study folder ``out_dir`` (see the module doc).

    ``workers`` > 1: that many local processes, one task (a plan and its seeds) each at a
    time; ``dask``: a scheduler address ("tcp://host:8786", connected and closed here) or a
    ``dask.distributed.Client`` (used and left open) instead. ``resume``: points whose file in
    ``points/`` carries the same fingerprint are read back, not computed; results of points no
    longer in the grid (another grid, other settings) are removed, never mixed in. Without
    ``resume`` every point is computed again. ``progress``: a bar over grid points on stderr.
    ``command``: the command line recorded in summary.json. A folder holding anything a study
    did not write is refused unless ``force`` (the study's files are then written beside the
    others). Bad arguments raise InputError.
    """
    from lcgp_gtsam.montecarlo.executors import dask_client

    if not isinstance(grid, StudyGrid):
        raise InputError("grid", f"expected a StudyGrid (load_grid), got {type(grid).__name__}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError("workers", f"must be an integer >= 1, got {workers!r}")
    began = time.perf_counter()
    out = Path(out_dir)
    check_study_folder(out, force=force)
    with contextlib.ExitStack() as stack:
        stack.enter_context(FolderLock(out, field="out"))
        check_study_folder(out, force=force)  # again, now that no one else writes there
        points_dir = out / POINTS
        if not resume:
            for sub in (POINTS, PLANS):
                shutil.rmtree(out / sub, ignore_errors=True)
        points_dir.mkdir(parents=True, exist_ok=True)
        rows: dict[int, dict[str, Any]] = {}
        changed = 0
        for point in grid.points:
            row, other = _read_point(out, grid, point) if resume else (None, False)
            if row is not None:
                rows[point.index] = row
            changed += other
        reused = len(rows)
        if changed:
            log.warning(
                f"{changed} point(s) in {out} were computed with other settings; "
                "computing them again"
            )
        todo = [p for p in grid.points if p.index not in rows]
        tasks, members = _tasks(grid, todo)
        client, owned = dask_client(dask) if dask is not None else (None, False)
        if owned and client is not None:
            stack.callback(client.close)
        if tasks:
            where = "Dask" if client is not None else f"{min(workers, len(tasks))} process(es)"
            log.info(f"{len(todo)} of {len(grid.points)} points to compute on {where}")
        results = run_tasks(run_plan_task, tasks, workers=workers, client=client)
        from tqdm.auto import tqdm

        with tqdm(
            total=len(grid.points),
            initial=reused,
            unit="point",
            desc=grid.name,
            file=sys.stderr,
            disable=not progress,
            dynamic_ncols=True,
            mininterval=0.5,
        ) as bar:
            try:
                for k, outcome in results:
                    for point in members[k]:
                        rows[point.index] = _store(out, grid, point, outcome)
                    bar.update(len(members[k]))
            finally:
                close = getattr(results, "close", None)
                if close is not None:
                    close()
        stale = _remove_stale(out, grid)
        if stale:
            log.warning(f"removed {stale} result(s) of points that are not in this grid")
        # the table as study.csv holds it (so the result and the file read back are equal)
        csv = csv_text(pd.DataFrame([rows[p.index] for p in grid.points]))
        table = table_of_text(csv)
        elapsed = time.perf_counter() - began
        summary = {
            "name": grid.name,
            "description": grid.description,
            "source": grid.source,
            "grid": grid.data,
            "grid_fingerprint": grid.fingerprint,
            "points": len(grid.points),
            "plans": len(grid.plans),
            "computed_points": len(todo),
            "reused_points": reused,
            "execution": {
                "workers": workers if client is None else None,
                "dask": (dask if isinstance(dask, str) else "client") if client else None,
            },
            "elapsed_s": round(elapsed, 3),
            "command": list(command) if command is not None else None,
            "columns": list(table.columns),
        }
        settings = {"trials": grid.trials, "paper_trials": grid.paper_trials, "init": grid.init}
        summary = write_study(out, csv=csv, grid_text=grid.text, summary=summary, settings=settings)
    return StudyResult(out, table, summary, len(todo), reused, elapsed)


def _tasks(grid: StudyGrid, todo: Sequence[GridPoint]) -> tuple[list[PlanTask], list[list[Any]]]:
    """One task per plan with points to compute, in grid order, and the points of each."""
    by_plan: dict[str, list[GridPoint]] = {}
    for p in todo:
        by_plan.setdefault(p.plan.key, []).append(p)
    tasks = [
        PlanTask(
            config=pts[0].plan,
            seeds=tuple(p.seed for p in pts),
            trials=grid.trials,
            paper_trials=grid.paper_trials,
            init=grid.init,
        )
        for pts in by_plan.values()
    ]
    return tasks, list(by_plan.values())


def identity_columns(grid: StudyGrid, point: GridPoint) -> dict[str, Any]:
    """The columns naming a point: scenario, planner, every setting (None where the planner
    does not take it), seed."""
    settings = dict(point.plan.settings)
    row: dict[str, Any] = {
        "scenario": point.plan.scenario_label,
        "scenario_name": point.plan.scenario.name,
        "planner": point.plan.planner,
    }
    for key in grid.settings_keys:
        row[key] = settings.get(key)
    row["seed"] = point.seed
    return row


def _store(out: Path, grid: StudyGrid, point: GridPoint, outcome: PlanOutcome) -> dict[str, Any]:
    """Write the point file (and the plan directory) of a finished point; its row as read
    back from JSON, so that a fresh and a resumed row are the same values."""
    if grid.save_plans:
        plan_dir = out / PLANS / point.plan.key
        if not (plan_dir / PLAN).is_file():
            from lcgp_gtsam.io.plan_dir import write_plan

            write_plan(plan_dir, outcome.result)
            atomic_write_text(plan_dir / CHECK_TXT, outcome.check_text + "\n")
    row = {
        **identity_columns(grid, point),
        **outcome.rows[point.seed],
        "point_id": point.id,
    }
    data = json_ready({"fingerprint": point.fingerprint, "index": point.index, "row": row})
    text = json.dumps(data, indent=1) + "\n"
    atomic_write_text(out / POINTS / f"{point.id}.json", text)
    stored: dict[str, Any] = json.loads(text)["row"]
    return stored


def _read_point(out: Path, grid: StudyGrid, point: GridPoint) -> tuple[dict[str, Any] | None, bool]:
    """(the stored row of ``point`` if it can be reused, whether a file of another grid or
    other settings was found).

    A point file is reused only when it carries the point's fingerprint and its row holds
    every column, with the point's identity as the grid names it now (label, settings,
    seed); with ``save_plans`` the plan folder must be there too, its fingerprint verified.
    Anything else is computed again.
    """
    path = out / POINTS / f"{point.id}.json"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None, False
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        log.warning(f"{path} is unreadable; computing that point again")
        return None, False
    if not isinstance(data, dict) or not isinstance(data.get("row"), dict):
        log.warning(f"{path} is not a point file; computing that point again")
        return None, False
    if data.get("fingerprint") != point.fingerprint:
        return None, True
    # a point stored before the current column names: its row under the current names
    row: dict[str, Any] = {current_name(str(k), study=True): v for k, v in data["row"].items()}
    identity = json.loads(
        json.dumps(json_ready({**identity_columns(grid, point), "point_id": point.id}))
    )
    missing = [c for c in (*identity, *METRIC_COLUMNS) if c not in row]
    if missing or set(row) - {*identity, *METRIC_COLUMNS}:
        what = f"lacks column {missing[0]!r}" if missing else "has columns of another layout"
        log.warning(f"{path} {what}; computing that point again")
        return None, False
    if any(row[k] != v for k, v in identity.items()):
        return None, True  # the grid names this point otherwise now
    if grid.save_plans and not _saved_plan_ok(out / PLANS / point.plan.key):
        return None, True  # plans are saved now: this one is not there (or not this plan)
    return row, False


def _saved_plan_ok(plan_dir: Path) -> bool:
    """Whether a saved plan folder is complete and its files reproduce its fingerprint."""
    from lcgp_gtsam.io.plan_dir import fingerprint_verified, load_plan_dir

    if not (plan_dir / PLAN).is_file() or not (plan_dir / CHECK_TXT).is_file():
        return False
    try:
        scenario, _, meta = load_plan_dir(plan_dir)
    except InputError:
        return False
    return fingerprint_verified(plan_dir, scenario, meta)


def _remove_stale(out: Path, grid: StudyGrid) -> int:
    """Remove point files and plan folders that belong to no point of ``grid``."""
    ids = {p.id for p in grid.points}
    keys = {p.plan.key for p in grid.points}
    removed = 0
    for f in (out / POINTS).glob("*.json"):
        if f.name.removesuffix(".json") not in ids:
            f.unlink(missing_ok=True)
            removed += 1
    plans = out / PLANS
    if plans.is_dir():
        for d in plans.iterdir():
            if d.name not in keys or not grid.save_plans:
                shutil.rmtree(d, ignore_errors=True)
    return removed
