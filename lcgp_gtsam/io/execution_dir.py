"""The execution folder: what ``lcgp execute`` writes, and reading it back.

    OUT/runs.csv         one row per run (LC-violating fraction, collisions, intrusions, bounds
                         exits, safe, goal error, ALE, MLE, availability, path length, replans)
    OUT/timesteps.csv    one row per run and timestep (lambda_min, lc_ok, localized, error,
                         deviation, min_separation, min_clearance, violation counts)
    OUT/events.csv       run,t,kind,robots,depth: every collision, intrusion, bounds exit and
                         LC-violating timestep
    OUT/replans.csv      run,t,trigger,planning_time_s,success,reason,timesteps: every replan
    OUT/executed.csv     run,robot,t,x,y[,z],est_x,est_y[,est_z],plan_x,plan_y[,plan_z],
                         localized: true track, the team's estimate, the waypoint in force
    OUT/scenario.yaml    the scenario executed (the folder is self-contained)
    OUT/summary.json     kind "lcgp-execution", schema version, plan fingerprint, every setting,
                         versions, every figure as mean with its 95% CI over runs
    OUT/chunks/          runs-FIRST-LAST.npz per finished chunk of runs, and manifest.json

Every file is written atomically (temporary name, then rename); summary.json is written last,
so a folder with a summary.json of kind "lcgp-execution" is complete. The chunk files make an
interrupted execution resumable: ``--resume`` keeps the runs of chunk files with the same plan
and settings fingerprints (a manifest of another execution is refused, naming what differs;
an unreadable chunk is recomputed with a warning) and runs only the missing ones, and since a
run depends only on (seed, run) the tables are identical to an uninterrupted execution's.
While an execution writes OUT it holds OUT/.lcgp.lock.
"""

from __future__ import annotations

import io
import json
import re
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from lcgp_gtsam._atomic import FolderLock, atomic_write_bytes, atomic_write_text
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.io.csv_table import read_csv_table
from lcgp_gtsam.io.evaluation_dir import csv_text
from lcgp_gtsam.io.provenance import folder_header, provenance
from lcgp_gtsam.model.scenario import Scenario, load_scenario
from lcgp_gtsam.montecarlo.files import json_ready

if TYPE_CHECKING:  # the execution package (and GTSAM) loads only when a folder is written
    from lcgp_gtsam.execution import ExecutionResult
    from lcgp_gtsam.execution.closed_loop import RunRecord

KIND = "lcgp-execution"
SCHEMA_VERSION = 1
RUNS = "runs.csv"
TIMESTEPS = "timesteps.csv"
EVENTS = "events.csv"
REPLANS = "replans.csv"
EXECUTED = "executed.csv"
SCENARIO = "scenario.yaml"
SUMMARY = "summary.json"
CHUNK_DIR = "chunks"
MANIFEST = "manifest.json"
TABLES = (RUNS, TIMESTEPS, EVENTS, REPLANS, EXECUTED)
_CHUNK_RE = re.compile(r"^runs-(\d{6,})-(\d{6,})\.npz$")
_ARRAYS = ("true", "belief", "localized", "planned", "lambda_min", "trace_inv")


def _warn(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr)


class ExecutionStore:
    """The ``chunks/`` folder of an execution folder (a
    :class:`~lcgp_gtsam.execution.RunStore`)."""

    def __init__(self, out_dir: str | Path, resume: bool) -> None:
        self.dir = Path(out_dir) / CHUNK_DIR
        self.resume = resume
        self.plan_fp = ""
        self.settings_fp = ""

    def start(
        self, plan_fingerprint: str, settings_fingerprint: str, settings: dict[str, Any]
    ) -> list[RunRecord]:
        """Prepare the folder; when resuming, return the runs already in its chunk files."""
        self.plan_fp, self.settings_fp = plan_fingerprint, settings_fingerprint
        manifest = self.dir / MANIFEST
        if self.resume and manifest.is_file():
            try:
                old = json.loads(manifest.read_text())
            except (json.JSONDecodeError, OSError, UnicodeDecodeError):
                old = {}
            if not isinstance(old, dict):
                old = {}
            if (
                old.get("plan_fingerprint") != plan_fingerprint
                or old.get("settings_fingerprint") != settings_fingerprint
            ):
                given = old.get("settings")
                recorded: dict[str, Any] = given if isinstance(given, dict) else {}
                differs = [k for k, v in json_ready(settings).items() if recorded.get(k) != v]
                if old.get("plan_fingerprint") != plan_fingerprint:
                    differs.insert(0, "the plan executed")
                what = ", ".join(differs) if differs else "the scenario"
                raise InputError(
                    "--resume",
                    f"{self.dir} holds runs of a different execution (differs in: {what}); "
                    "run without --resume to start over",
                )
        loaded: list[RunRecord] = []
        if self.dir.is_dir():
            for path in sorted(self.dir.iterdir()):
                if not _CHUNK_RE.match(path.name):
                    continue
                if not self.resume:
                    path.unlink()
                    continue
                records, problem = self._load(path)
                if records is None:
                    _warn(f"{path}: {problem}; recomputing its runs")
                    path.unlink()
                else:
                    loaded.extend(records)
        if not self.resume or not manifest.is_file():
            body = {
                "kind": KIND,
                "schema_version": SCHEMA_VERSION,
                "plan_fingerprint": plan_fingerprint,
                "settings_fingerprint": settings_fingerprint,
                "settings": settings,
            }
            atomic_write_text(manifest, json.dumps(json_ready(body), indent=2) + "\n")
        return loaded

    def _load(self, path: Path) -> tuple[list[RunRecord] | None, str]:
        from lcgp_gtsam.execution.closed_loop import RunRecord
        from lcgp_gtsam.execution.replanning import Replan

        try:
            with np.load(path, allow_pickle=False) as data:
                if str(data["plan_fingerprint"]) != self.plan_fp:
                    return None, "computed for another plan"
                if str(data["settings_fingerprint"]) != self.settings_fp:
                    return None, "computed with other settings"
                out = []
                for k in data["runs"].tolist():
                    arrays = {name: data[f"r{k}_{name}"] for name in _ARRAYS}
                    replans = [Replan(**r) for r in json.loads(str(data[f"r{k}_replans"]))]
                    out.append(RunRecord(run=int(k), replans=replans, **arrays))
        except (OSError, ValueError, KeyError, EOFError, TypeError, zipfile.BadZipFile) as exc:
            return None, f"unreadable chunk file ({type(exc).__name__})"
        return out, ""

    def save(self, records: list[RunRecord]) -> None:
        """Write the chunk file of ``records`` (consecutive runs)."""
        runs = [r.run for r in records]
        arrays: dict[str, Any] = {
            "runs": np.array(runs, dtype=np.int64),
            "plan_fingerprint": np.array(self.plan_fp),
            "settings_fingerprint": np.array(self.settings_fp),
        }
        for r in records:
            for name in _ARRAYS:
                arrays[f"r{r.run}_{name}"] = getattr(r, name)
            replans = [vars(p) for p in r.replans]
            arrays[f"r{r.run}_replans"] = np.array(json.dumps(replans))
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        atomic_write_bytes(self.dir / f"runs-{min(runs):06d}-{max(runs):06d}.npz", buf.getvalue())


def _written_by_execute(out: Path) -> bool:
    """Whether a folder's files are an execution's: summary.json names the kind, or the
    chunks of a run that has not finished are there."""
    return _summary_kind(out / SUMMARY) == KIND or (out / CHUNK_DIR / MANIFEST).is_file()


def check_execution_target(out: Path, *, force: bool = False) -> None:
    """Refuse an output folder that holds anything an execution did not write (a folder of
    another kind, a user's file), unless ``force``."""
    from lcgp_gtsam.io.output_check import check_output_folder, recorded_kind, results_inside

    check_output_folder(
        out,
        command="lcgp execute",
        field="--out",
        own={*TABLES, SCENARIO, SUMMARY, CHUNK_DIR, *results_inside(out)},
        written_by_us=_written_by_execute,
        force=force,
        kind_of=recorded_kind,
        own_kind="execution",
    )


def _summary_kind(path: Path) -> Any:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError, RecursionError):
        return None
    return data.get("kind") if isinstance(data, dict) else None


def write_execution(directory: str | Path, result: ExecutionResult, scenario: Scenario) -> Path:
    """Write the tables, the scenario and summary.json (last) into ``directory``."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / RUNS, csv_text(result.runs))
    atomic_write_text(out / TIMESTEPS, csv_text(result.timesteps))
    atomic_write_text(out / EVENTS, csv_text(result.events))
    atomic_write_text(out / REPLANS, csv_text(result.replans))
    atomic_write_text(out / EXECUTED, csv_text(result.executed))
    atomic_write_text(out / SCENARIO, scenario.to_yaml())
    summary = {
        **folder_header(KIND, SCHEMA_VERSION),
        **result.summary,
        **provenance(
            inputs={"plan": {"fingerprint": result.summary.get("plan_fingerprint")}},
            settings=result.summary.get("settings"),
        ),
    }
    atomic_write_text(out / SUMMARY, json.dumps(json_ready(summary), indent=2) + "\n")
    return out


def execute_into(
    out_dir: str | Path,
    scenario: Scenario,
    trajectories: Any,
    *,
    resume: bool = False,
    force: bool = False,
    **options: Any,
) -> ExecutionResult:
    """:func:`~lcgp_gtsam.execution.execute` with its chunk files and tables in ``out_dir``
    (locked while it runs; ``resume`` keeps the runs of an interrupted identical execution).
    A folder holding anything an execution did not write is refused unless ``force``."""
    from lcgp_gtsam.execution import execute

    out = Path(out_dir)
    check_execution_target(out, force=force)
    with FolderLock(out, field="--out"):
        check_execution_target(out, force=force)  # again, now that no one else writes there
        store = ExecutionStore(out, resume)
        result = execute(scenario, trajectories, store=store, **options)
        write_execution(out, result, scenario)
    return result


@dataclass
class ExecutionFolder:
    """An execution folder read back: its scenario, summary and tables."""

    directory: Path
    scenario: Scenario
    summary: dict[str, Any]
    runs: pd.DataFrame
    timesteps: pd.DataFrame
    events: pd.DataFrame
    replans: pd.DataFrame
    executed: pd.DataFrame

    def run_ids(self) -> list[int]:
        return sorted(int(k) for k in self.runs["run"].unique())


def is_execution_dir(directory: str | Path) -> bool:
    """Whether ``directory`` holds a summary.json of kind "lcgp-execution"."""
    path = Path(directory) / SUMMARY
    return path.is_file() and _summary_kind(path) == KIND


def read_execution(directory: str | Path) -> ExecutionFolder:
    """Read an execution folder; ``InputError`` naming the folder or file that is wrong."""
    d = Path(directory)
    if not d.is_dir():
        raise InputError(str(d), "no such execution folder")
    path = d / SUMMARY
    if not path.is_file():
        raise InputError(str(d), f"has no {SUMMARY} (not a finished execution folder)")
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise InputError(str(path), f"not readable JSON ({type(exc).__name__})") from None
    if not isinstance(summary, dict) or summary.get("kind") != KIND:
        kind = summary.get("kind") if isinstance(summary, dict) else None
        raise InputError(str(path), f"is not an execution summary (kind {kind!r})")
    if summary.get("schema_version") != SCHEMA_VERSION:
        raise InputError(
            str(path),
            f"schema version {summary.get('schema_version')!r}, this version reads "
            f"{SCHEMA_VERSION}",
        )
    if not (d / SCENARIO).is_file():
        raise InputError(str(d), f"has no {SCENARIO}")
    scenario = load_scenario(d / SCENARIO)
    tables = {}
    for name in TABLES:
        dtype = {"robot": str, "robots": str, "reason": str}
        tables[name] = read_csv_table(
            d / name,
            missing="missing from the execution folder",
            dtype=dtype,
            keep_default_na=False,
            na_values=[""],
        )
    return ExecutionFolder(
        directory=d,
        scenario=scenario,
        summary=summary,
        runs=tables[RUNS],
        timesteps=tables[TIMESTEPS],
        events=tables[EVENTS],
        replans=tables[REPLANS],
        executed=tables[EXECUTED],
    )
