"""The localization folder: estimated positions of a team (``lcgp localize``, a range log or a
bundled dataset).

    DIR/estimates.csv    robot,t[,time],x,y[,z][,std_*,cov_*][,true_*]: one row per robot and
                         timestep (an empty position: not localized at that timestep)
    DIR/scenario.yaml    the scenario the estimates are in (a copy: the folder is self-contained)
    DIR/summary.json     kind, schema_version, source ("range-log" or "dataset"), the numbers
                         of the run, and the provenance keys (inputs, settings, versions)
    DIR/trajectory.png   (a dataset) ground truth, dead reckoning, estimate and beacons

Both sources write the same layout: a dataset's vehicle is the robot ``vehicle`` of a
scenario whose anchors are the beacons, its ``t`` the index of a ground-truth time stamp and
``time`` that time stamp in seconds, with the ground truth in ``true_x,true_y``.
:func:`write_localization` writes the folder atomically; :func:`read_localization` reads it
back (folders written before the folder kept its scenario: :func:`localization_scenario`).
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable, Collection
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.io.csv_table import read_csv_table
from lcgp_gtsam.io.output_check import (
    check_output_folder,
    kind_name,
    recorded_kind,
    results_inside,
    write_folder,
)
from lcgp_gtsam.io.plan_dir import SCENARIO
from lcgp_gtsam.io.provenance import folder_header
from lcgp_gtsam.model.scenario import AXES, Scenario, load_scenario
from lcgp_gtsam.model.schema import show
from lcgp_gtsam.montecarlo.files import json_ready

#: ``kind`` of a localization folder (summary.json), of either source.
KIND = "lcgp-localize"
#: Layout version of a localization folder.
SCHEMA_VERSION = 1
ESTIMATES = "estimates.csv"
SUMMARY = "summary.json"
#: A dataset localization's overview figure.
TRAJECTORY_FIGURE = "trajectory.png"
#: Everything a localization folder holds (besides result folders inside it: figures).
OWN_ENTRIES = (ESTIMATES, SUMMARY, SCENARIO, TRAJECTORY_FIGURE)
Source = Literal["range-log", "dataset"]
SOURCES: tuple[Source, ...] = ("range-log", "dataset")


def read_summary(directory: str | Path) -> dict[str, Any]:
    """A folder's summary.json as a dict ({} when there is none or it is not an object)."""
    path = Path(directory) / SUMMARY
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        raise InputError(str(path), "not valid JSON") from None
    return data if isinstance(data, dict) else {}


def _summary_kind(directory: Path) -> Any:
    with contextlib.suppress(InputError):
        return read_summary(directory).get("kind")
    return None


def check_output(
    out: Path,
    kinds: tuple[str, ...],
    flag: str = "--out",
    *,
    force: bool = False,
    own: Collection[str] = OWN_ENTRIES,
    command: str = "lcgp localize",
) -> None:
    """Refuse an output folder that holds anything ``command`` did not write: an entry not in
    ``own`` (nor a result folder of lcgp inside it: figures), or a folder whose summary.json
    is not of ``kinds``; unless ``force`` (:func:`lcgp_gtsam.io.output_check.
    check_output_folder`)."""
    check_output_folder(
        out,
        command=command,
        field=flag,
        own={*own, *results_inside(out)},
        written_by_us=lambda d: _summary_kind(d) in kinds,
        force=force,
        kind_of=recorded_kind,
        own_kind=kind_name(kinds[0]),
    )


def is_localization_dir(directory: str | Path) -> bool:
    """A localization folder: estimates.csv (a plan folder holds trajectories.csv instead)."""
    from lcgp_gtsam.io.plan_dir import TRAJECTORIES

    d = Path(directory)
    return (d / ESTIMATES).is_file() and not (d / TRAJECTORIES).is_file()


def write_localization(
    out: str | Path,
    *,
    estimates: pd.DataFrame,
    scenario_text: str,
    source: Source,
    summary: dict[str, Any],
    extra: Callable[[Path], None] | None = None,
    force: bool = False,
) -> Path:
    """Write a localization folder atomically; returns it.

    ``summary`` (the numbers of the run and its provenance) follows the folder's ``kind``,
    ``schema_version`` and ``source`` in summary.json; ``extra`` writes further files into
    the temporary folder (a dataset's figure). An existing folder is replaced only if it is
    empty or a localization folder holding nothing else (:func:`check_output`), unless
    ``force``: then the new files replace those of their names and the rest is left.
    """
    target = Path(out)
    check_output(target, (KIND,), force=force)
    body = {**folder_header(KIND, SCHEMA_VERSION), "source": source, **summary}
    text = json.dumps(json_ready(body), indent=2, allow_nan=False) + "\n"
    csv = estimates.to_csv(index=False, lineterminator="\n")

    def build(tmp: Path) -> None:
        (tmp / ESTIMATES).write_text(csv, encoding="utf-8")
        (tmp / SCENARIO).write_text(scenario_text, encoding="utf-8")
        (tmp / SUMMARY).write_text(text, encoding="utf-8")
        if extra is not None:
            extra(tmp)

    return write_folder(
        target,
        build,
        check=lambda d: check_output(d, (KIND,), force=force),
        force=force,
        field="--out",
    )


@dataclass(frozen=True)
class LocalizationFolder:
    """A localization folder read back."""

    directory: Path
    scenario: Scenario
    estimates: pd.DataFrame
    summary: dict[str, Any]

    @property
    def source(self) -> Source:
        """Where the estimates come from ("dataset" or "range-log")."""
        return "dataset" if self.summary.get("source") == "dataset" else "range-log"


def read_localization(directory: str | Path, scenario: str | None = None) -> LocalizationFolder:
    """Read a localization folder; ``scenario`` (a file or bundled name) overrides its own."""
    d = Path(directory)
    summary = read_summary(d)
    if "kind" not in summary and isinstance(summary.get("dataset"), str):
        raise InputError(
            str(d),
            "a dataset localization written by an older version (its estimates.csv has no "
            f"robot column); write it again with lcgp localize --dataset {summary['dataset']}",
        )
    return LocalizationFolder(
        directory=d,
        scenario=localization_scenario(d, scenario),
        estimates=read_estimates(d / ESTIMATES),
        summary=summary,
    )


def localization_scenario(directory: Path, given: str | None = None) -> Scenario:
    """The scenario of a localization folder: ``given``, its scenario.yaml, or (a folder
    written before it kept one) the ``scenario`` its summary.json names (a file or bundled
    name)."""
    if given is not None:
        return load_scenario(given)
    if (directory / SCENARIO).is_file():
        return load_scenario(directory / SCENARIO)
    recorded = None
    with contextlib.suppress(InputError):
        name = read_summary(directory).get("scenario")
        recorded = name if isinstance(name, str) else None
    if recorded is not None:
        with contextlib.suppress(InputError):
            return load_scenario(recorded)
    where = f" ({SUMMARY} names {recorded!r}, which cannot be loaded)" if recorded else ""
    raise InputError(str(directory), f"has no {SCENARIO}{where}: give the scenario with --scenario")


def read_estimates(path: str | Path) -> pd.DataFrame:
    """Read an ``estimates.csv``: validated, numbers as floats.

    Required columns ``robot,t,x,y``; ``z``, ``time``, ``std_*``, ``cov_*`` and ``true_*`` are
    read as numbers when present (an empty cell is NaN: a robot not localized at that
    timestep). Each robot has at most one row per timestep. Rows keep the file's order.
    """
    src = str(path)
    frame = read_csv_table(
        path,
        missing="no such estimates file",
        dtype={"robot": str},
        keep_default_na=False,
        na_values=[""],
    )
    missing = [c for c in ("robot", "t", "x", "y") if c not in frame.columns]
    if missing:
        raise InputError(src, f"missing column(s) {', '.join(missing)} (expected robot,t,x,y,...)")
    if frame.empty:
        raise InputError(src, "has no rows")
    names = frame["robot"]
    named = names.map(lambda v: isinstance(v, str) and v != "")
    if not named.all():
        row = int(np.flatnonzero(~named.to_numpy())[0])
        raise InputError(f"{src}: robot", f"empty robot name in data row {row + 1}")
    t_num = pd.to_numeric(frame["t"], errors="coerce").to_numpy(dtype=float)
    whole = np.isfinite(t_num) & (np.round(t_num) == t_num) & (t_num >= 0) & (t_num < 2**53)
    if not whole.all():
        row = int(np.flatnonzero(~whole)[0])
        raise InputError(
            f"{src}: t",
            f"must hold whole timesteps 0, 1, 2, ..., got {show(frame['t'].iloc[row])} "
            f"in data row {row + 1}",
        )
    frame["t"] = t_num.astype(np.int64)
    numeric = [c for c in frame.columns if _numeric_column(str(c))]
    for c in numeric:
        values = pd.to_numeric(frame[c], errors="coerce")
        given = frame[c].notna().to_numpy()
        bad = given & values.isna().to_numpy()
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise InputError(
                f"{src}: {c}",
                f"not a number in data row {row + 1}: {show(frame[c].iloc[row])}",
            )
        frame[c] = values.astype(float)
    twice = frame.duplicated(["robot", "t"])
    if twice.any():
        row = int(np.flatnonzero(twice.to_numpy())[0])
        raise InputError(
            f"{src}: t",
            f"robot {show(frame['robot'].iloc[row])} has two rows for timestep "
            f"{frame['t'].iloc[row]} (data row {row + 1})",
        )
    return frame


def _numeric_column(name: str) -> bool:
    """Whether an estimates.csv column holds numbers (other columns are kept as text)."""
    return name in {*AXES, "time", "error", "crlb"} or name.startswith(("std_", "cov_", "true_"))
