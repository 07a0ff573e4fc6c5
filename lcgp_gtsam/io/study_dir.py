"""The study folder: every point of a grid planned, checked and evaluated (``lcgp study``).

    DIR/study.csv          one row per grid point, in grid order (written atomically at the end)
    DIR/summary.json       kind, schema_version, the grid, its fingerprint, the counts, the
                           command, and the provenance keys (inputs, settings, versions)
    DIR/grid.yaml          the grid file as given
    DIR/points/<id>.json   one finished point: its fingerprint and its row (as it finishes)
    DIR/plans/<key>/       with ``save_plans``: the plan folder of every plan, with check.txt

:func:`write_study` writes the three top files, :func:`read_study` reads them back; the point
files and plan folders are written by :func:`lcgp_gtsam.study.run_study` as points finish.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from lcgp_gtsam._atomic import LOCK_NAME, atomic_write_text
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.io.columns import with_current_names
from lcgp_gtsam.io.csv_table import read_csv_table
from lcgp_gtsam.io.provenance import folder_header, provenance, text_sha256
from lcgp_gtsam.montecarlo.files import json_ready

#: ``kind`` of a study folder (summary.json).
KIND = "lcgp-study"
#: Layout version of a study folder.
SCHEMA_VERSION = 1
STUDY_CSV = "study.csv"
SUMMARY_JSON = "summary.json"
GRID_YAML = "grid.yaml"
POINTS = "points"
PLANS = "plans"
#: Everything a study folder may hold (anything else: the folder is not a study's).
OWN_ENTRIES = {STUDY_CSV, SUMMARY_JSON, GRID_YAML, POINTS, PLANS, LOCK_NAME}


def _written_by_study(out: Path) -> bool:
    """Whether a folder's files are a study's: its summary.json names the kind, or it holds
    the points of a study that has not finished (``points/``, no summary yet)."""
    try:
        data = json.loads((out / SUMMARY_JSON).read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return (out / POINTS).is_dir() and not (out / SUMMARY_JSON).exists()
    return isinstance(data, dict) and data.get("kind") == KIND


def check_study_folder(out: Path, *, force: bool = False) -> None:
    """Refuse a folder that holds something else than a study (a folder of another kind, a
    user's file, a summary.json not of a study), unless ``force``, so that nothing unrelated
    is lost."""
    from lcgp_gtsam.io.output_check import check_output_folder, recorded_kind

    check_output_folder(
        out,
        command="lcgp study",
        field="out",
        own=OWN_ENTRIES,
        written_by_us=_written_by_study,
        force=force,
        kind_of=recorded_kind,
        own_kind="study",
    )


def write_study(
    out: Path, *, csv: str, grid_text: str, summary: dict[str, Any], settings: dict[str, Any]
) -> dict[str, Any]:
    """Write study.csv, grid.yaml and summary.json (each atomically); returns the summary as
    written (header, ``summary``, provenance with the grid file's hash and ``settings``)."""
    body = {
        **folder_header(KIND, SCHEMA_VERSION),
        **summary,
        **provenance(inputs={"grid": {"sha256": text_sha256(grid_text)}}, settings=settings),
    }
    atomic_write_text(out / STUDY_CSV, csv)
    atomic_write_text(out / GRID_YAML, grid_text)
    atomic_write_text(out / SUMMARY_JSON, json.dumps(json_ready(body), indent=2) + "\n")
    return body


@dataclass(frozen=True)
class StudyFolder:
    """A study folder read back: its table (study.csv) and summary."""

    directory: Path
    table: pd.DataFrame
    summary: dict[str, Any]


def read_study(directory: str | Path) -> StudyFolder:
    """Read the table and summary of a study folder written by :func:`write_study`."""
    d = Path(directory)
    table = read_csv_table(d / STUDY_CSV, missing="no study.csv (an unfinished study?)")
    table = with_current_names(table, str(d / STUDY_CSV), study=True)
    path = d / SUMMARY_JSON
    try:
        summary = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
    except (OSError, ValueError, RecursionError):
        raise InputError(str(path), "not valid JSON") from None
    return StudyFolder(d, table, summary if isinstance(summary, dict) else {})


def table_of_text(csv: str) -> pd.DataFrame:
    """study.csv's table as read back from its text (so a result equals its file)."""
    return pd.read_csv(io.StringIO(csv))
