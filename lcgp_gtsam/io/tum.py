"""Trajectories out of the package: TUM files for ``evo`` and one tidy CSV, from a plan folder
or a localization result folder (what ``lcgp export`` writes; docs/export.md has the formats).

A source folder is one of

    plan folder          scenario.yaml + trajectories.csv (+ plan.json), as ``lcgp plan`` writes
    evaluation folder    PLAN/evaluation: the plan it evaluated is exported
    localization folder  estimates.csv (+ summary.json), as ``lcgp localize`` writes (from a
                         range log or a bundled dataset): the estimated positions

and the export folder, written atomically (:func:`lcgp_gtsam._atomic.replace_dir`), holds

    <robot>.tum          (format tum) one file per robot: ``timestamp x y z qx qy qz qw``
    positions.csv        (format csv) ``robot,t,time,x,y,z`` for every robot
    <robot>.csv          (format waypoints) one file per robot: ``time,x,y[,z],heading,speed``
                         (:mod:`lcgp_gtsam.io.waypoints`)
    paths/               (format nav-path) a rosbag2 with a ``nav_msgs/msg/Path`` per robot
                         (:mod:`lcgp_gtsam.io.nav_path`, needs ``rosbags``)
    summary.json         kind lcgp-export, schema_version, what was exported from where:
                         source, its fingerprint, dt, files; provenance (inputs, settings,
                         versions)

The orientation of a TUM pose (and of a waypoint or a ROS pose) is the robot's heading, the
direction of its next motion, as a rotation about z; z is 0 in 2-D. A timestep ``t`` is at
``time = t * dt`` seconds.
"""

from __future__ import annotations

import importlib.metadata
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.io.localization_dir import ESTIMATES, read_estimates, read_summary
from lcgp_gtsam.io.provenance import file_sha256, folder_header, provenance
from lcgp_gtsam.io.waypoints import headings, waypoint_table, yaw_quaternions
from lcgp_gtsam.model.scenario import AXES
from lcgp_gtsam.model.schema import show

EXPORT_FORMATS = ("tum", "csv", "waypoints", "nav-path")
#: The formats written from timed waypoints (:mod:`lcgp_gtsam.io.waypoints`).
WAYPOINT_FORMATS = ("waypoints", "nav-path")
SUMMARY = "summary.json"
POSITIONS = "positions.csv"
TUM_SUFFIX = ".tum"
WAYPOINTS_SUFFIX = ".csv"
#: The rosbag2 folder of ``--format nav-path``.
NAV_PATH_BAG = "paths"
#: What the orientations of the tum, waypoints and nav-path formats are.
ORIENTATION = "yaw: rotation about z to the direction of the next motion (heading)"
#: The comment line opening every TUM file (evo skips lines starting with ``#``).
TUM_HEADER = "# timestamp tx ty tz qx qy qz qw"
#: ``summary.json`` ``kind`` of an export folder (an existing one may be replaced).
KIND = EXPORT_KIND = "lcgp-export"
#: Layout version of an export folder.
SCHEMA_VERSION = 1
#: Longest file stem made from a robot name.
MAX_STEM = 100

SourceKind = Literal["plan", "localization"]

_UNSAFE = re.compile(r"[^A-Za-z0-9_.-]")
_RESERVED = {"con", "prn", "aux", "nul"} | {f"{p}{k}" for p in ("com", "lpt") for k in range(10)}


@dataclass(frozen=True)
class PositionSource:
    """Positions read from a source folder, in the tidy layout ``robot,t,time,x,y,z``.

    ``frame`` holds only rows with a position (estimates without one are counted in
    ``skipped_rows``); ``robots`` lists every robot of the source in its order, including
    those without any position (``robots_without_positions``).
    """

    kind: SourceKind
    directory: Path
    frame: pd.DataFrame
    robots: list[str]
    dimension: int
    dt: float | None
    time_from: str
    fingerprints: dict[str, str] = field(default_factory=dict)
    skipped_rows: int = 0
    #: a plan: whether plan.json's fingerprint is reproduced by the files (``fingerprints``
    #: then holds it; otherwise the fingerprint of the files alone)
    plan_verified: bool = False

    @property
    def robots_without_positions(self) -> list[str]:
        present = set(self.frame["robot"])
        return [r for r in self.robots if r not in present]


# -- detecting and reading a source -----------------------------------------------------------


def source_kind(directory: str | Path) -> SourceKind:
    """``"plan"`` or ``"localization"``: what a folder holds; ``InputError`` for anything else
    (see :func:`source_folder` for an evaluation folder)."""
    from lcgp_gtsam.io.plan_dir import SCENARIO, TRAJECTORIES

    d = Path(directory)
    if not d.exists():
        raise InputError(str(d), "no such folder")
    if not d.is_dir():
        raise InputError(str(d), "is not a folder (give a plan folder or a localize result folder)")
    plan = (d / TRAJECTORIES).is_file()
    estimates = (d / ESTIMATES).is_file()
    if plan and estimates:
        raise InputError(
            str(d), f"holds both {TRAJECTORIES} and {ESTIMATES}; cannot tell what to export"
        )
    if estimates:
        return "localization"
    if plan:
        if not (d / SCENARIO).is_file():
            raise InputError(str(d), f"has {TRAJECTORIES} but no {SCENARIO}: not a plan folder")
        return "plan"
    raise InputError(
        str(d),
        f"is neither a plan folder ({SCENARIO} + {TRAJECTORIES}) nor a localize result "
        f"folder ({ESTIMATES})",
    )


def _check_times(last_t: int, step: float, fld: str) -> None:
    """The timestamps ``t * step`` up to ``last_t`` must be finite numbers."""
    if not math.isfinite(float(last_t) * step):
        raise InputError(fld, f"{step:g} s per timestep makes timestep {last_t} infinitely late")


def check_dt(dt: Any, fld: str = "dt") -> float:
    """A timestep duration: a finite number of seconds > 0."""
    if isinstance(dt, bool) or not isinstance(dt, int | float | np.floating | np.integer):
        raise InputError(fld, f"expected a number of seconds, got {show(dt)}")
    value = float(dt)
    if not math.isfinite(value) or value <= 0:
        raise InputError(fld, f"must be a finite number of seconds > 0, got {show(dt)}")
    return value


def read_plan_positions(directory: str | Path, dt: float | None = None) -> PositionSource:
    """A plan folder's trajectories; ``time = t * dt`` with ``dt`` or the scenario's ``dt``."""
    from lcgp_gtsam.io.plan_dir import (
        TRAJECTORIES,
        current_fingerprint,
        fingerprint_verified,
        load_plan_dir,
    )

    d = Path(directory)
    scenario, traj, meta = load_plan_dir(d)
    step = scenario.dt if dt is None else check_dt(dt)
    _check_times(traj.shape[1] - 1, step, "--dt" if dt is not None else f"{d}: dt")
    n, T, dim = traj.shape
    frame = pd.DataFrame(
        {
            "robot": np.repeat(scenario.robot_names, T),
            "t": np.tile(np.arange(T, dtype=np.int64), n),
        }
    )
    frame["time"] = frame["t"].to_numpy(dtype=float) * step
    for k, axis in enumerate(AXES):
        frame[axis] = traj[:, :, k].ravel() if k < dim else 0.0
    # the plan's fingerprint as the files give it (plan.json's only when they reproduce it)
    fingerprints = {
        TRAJECTORIES: file_sha256(d / TRAJECTORIES),
        "plan": current_fingerprint(d, scenario, meta),
    }
    verified = fingerprint_verified(d, scenario, meta)
    return PositionSource(
        kind="plan",
        directory=d,
        frame=frame,
        robots=scenario.robot_names,
        dimension=dim,
        dt=step,
        time_from="--dt" if dt is not None else "scenario dt",
        fingerprints=fingerprints,
        plan_verified=verified,
    )


def _localization_dt(directory: Path) -> float | None:
    """``dt`` recorded in a localize folder's summary.json (``dt`` key), if any."""
    data = read_summary(directory)
    if data.get("dt") is None:
        return None
    return check_dt(data["dt"], f"{directory / SUMMARY}: dt")


def read_localization_positions(directory: str | Path, dt: float | None = None) -> PositionSource:
    """A localize result folder's estimated positions (rows without a position are skipped).

    The time of a row is ``t * dt`` with ``dt`` given; else the file's ``time`` column; else
    ``t * dt`` with the ``dt`` of the folder's summary.json; else ``InputError`` asking for dt.
    """
    d = Path(directory)
    path = d / ESTIMATES
    est = read_estimates(path)
    dim = 3 if "z" in est.columns else 2
    axes = list(AXES[:dim])
    xyz = est[axes].to_numpy(dtype=float)
    infinite = np.isinf(xyz).any(axis=1)
    if infinite.any():
        row = int(np.flatnonzero(infinite)[0])
        raise InputError(f"{path}", f"infinite coordinate in data row {row + 1}")
    located = np.isfinite(xyz).all(axis=1)
    order = list(dict.fromkeys(est["robot"]))
    rank = est["robot"].map({r: k for k, r in enumerate(order)})
    rows = est.assign(_rank=rank).loc[located].sort_values(["_rank", "t"], kind="stable")
    step: float | None
    if dt is not None:
        step, time_from = check_dt(dt), "--dt"
        times = rows["t"].to_numpy(dtype=float) * step
        _check_times(int(rows["t"].max()) if len(rows) else 0, step, "--dt")
    elif "time" in est.columns:
        step, time_from = None, f"{ESTIMATES} time column"
        times = rows["time"].to_numpy(dtype=float)
        if not np.isfinite(times).all():
            raise InputError(f"{path}: time", "missing or not finite in a row with a position")
    else:
        step = _localization_dt(d)
        if step is None:
            raise InputError(
                str(path), f"has no time column and {SUMMARY} records no dt: give --dt SECONDS"
            )
        time_from = f"{SUMMARY} dt"
        times = rows["t"].to_numpy(dtype=float) * step
    frame = pd.DataFrame(
        {
            "robot": rows["robot"].to_numpy(dtype=object),
            "t": rows["t"].to_numpy(dtype=np.int64),
            "time": times,
        }
    )
    for k, axis in enumerate(AXES):
        frame[axis] = rows[axis].to_numpy(dtype=float) if k < dim else 0.0
    fingerprints = {ESTIMATES: file_sha256(path)}
    return PositionSource(
        kind="localization",
        directory=d,
        frame=frame,
        robots=order,
        dimension=dim,
        dt=step,
        time_from=time_from,
        fingerprints=fingerprints,
        skipped_rows=int((~located).sum()),
    )


def source_folder(directory: str | Path) -> tuple[SourceKind, Path]:
    """What to export from ``directory`` and where it is: a plan folder, the plan folder of an
    evaluation folder inside one, or a localization folder (:func:`source_kind`)."""
    from lcgp_gtsam.io.evaluation_dir import is_evaluation_dir
    from lcgp_gtsam.io.plan_dir import TRAJECTORIES

    d = Path(directory)
    if d.is_dir() and is_evaluation_dir(d) and (d.parent / TRAJECTORIES).is_file():
        return "plan", d.parent
    return source_kind(d), d


def read_positions(directory: str | Path, dt: float | None = None) -> PositionSource:
    """The positions of a plan folder (or of an evaluation folder's plan) or of a localization
    folder (:func:`source_folder`)."""
    kind, d = source_folder(directory)
    if kind == "plan":
        return read_plan_positions(d, dt)
    return read_localization_positions(d, dt)


# -- writing ----------------------------------------------------------------------------------


def _safe_stem(name: str) -> str:
    """``name`` with unsafe characters replaced (see :func:`safe_file_stems`), not deduplicated."""
    stem = _UNSAFE.sub("_", name).strip(".")[:MAX_STEM].rstrip(".")
    if stem.startswith("-"):  # would read as an option on a command line
        stem = "_" + stem[1:]
    if not stem:
        return "robot"
    head, dot, rest = stem.partition(".")
    if head.lower() in _RESERVED:
        stem = f"{head}_{dot}{rest}"[:MAX_STEM].rstrip(".")
    return stem


def safe_file_stems(names: list[str]) -> dict[str, str]:
    """A file stem for every robot name, safe on every common file system, all different.

    Characters other than letters, digits, ``_``, ``.`` and ``-`` become ``_``; leading and
    trailing dots are dropped (no hidden files, no ``..``) and a leading ``-`` becomes ``_``;
    Windows device names (``CON``, ``NUL``, ...) get a ``_``; stems are cut at
    :data:`MAX_STEM` characters. Stems must differ even on case-insensitive file systems: a
    safe name that no other name equals up to letter case is kept as it is; the others, in
    order, get ``-2``, ``-3``, ... appended when their stem is taken.
    """
    safe = {n: _safe_stem(n) for n in names}
    counts: dict[str, int] = {}
    for name in names:
        counts[name.lower()] = counts.get(name.lower(), 0) + 1
    kept = {n for n in names if safe[n] == n and counts[n.lower()] == 1}
    taken = {n.lower() for n in kept}
    stems: dict[str, str] = {}
    for name in names:
        if name in kept:
            stems[name] = name
            continue
        stem = candidate = safe[name]
        k = 1
        while candidate.lower() in taken:
            k += 1
            suffix = f"-{k}"
            candidate = stem[: MAX_STEM - len(suffix)] + suffix
        taken.add(candidate.lower())
        stems[name] = candidate
    return stems


def tum_text(rows: pd.DataFrame) -> str:
    """TUM lines (``timestamp x y z qx qy qz qw``, single spaces) of one robot's rows, by time;
    the orientation is the heading (:func:`lcgp_gtsam.io.waypoints.headings`) as a rotation
    about z.

    Numbers are written in their shortest form that reads back exactly.
    """
    ordered = rows.sort_values("time", kind="stable")
    quat = yaw_quaternions(headings(ordered[["x", "y"]].to_numpy(dtype=float)))
    table = pd.DataFrame(
        {
            "timestamp": ordered["time"].to_numpy(dtype=float),
            "tx": ordered["x"].to_numpy(dtype=float),
            "ty": ordered["y"].to_numpy(dtype=float),
            "tz": ordered["z"].to_numpy(dtype=float),
            "qx": quat[:, 0],
            "qy": quat[:, 1],
            "qz": quat[:, 2],
            "qw": quat[:, 3],
        }
    )
    body = table.to_csv(sep=" ", header=False, index=False, lineterminator="\n")
    return f"{TUM_HEADER}\n{body}"


def _exported_files(out: Path) -> list[str] | None:
    """The files an earlier export's summary.json lists (a nav-path export: its bag folder);
    None when ``out`` holds no export."""
    try:
        data = json.loads((out / SUMMARY).read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    if not isinstance(data, dict) or data.get("kind") != EXPORT_KIND:
        return None
    if data.get("format") == "nav-path":  # "files" names topics: the bag folder holds them
        bag = data.get("bag")
        return [bag] if isinstance(bag, str) else []
    files = data.get("files")
    listed = files.values() if isinstance(files, dict) else []
    return [f for f in listed if isinstance(f, str)]


def check_export_target(out: Path, *, force: bool = False, field: str | None = None) -> None:
    """Refuse an output folder holding anything an export did not write (a folder of another
    kind, a file its summary.json does not list), unless ``force``."""
    from lcgp_gtsam.io.output_check import check_output_folder, recorded_kind

    check_output_folder(
        out,
        command="lcgp export",
        field=field or str(out),
        own={SUMMARY, *(_exported_files(out) or [])},
        written_by_us=lambda d: _exported_files(d) is not None,
        force=force,
        kind_of=recorded_kind,
        own_kind="export",
    )


def export_positions(
    directory: str | Path,
    out: str | Path,
    fmt: str,
    *,
    dt: float | None = None,
    turn_in_place: bool = False,
    storage: str = "mcap",
    force: bool = False,
) -> dict[str, Any]:
    """Export a plan folder or a localize result folder to ``out``; returns its summary.json.

    ``fmt`` is ``"tum"`` (one ``<robot>.tum`` per robot that has a position), ``"csv"``
    (``positions.csv``), ``"waypoints"`` (one ``<robot>.csv`` of timed waypoints per robot;
    ``turn_in_place`` adds the turns of a unicycle) or ``"nav-path"`` (a rosbag2 folder
    ``paths`` in ``storage`` "mcap" or "sqlite3", the waypoints as ROS 2 paths; needs
    ``rosbags``). ``dt`` (seconds per timestep) overrides the source's times. ``out`` is
    written atomically; an existing ``out`` is replaced only if it is empty or an earlier
    export holding nothing else (``force``: any folder, the new files replacing those of their
    names), and it may not be the source folder or hold it.
    """
    _check_request(fmt, turn_in_place, storage)
    src = read_positions(directory, dt)
    target = Path(out)
    _check_target(src, target, force)
    tables = _waypoint_tables(src, turn_in_place) if fmt in WAYPOINT_FORMATS else {}
    files, texts = _files_and_texts(src, fmt, tables)
    summary = _summary(src, fmt, dt, files, turn_in_place, storage)

    def build(tmp: Path) -> None:
        for name, text in texts.items():
            (tmp / name).write_text(text, encoding="utf-8")
        if fmt == "nav-path":
            from lcgp_gtsam.io.nav_path import write_nav_path_bag

            write_nav_path_bag(tmp / NAV_PATH_BAG, tables, files, storage=storage)
        (tmp / SUMMARY).write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")

    from lcgp_gtsam.io.output_check import write_folder

    write_folder(target, build, check=lambda d: check_export_target(d, force=force), force=force)
    return summary


def _check_request(fmt: str, turn_in_place: bool, storage: str) -> None:
    """The format and its options, checked before anything is read."""
    if fmt not in EXPORT_FORMATS:
        choices = ", ".join(EXPORT_FORMATS)
        raise InputError("format", f"unknown format {show(fmt)} (use one of {choices})")
    if turn_in_place and fmt not in WAYPOINT_FORMATS:
        raise InputError("turn_in_place", "applies to the waypoints and nav-path formats only")
    if fmt == "nav-path":
        from lcgp_gtsam.io.nav_path import STORAGES, require_rosbags

        if storage not in STORAGES:
            raise InputError(
                "storage", f"must be one of {', '.join(STORAGES)}, got {show(storage)}"
            )
        require_rosbags()  # missing: one error line now, before anything is read


def _check_target(src: PositionSource, target: Path, force: bool) -> None:
    """The output folder is not the source (nor holds it) and holds nothing but an export
    (:func:`check_export_target`)."""
    source_dir, target_abs = src.directory.resolve(), target.resolve()
    if target_abs == source_dir or target_abs in source_dir.parents:
        raise InputError(str(target), f"is or holds the source folder {src.directory}")
    check_export_target(target, force=force)


def _present_robots(src: PositionSource) -> list[str]:
    """The robots with at least one position, in the source's order."""
    missing = set(src.robots_without_positions)
    return [r for r in src.robots if r not in missing]


def _rows_by_robot(src: PositionSource) -> dict[str, pd.DataFrame]:
    return dict(tuple(src.frame.groupby("robot", sort=False)))


def _waypoint_tables(src: PositionSource, turn_in_place: bool) -> dict[str, pd.DataFrame]:
    """Every present robot's waypoint table."""
    rows = _rows_by_robot(src)
    return {
        robot: _waypoints_of(rows[robot], src.dimension, turn_in_place)
        for robot in _present_robots(src)
    }


def _files_and_texts(
    src: PositionSource, fmt: str, tables: dict[str, pd.DataFrame]
) -> tuple[dict[str, str], dict[str, str]]:
    """What is written for every robot (a file name, or a topic of the bag) and the text of
    every file (the bag is written apart)."""
    present = _present_robots(src)
    if fmt == "tum":
        rows = _rows_by_robot(src)
        files = {r: stem + TUM_SUFFIX for r, stem in safe_file_stems(present).items()}
        return files, {files[r]: tum_text(rows[r]) for r in present}
    if fmt == "waypoints":
        files = {r: stem + WAYPOINTS_SUFFIX for r, stem in safe_file_stems(present).items()}
        texts = {files[r]: tables[r].to_csv(index=False, lineterminator="\n") for r in present}
        return files, texts
    if fmt == "nav-path":
        from lcgp_gtsam.io.nav_path import topic_names

        return topic_names(safe_file_stems(present)), {}
    text = src.frame[["robot", "t", "time", *AXES]].to_csv(index=False, lineterminator="\n")
    return dict.fromkeys(src.robots, POSITIONS), {POSITIONS: text}


def _summary(
    src: PositionSource,
    fmt: str,
    dt: float | None,
    files: dict[str, str],
    turn_in_place: bool,
    storage: str,
) -> dict[str, Any]:
    """The export folder's summary.json (docs/export.md)."""
    suffix = {"tum": TUM_SUFFIX, "waypoints": WAYPOINTS_SUFFIX}.get(fmt)
    summary: dict[str, Any] = {
        **folder_header(KIND, SCHEMA_VERSION),
        "format": fmt,
        "source": str(src.directory),
        "source_kind": src.kind,
        "source_fingerprints": src.fingerprints,
        "plan_fingerprint_verified": src.plan_verified if src.kind == "plan" else None,
        "dimension": src.dimension,
        "dt": src.dt,
        "time_from": src.time_from,
        "files": files,
        "renamed": {r: f for r, f in files.items() if suffix and f != r + suffix},
        "rows": len(src.frame),
        "skipped_rows_without_position": src.skipped_rows,
        "robots_without_positions": src.robots_without_positions,
        "orientation": ORIENTATION if fmt != "csv" else None,
        **provenance(
            inputs={
                name: {"path": str(src.directory / name), "sha256": digest}
                for name, digest in src.fingerprints.items()
                if name != "plan"
            },
            settings={"format": fmt, "dt": dt},
        ),
    }
    if fmt in WAYPOINT_FORMATS:
        summary["turn_in_place"] = turn_in_place
        summary["settings"]["turn_in_place"] = turn_in_place
    if fmt == "nav-path":
        from lcgp_gtsam.io.nav_path import FRAME_ID, PATH_TYPE

        summary.update(bag=NAV_PATH_BAG, storage=storage, msgtype=PATH_TYPE, frame_id=FRAME_ID)
        summary["settings"]["storage"] = storage
        summary["versions"]["rosbags"] = importlib.metadata.version("rosbags")
    return summary


def _waypoints_of(rows: pd.DataFrame, dimension: int, turn_in_place: bool) -> pd.DataFrame:
    """One robot's rows (by time) as a waypoint table (:func:`waypoint_table`)."""
    ordered = rows.sort_values("time", kind="stable")
    axes = list(AXES[:dimension])
    try:
        return waypoint_table(
            ordered["time"].to_numpy(dtype=float),
            ordered[axes].to_numpy(dtype=float),
            turn_in_place=turn_in_place,
        )
    except ValueError:
        robot = str(ordered["robot"].iloc[0])
        raise InputError(
            f"robot {robot}", "two positions share one time: no speed between them"
        ) from None
