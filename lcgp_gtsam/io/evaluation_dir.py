"""The evaluation folder: the Monte Carlo result files of a plan (what ``lcgp evaluate`` writes).

    PLAN/evaluation/errors.csv      one row per (trial, evaluated timestep, non-anchor)
    PLAN/evaluation/timesteps.csv   one row per evaluated timestep
    PLAN/evaluation/trials.csv      one row per trial
    PLAN/evaluation/summary.json    kind, schema_version, the headline numbers and settings,
                                    and the provenance keys (inputs, settings, versions)
    PLAN/evaluation/summary.csv     the summary flattened to one row
    PLAN/evaluation/chunks/         the resumable trial chunks of the run
                                    (:mod:`lcgp_gtsam.montecarlo.files`)

:func:`evaluate_into` runs :func:`lcgp_gtsam.montecarlo.evaluate` with its chunk files in the
folder and writes the result files there (:func:`write_evaluation`); :func:`read_evaluation`
reads them back. Every file is written atomically, under the folder's lock.
"""

from __future__ import annotations

import contextlib
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from lcgp_gtsam._atomic import FolderLock, atomic_write_text
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.io.csv_table import read_csv_table
from lcgp_gtsam.io.output_check import check_output_folder
from lcgp_gtsam.io.provenance import folder_header, provenance
from lcgp_gtsam.montecarlo.evaluation import EvaluationResult
from lcgp_gtsam.montecarlo.files import CHUNK_DIR, MANIFEST, json_ready

#: ``kind`` of an evaluation folder (summary.json).
KIND = "lcgp-evaluation"
#: Layout version of an evaluation folder; a summary.json without one is version 1 too.
SCHEMA_VERSION = 1
#: The evaluation folder inside a plan folder (``lcgp evaluate PLAN``'s default output).
EVALUATION = "evaluation"
#: The paper-metric evaluation that ``lcgp reproduce`` writes next to :data:`EVALUATION`.
PAPER_EVALUATION = "evaluation-paper"
ERRORS = "errors.csv"
TIMESTEPS = "timesteps.csv"
TRIALS = "trials.csv"
SUMMARY_JSON = "summary.json"
SUMMARY_CSV = "summary.csv"
#: Everything an evaluation folder holds (besides its lock and temporary files).
OWN_ENTRIES = (ERRORS, TIMESTEPS, TRIALS, SUMMARY_JSON, SUMMARY_CSV, CHUNK_DIR)
#: Float format of every result table.
FLOAT_FORMAT = "%.9g"
#: The summary keys that are settings of the run (recorded again under ``settings``).
SETTINGS_KEYS = (
    "trials",
    "seed",
    "init",
    "init_sigma",
    "paper_metrics",
    "unlocalizable",
    "unlocalizable_penalty_m",
    "solver",
    "estimator",
    "odometry_sigma",
    "range_model",
)


def csv_text(frame: pd.DataFrame) -> str:
    """The one CSV formatting used for every output table (fixed float format, LF endings)."""
    return frame.to_csv(index=False, float_format=FLOAT_FORMAT, lineterminator="\n")


def flatten_summary(summary: dict[str, Any]) -> dict[str, Any]:
    """One flat row for ``summary.csv``: nested statistics become ``ale_mean``, ``ale_std``..."""
    row: dict[str, Any] = {}
    for key, value in summary.items():
        if isinstance(value, dict):
            for sub, v in value.items():
                row[f"{key}_{sub}"] = v
        elif isinstance(value, list | tuple):
            row[key] = " ".join(str(v) for v in value)
        else:
            row[key] = value
    return row


def summary_json(result: EvaluationResult, inputs: dict[str, Any] | None = None) -> dict[str, Any]:
    """The content of summary.json: header, the result's summary, provenance."""
    summary = result.summary
    recorded = {"plan": {"fingerprint": summary.get("plan_fingerprint")}, **(inputs or {})}
    settings = {k: summary[k] for k in SETTINGS_KEYS if k in summary}
    return {
        **folder_header(KIND, SCHEMA_VERSION),
        **summary,
        **provenance(inputs=recorded, settings=settings),
    }


def write_evaluation(
    directory: str | Path, result: EvaluationResult, inputs: dict[str, Any] | None = None
) -> Path:
    """Write the five result files of ``result`` into ``directory`` (each atomically, under
    the folder's lock); ``inputs`` adds input files to the provenance. Returns the folder."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    with FolderLock(out, field="out_dir"):
        atomic_write_text(out / ERRORS, csv_text(result.errors))
        atomic_write_text(out / TIMESTEPS, csv_text(result.timesteps))
        atomic_write_text(out / TRIALS, csv_text(result.trials))
        text = json.dumps(json_ready(summary_json(result, inputs)), indent=2) + "\n"
        atomic_write_text(out / SUMMARY_JSON, text)
        flat = {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in flatten_summary(json_ready(result.summary)).items()
        }
        atomic_write_text(out / SUMMARY_CSV, csv_text(pd.DataFrame([flat])))
    return out


def written_by_evaluate(directory: str | Path) -> bool:
    """Whether a folder's files are an evaluation's: its summary.json names the kind, or the
    chunk manifest of a run is there (a run that has not finished)."""
    d = Path(directory)
    with contextlib.suppress(InputError):
        if _summary(d).get("kind") == KIND:
            return True
    return (d / CHUNK_DIR / MANIFEST).is_file()


def check_evaluation_target(
    directory: str | Path,
    *,
    force: bool = False,
    field: str = "out_dir",
    kind_of: Callable[[Path], str | None] | None = None,
) -> None:
    """Refuse an output folder that holds anything an evaluation did not write (a user's
    summary.json or errors.csv, a folder of another kind; ``kind_of`` names the kinds), unless
    ``force`` (see :func:`lcgp_gtsam.io.output_check.check_output_folder`)."""
    check_output_folder(
        directory,
        command="lcgp evaluate",
        field=field,
        own=OWN_ENTRIES,
        written_by_us=written_by_evaluate,
        force=force,
        kind_of=kind_of,
        own_kind="evaluation",
    )


def evaluate_into(
    directory: str | Path,
    scenario: Any,
    trajectories: Any,
    *,
    inputs: dict[str, Any] | None = None,
    force: bool = False,
    **options: Any,
) -> EvaluationResult:
    """:func:`lcgp_gtsam.montecarlo.evaluate` with its chunk files in ``directory`` (so that
    ``resume=True`` continues an interrupted run), then :func:`write_evaluation` there.

    A ``directory`` holding anything an evaluation did not write is refused unless ``force``
    (:func:`check_evaluation_target`)."""
    from lcgp_gtsam.montecarlo import evaluate

    check_evaluation_target(directory, force=force)
    result = evaluate(scenario, trajectories, out_dir=directory, **options)
    result.out_dir = write_evaluation(directory, result, inputs)
    return result


@dataclass(frozen=True)
class EvaluationFolder:
    """An evaluation folder read back; a table is None when its file is missing (a run that
    has not finished)."""

    directory: Path
    summary: dict[str, Any]
    timesteps: pd.DataFrame | None
    errors: pd.DataFrame | None
    trials: pd.DataFrame | None


def is_evaluation_dir(directory: str | Path) -> bool:
    """A folder holding an evaluation's files, its summary.json of kind :data:`KIND`, or the
    chunk files of an unfinished run."""
    d = Path(directory)
    if (d / TIMESTEPS).is_file() or (d / ERRORS).is_file() or (d / CHUNK_DIR).is_dir():
        return True
    return _summary(d).get("kind") == KIND


def _summary(d: Path) -> dict[str, Any]:
    path = d / SUMMARY_JSON
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        raise InputError(str(path), "not valid JSON") from None
    return data if isinstance(data, dict) else {}


def read_evaluation(directory: str | Path) -> EvaluationFolder:
    """Read an evaluation folder written by :func:`write_evaluation`."""
    d = Path(directory)
    if not d.is_dir():
        raise InputError(str(d), "no such evaluation folder")

    def table(name: str, **options: Any) -> pd.DataFrame | None:
        path = d / name
        return read_csv_table(path, **options) if path.is_file() else None

    return EvaluationFolder(
        directory=d,
        summary=_summary(d),
        timesteps=table(TIMESTEPS),
        errors=table(ERRORS, dtype={"robot": str}, keep_default_na=False, na_values=[""]),
        trials=table(TRIALS),
    )
