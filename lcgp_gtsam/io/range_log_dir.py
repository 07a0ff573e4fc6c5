"""The range-log folder: the log a team following a plan would record (``lcgp simulate-ranges``).

    DIR/ranges.csv      t,robot_a,robot_b,range[,sigma]
    DIR/anchors.csv     robot,t,x,y[,z]
    DIR/truth.csv       robot,t,x,y[,z]
    DIR/odometry.csv    (with odometry) robot,t,dx,dy[,dz] or robot,t,distance,heading_change
    DIR/scenario.yaml   the plan's scenario (a copy)
    DIR/summary.json    kind, schema_version, the simulation's settings, provenance

The file formats are those of :mod:`lcgp_gtsam.io.range_log` (docs/formats.md, "Range logs").
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from lcgp_gtsam.io.localization_dir import SUMMARY, check_output, read_summary
from lcgp_gtsam.io.log_csv import read_log_csv
from lcgp_gtsam.io.output_check import write_folder
from lcgp_gtsam.io.plan_dir import SCENARIO
from lcgp_gtsam.io.provenance import folder_header
from lcgp_gtsam.model.scenario import Scenario, load_scenario
from lcgp_gtsam.montecarlo.files import json_ready

#: ``kind`` of a range-log folder (summary.json).
KIND = "lcgp-range-log"
#: Layout version of a range-log folder.
SCHEMA_VERSION = 1
RANGES = "ranges.csv"
ANCHORS = "anchors.csv"
TRUTH = "truth.csv"
ODOMETRY = "odometry.csv"
#: Everything a range-log folder holds (besides result folders inside it).
OWN_ENTRIES = (RANGES, ANCHORS, TRUTH, ODOMETRY, SCENARIO, SUMMARY)


def check_range_log_target(out: Path, *, force: bool = False, flag: str = "--out") -> None:
    """Refuse an output folder holding anything ``lcgp simulate-ranges`` did not write."""
    check_output(out, (KIND,), flag, force=force, own=OWN_ENTRIES, command="lcgp simulate-ranges")


def write_range_log(
    out: str | Path,
    *,
    ranges: pd.DataFrame,
    anchors: pd.DataFrame,
    truth: pd.DataFrame,
    odometry: pd.DataFrame | None,
    scenario_text: str,
    summary: dict[str, Any],
    force: bool = False,
) -> Path:
    """Write a range-log folder atomically (an existing one is replaced, nothing else; with
    ``force`` into any folder, the files of other names left as they are)."""
    target = Path(out)
    check_range_log_target(target, force=force)
    text = json.dumps(json_ready({**folder_header(KIND, SCHEMA_VERSION), **summary}), indent=2)

    def build(tmp: Path) -> None:
        ranges.to_csv(tmp / RANGES, index=False)
        anchors.to_csv(tmp / ANCHORS, index=False)
        truth.to_csv(tmp / TRUTH, index=False)
        if odometry is not None:
            odometry.to_csv(tmp / ODOMETRY, index=False)
        (tmp / SCENARIO).write_text(scenario_text, encoding="utf-8")
        (tmp / SUMMARY).write_text(text + "\n", encoding="utf-8")

    return write_folder(
        target,
        build,
        check=lambda d: check_range_log_target(d, force=force),
        force=force,
        field="--out",
    )


@dataclass(frozen=True)
class RangeLogFolder:
    """A range-log folder read back (frames as :func:`~lcgp_gtsam.io.range_log.read_log_csv`
    reads them; ``odometry`` None when the folder has none)."""

    directory: Path
    scenario: Scenario
    ranges: pd.DataFrame
    anchors: pd.DataFrame
    truth: pd.DataFrame
    odometry: pd.DataFrame | None
    summary: dict[str, Any]


def read_range_log(directory: str | Path) -> RangeLogFolder:
    """Read a range-log folder written by :func:`write_range_log`."""
    d = Path(directory)
    return RangeLogFolder(
        directory=d,
        scenario=load_scenario(d / SCENARIO),
        ranges=read_log_csv(d / RANGES, ("robot_a", "robot_b")),
        anchors=read_log_csv(d / ANCHORS),
        truth=read_log_csv(d / TRUTH),
        odometry=read_log_csv(d / ODOMETRY) if (d / ODOMETRY).is_file() else None,
        summary=read_summary(d),
    )
