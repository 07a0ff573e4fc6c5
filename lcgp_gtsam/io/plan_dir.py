"""Result files: ``trajectories.csv``, ``plan.json`` and the plan directory that holds them.

A plan directory is what ``lcgp plan`` writes and what ``lcgp check`` / ``lcgp evaluate`` read:

    DIR/scenario.yaml      the scenario the plan is for (a copy, so the folder is self-contained)
    DIR/trajectories.csv   robot,t,x,y[,z]: one row per robot and timestep, tidy for pandas
    DIR/plan.json          planner, success, timing, orderings tried, per-robot lengths, ...

plan.json is a ``PlanResult`` written by :func:`plan_json` and read back by
:func:`plan_from_json`, both driven by one key list (:data:`PLAN_KEYS`); it opens with the
folder's ``kind`` (:data:`KIND`) and ``schema_version`` and carries the provenance keys of
:mod:`lcgp_gtsam.io.provenance` (``inputs``, ``settings``, ``versions``).

Readers validate what they read and raise ``InputError`` naming the file and the problem.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from lcgp_gtsam._atomic import FolderLock
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.io.csv_table import read_csv_table
from lcgp_gtsam.io.output_check import (
    check_output_folder,
    recorded_kind,
    results_inside,
    write_folder,
)
from lcgp_gtsam.io.provenance import folder_header, provenance, text_sha256
from lcgp_gtsam.model.fingerprint import fingerprint_of_text, plan_fingerprint, trajectories_table
from lcgp_gtsam.model.scenario import AXES, Scenario, load_scenario
from lcgp_gtsam.model.schema import show

if TYPE_CHECKING:
    from lcgp_gtsam.planning.result import PlanResult

#: ``kind`` of a plan folder (plan.json).
KIND = "lcgp-plan"
#: Layout version of a plan folder; plan.json files without one are version 1 too.
SCHEMA_VERSION = 1
TRAJECTORIES = "trajectories.csv"
PLAN = "plan.json"
SCENARIO = "scenario.yaml"
#: The default folder of a plan's figures (``lcgp plot``).
FIGURES = "figures"
#: The check report that ``lcgp reproduce`` and studies write next to a plan.
CHECK_TXT = "check.txt"
#: Decimal places of the timings written to plan.json.
TIMING_DECIMALS = 6

#: Tidy frame (robot, t, x, y[, z]) of (n, T, d) trajectories: what trajectories.csv holds.
trajectories_frame = trajectories_table


def write_trajectories(path: str | Path, names: list[str], trajectories: np.ndarray) -> None:
    # default float format is the shortest repr: the file round-trips the plan exactly
    trajectories_frame(names, trajectories).to_csv(path, index=False)


def read_trajectories(path: str | Path, scenario: Scenario) -> np.ndarray:
    """Read a trajectories CSV for ``scenario``: (n, T, d) in the scenario's robot order."""
    src = str(path)
    # robot names are text as written ("nan", "007", "1.0" are names, not numbers)
    frame = read_csv_table(
        path, missing="no such trajectories file", dtype={"robot": str}, keep_default_na=False
    )
    axes = list(AXES[: scenario.dimension])
    missing = [c for c in ["robot", "t", *axes] if c not in frame.columns]
    if missing:
        raise InputError(
            src, f"missing column(s) {', '.join(missing)} (expected robot,t,{','.join(axes)})"
        )
    if frame.empty:
        raise InputError(src, "has no rows")
    text = frame["robot"].map(lambda v: isinstance(v, str) and v != "")
    if not text.all():
        row = int(np.flatnonzero(~text.to_numpy())[0])
        raise InputError(f"{src}: robot", f"empty robot name in data row {row + 1}")
    names = scenario.robot_names
    in_file = set(frame["robot"])
    unknown = sorted(in_file - set(names))
    if unknown:
        raise InputError(src, f"robot {show(unknown[0])} is not in scenario {scenario.name!r}")
    absent = [n for n in names if n not in in_file]
    if absent:
        raise InputError(src, f"no rows for robot {absent[0]!r} of scenario {scenario.name!r}")
    t_num = pd.to_numeric(frame["t"], errors="coerce").to_numpy(dtype=float)
    whole = np.isfinite(t_num) & (np.round(t_num) == t_num) & (np.abs(t_num) < 2**53)
    if not whole.all():
        row = int(np.flatnonzero(~whole)[0])
        raise InputError(
            f"{src}: t",
            f"must hold whole timesteps 0, 1, 2, ..., got {show(frame['t'].iloc[row])} "
            f"in data row {row + 1}",
        )
    if (t_num < 0).any():
        row = int(np.flatnonzero(t_num < 0)[0])
        raise InputError(f"{src}: t", f"negative timestep {int(t_num[row])} in data row {row + 1}")
    frame["t"] = t_num.astype(np.int64)
    for c in axes:
        values = pd.to_numeric(frame[c], errors="coerce")
        bad = ~np.isfinite(values.to_numpy(dtype=float))
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise InputError(
                f"{src}: {c}",
                f"not a finite number in data row {row + 1} "
                f"(robot {show(frame['robot'].iloc[row])}, "
                f"t={frame['t'].iloc[row]})",
            )
        frame[c] = values
    # every robot's timesteps are checked before the array is allocated (its size is the
    # largest timestep, which a gap could make arbitrarily large)
    positions: list[np.ndarray] = []
    for name in names:
        rows = frame[frame["robot"] == name].sort_values("t", kind="stable")
        ts = rows["t"].to_numpy()
        if len(ts) != len(np.unique(ts)):
            raise InputError(f"{src}: t", f"robot {name} has a repeated timestep")
        if ts[0] != 0 or np.any(np.diff(ts) != 1):
            gap = 0 if ts[0] != 0 else int(ts[np.flatnonzero(np.diff(ts) != 1)[0]] + 1)
            raise InputError(f"{src}: t", f"robot {name} has a gap: timestep {gap} is missing")
        positions.append(rows[axes].to_numpy(dtype=float))
    T = max(len(pos) for pos in positions)
    out = np.empty((len(names), T, scenario.dimension))
    for i, pos in enumerate(positions):
        out[i, : len(pos)] = pos
        out[i, len(pos) :] = pos[-1]  # a shorter trajectory holds its last position
    return out


def plan_settings(meta: dict[str, Any]) -> dict[str, Any]:
    """The planner settings that enter :func:`plan_fingerprint`, from plan.json content."""
    return {"rules": meta.get("rules"), "options": meta.get("options")}


def folder_fingerprint(directory: str | Path, scenario: Scenario, meta: dict[str, Any]) -> str:
    """The plan fingerprint (:mod:`lcgp_gtsam.model.fingerprint`) recomputed from the files
    of a plan directory as they are."""
    csv = (Path(directory) / TRAJECTORIES).read_bytes()
    return fingerprint_of_text(csv, scenario, meta.get("planner"), plan_settings(meta))


def fingerprint_verified(directory: str | Path, scenario: Scenario, meta: dict[str, Any]) -> bool:
    """Whether plan.json's ``fingerprint`` is reproduced by the folder's files and plan.json's
    planner and settings (so its ``planner`` field says who made these trajectories)."""
    stored = meta.get("fingerprint")
    return isinstance(stored, str) and folder_fingerprint(directory, scenario, meta) == stored


def current_fingerprint(directory: str | Path, scenario: Scenario, meta: dict[str, Any]) -> str:
    """The fingerprint readers identify a plan folder's plan by: plan.json's when the files
    reproduce it (:func:`fingerprint_verified`), else that of trajectories.csv and the scenario
    alone (no planner: what an evaluation of the files as they are records)."""
    if fingerprint_verified(directory, scenario, meta):
        return str(meta["fingerprint"])
    csv = (Path(directory) / TRAJECTORIES).read_bytes()
    return fingerprint_of_text(csv, scenario, None, None)


def plan_identities(directory: str | Path, scenario: Scenario, meta: dict[str, Any]) -> set[str]:
    """Every fingerprint that names the plan a folder holds now: :func:`current_fingerprint`,
    and those of its trajectories without a planner (what an evaluation of the arrays through
    the Python API records). A result recording another fingerprint is of another plan."""
    csv = (Path(directory) / TRAJECTORIES).read_bytes()
    traj = read_trajectories(Path(directory) / TRAJECTORIES, scenario)
    return {
        current_fingerprint(directory, scenario, meta),
        fingerprint_of_text(csv, scenario, None, None),
        plan_fingerprint(scenario, traj),
    }


def stale_results(directory: str | Path) -> list[str]:
    """The results of lcgp inside an existing plan directory (``evaluation/``, ``figures/``,
    ``check.txt``, ...): results of the plan there, which :func:`write_plan` removes with it."""
    check = [CHECK_TXT] if (Path(directory) / CHECK_TXT).is_file() else []
    return sorted([*check, *(f"{name}/" for name in results_inside(directory))])


def _written_by_plan(d: Path) -> bool:
    """A plan folder (trajectories.csv; plan.json names the kind), or a folder holding only
    the scenario to plan."""
    names = {p.name for p in d.iterdir()} - {SCENARIO, CHECK_TXT}
    return not names - set(results_inside(d)) or (d / TRAJECTORIES).is_file()


def write_plan(
    directory: str | Path, result: Any, scenario_text: str | None = None, *, force: bool = False
) -> Path:
    """Write a ``PlanResult`` as a plan directory; returns the directory.

    The folder is written atomically (:func:`lcgp_gtsam._atomic.replace_dir`): it holds the
    complete new plan or, after a failure or an interrupt, the complete old one. Replacing a
    plan directory removes what else it held (:func:`stale_results`: evaluations of the old
    plan); a folder holding anything else (a user's file, a folder of another kind) is refused
    (:func:`check_plan_target`) unless ``force``: then the plan's three files replace those of
    their names, the results of the old plan are removed and the rest is left. plan.json
    (:func:`plan_json`) carries the plan's ``fingerprint``
    (:func:`lcgp_gtsam.model.fingerprint.plan_fingerprint`).
    """
    out = Path(directory)
    with plan_lock(out):
        check_plan_target(out, force=force)
        stale = [name.rstrip("/") for name in stale_results(out)]
        meta = plan_json(result)
        csv = trajectories_frame(result.scenario.robot_names, result.trajectories).to_csv(
            index=False
        )
        meta["fingerprint"] = fingerprint_of_text(
            csv.encode("utf-8"), result.scenario, meta.get("planner"), plan_settings(meta)
        )

        def build(tmp: Path) -> None:
            (tmp / SCENARIO).write_text(scenario_text or result.scenario.to_yaml())
            (tmp / TRAJECTORIES).write_bytes(csv.encode("utf-8"))
            (tmp / PLAN).write_text(json.dumps(meta, indent=2) + "\n")

        write_folder(out, build, check=lambda d: check_plan_target(d, force=force), force=force)
        for name in stale:  # the old plan's results (after replace_dir: none left)
            if (out / name).is_dir():
                shutil.rmtree(out / name, ignore_errors=True)
            else:
                (out / name).unlink(missing_ok=True)
        return out


def plan_lock(directory: str | Path, field: str | None = None) -> FolderLock:
    """The lock of plan folder ``directory`` (:meth:`lcgp_gtsam._atomic.FolderLock.beside`:
    beside the folder, since a plan replaces the folder as a whole); held by ``write_plan``
    and by ``lcgp plan`` from before planning, so that a second writer is refused."""
    return FolderLock.beside(directory, field or str(directory))


def check_plan_target(out: Path, *, force: bool = False) -> None:
    """Refuse a folder that holds anything but a plan and the results of that plan (a user's
    file, a folder of another kind) unless ``force``, or whose results another process is
    writing."""
    if out.is_dir():
        for sub in (out, *(p for p in out.iterdir() if p.is_dir())):
            holder = FolderLock(sub).holder()
            if holder is not None:
                raise InputError(
                    str(out),
                    f"{sub} is being written by another process (pid {holder[0]} on "
                    f"{holder[1]}); wait for it to finish before planning into {out}",
                )
    check_output_folder(
        out,
        command="lcgp plan",
        field=str(out),
        own={SCENARIO, TRAJECTORIES, PLAN, CHECK_TXT, *results_inside(out)},
        written_by_us=_written_by_plan,
        force=force,
        kind_of=recorded_kind,
        own_kind="plan",
    )


def load_plan_dir(directory: str | Path) -> tuple[Scenario, np.ndarray, dict[str, Any]]:
    """Read a plan directory back: (scenario, trajectories, plan.json content or {})."""
    d = Path(directory)
    if not d.is_dir():
        raise InputError(str(d), "no such plan directory")
    if not (d / SCENARIO).is_file():
        raise InputError(str(d), f"has no {SCENARIO} (a plan directory holds its scenario)")
    if not (d / TRAJECTORIES).is_file():
        raise InputError(str(d), f"has no {TRAJECTORIES}")
    scenario = load_scenario(d / SCENARIO)
    traj = read_trajectories(d / TRAJECTORIES, scenario)
    meta: dict[str, Any] = {}
    if (d / PLAN).is_file():
        where = str(d / PLAN)
        try:
            meta = json.loads((d / PLAN).read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise InputError(where, f"not valid JSON ({exc.msg})") from None
        except UnicodeDecodeError:
            raise InputError(where, "not UTF-8 text") from None
        except (RecursionError, ValueError) as exc:
            raise InputError(where, f"not readable JSON ({type(exc).__name__})") from None
        if not isinstance(meta, dict):
            raise InputError(where, f"expected a JSON object, got {type(meta).__name__}")
        for key, kind, text in (("planner", str, "a string"), ("success", bool, "true or false")):
            if key in meta and not isinstance(meta[key], kind):
                raise InputError(f"{where}: {key}", f"must be {text}, got {show(meta[key])}")
    return scenario, traj, meta


def load_plan_result(directory: str | Path) -> PlanResult:
    """A ``PlanResult`` read back from a plan directory written by ``write_plan``."""
    scenario, traj, meta = load_plan_dir(directory)
    if not meta:
        raise InputError(str(directory), f"has no {PLAN}")
    try:
        return plan_from_json(scenario, traj, meta)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        problem = f"missing key {exc}" if isinstance(exc, KeyError) else show(str(exc))
        raise InputError(str(Path(directory) / PLAN), f"malformed ({problem})") from None


# -- plan.json <-> PlanResult -----------------------------------------------------------------

#: The keys of plan.json that hold fields of a ``PlanResult``, in the order written. Every
#: other key (but those of :data:`FOLDER_KEYS`) is planner-specific and goes to ``info``.
PLAN_KEYS = (
    "planner",
    "scenario",
    "success",
    "reason",
    "cause",
    "timing_s",
    "orderings_tried",
    "orderings",
    "timesteps",
    "robots",
    "mean_path_length_m",
    "lambda_min",
    "crlb",
)
#: Keys of plan.json about the folder rather than the plan: written by :func:`write_plan`.
FOLDER_KEYS = ("kind", "schema_version", "fingerprint", "inputs", "settings", "versions")


def _profile_json(values: np.ndarray | None) -> list[float | None] | None:
    """A per-timestep profile as JSON: infinities and NaN as null."""
    if values is None:
        return None
    return [None if not np.isfinite(v) else float(v) for v in values]


def _profile(values: Any) -> np.ndarray | None:
    """A profile read back (null means infinite: a singular FIM, or no non-anchors)."""
    if values is None:
        return None
    return np.array([np.inf if v is None else v for v in values], dtype=float)


def plan_json(result: PlanResult) -> dict[str, Any]:
    """The content of ``plan.json`` for ``result`` (without the trajectories, which go to a
    CSV, and without the ``fingerprint``, which :func:`write_plan` adds)."""
    names = result.scenario.robot_names
    lengths = result.path_lengths()
    arrivals = result.arrival_times()
    values: dict[str, Any] = {
        "planner": result.planner,
        "scenario": result.scenario.name,
        "success": result.success,
        "reason": result.reason,
        "cause": None if result.cause is None else result.cause.value,
        "timing_s": {k: round(v, TIMING_DECIMALS) for k, v in result.timing.items()},
        "orderings_tried": result.orderings_tried,
        "orderings": [
            {
                "order": a.order,
                "success": a.success,
                "failed_robot": a.failed_robot,
                "failed_timestep": a.failed_timestep,
                "reason": a.reason,
                "cause": None if a.cause is None else a.cause.value,
                "search_time_s": round(a.search_time, 6),
                "robots_planned": a.robots_planned,
            }
            for a in result.attempts
        ],
        "timesteps": result.num_timesteps,
        "robots": [
            {
                "name": n,
                "anchor": bool(result.scenario.robots[i].anchor),
                "planned": bool(result.planned[i]),
                "path_length_m": round(float(lengths[i]), 6),
                "arrival_t": int(arrivals[i]),
            }
            for i, n in enumerate(names)
        ],
        "mean_path_length_m": round(float(lengths[result.planned].mean()), 6)
        if result.planned.any()
        else None,
        "lambda_min": _profile_json(result.lambda_min),
        "crlb": _profile_json(result.crlb),
    }
    out: dict[str, Any] = folder_header(KIND, SCHEMA_VERSION)
    for key in PLAN_KEYS:
        if key in ("lambda_min", "crlb") and values[key] is None:
            continue  # a profile that was not computed is left out
        out[key] = values[key]
    info = {k: v for k, v in result.info.items() if k not in FOLDER_KEYS}
    out.update(info)
    out.update(
        provenance(
            inputs={"scenario": {"sha256": text_sha256(result.scenario.to_yaml())}},
            settings=plan_settings(info),
        )
    )
    return out


def plan_from_json(scenario: Scenario, traj: np.ndarray, meta: dict[str, Any]) -> PlanResult:
    """The ``PlanResult`` of plan.json content ``meta`` (:func:`plan_json` read back)."""
    from lcgp_gtsam.planning.result import OrderingAttempt, PlanResult

    names = scenario.robot_names
    planned = np.array(
        [r.get("planned", True) for r in meta.get("robots", [])] or [True] * len(names), dtype=bool
    )
    attempts = [
        OrderingAttempt(
            order=a["order"],
            success=a["success"],
            failed_robot=a.get("failed_robot"),
            failed_timestep=a.get("failed_timestep"),
            reason=a.get("reason"),
            cause=a.get("cause"),
            search_time=a.get("search_time_s", 0.0),
            robots_planned=a.get("robots_planned", 0),
        )
        for a in meta.get("orderings", [])
    ]
    own = set(PLAN_KEYS) | set(FOLDER_KEYS)
    return PlanResult(
        planner=meta["planner"],
        scenario=scenario,
        success=bool(meta["success"]),
        trajectories=traj,
        planned=planned,
        attempts=attempts,
        timing={k: float(v) for k, v in meta.get("timing_s", {}).items()},
        reason=meta.get("reason"),
        cause=meta.get("cause"),  # a text; None in folders written before it was recorded
        lambda_min=_profile(meta.get("lambda_min")),
        crlb=_profile(meta.get("crlb")),
        info={k: v for k, v in meta.items() if k not in own},
    )
