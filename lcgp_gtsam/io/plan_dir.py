"""Result files: ``trajectories.csv``, ``plan.json`` and the plan directory that holds them.

A plan directory is what ``lcgp plan`` writes and what ``lcgp check`` / ``lcgp evaluate`` read:

    DIR/scenario.yaml      the scenario the plan is for (a copy, so the folder is self-contained)
    DIR/trajectories.csv   robot,t,x,y[,z]: one row per robot and timestep, tidy for pandas
    DIR/plan.json          planner, success, timing, orderings tried, per-robot lengths, ...

Readers validate what they read and raise ``InputError`` naming the file and the problem.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.model.scenario import AXES, Scenario
from lcgp_gtsam.model.schema import load_scenario

TRAJECTORIES = "trajectories.csv"
PLAN = "plan.json"
SCENARIO = "scenario.yaml"


def trajectories_frame(names: list[str], trajectories: np.ndarray) -> pd.DataFrame:
    """Tidy frame (robot, t, x, y[, z]) of (n, T, d) trajectories."""
    n, T, d = trajectories.shape
    frame = pd.DataFrame({"robot": np.repeat(names, T), "t": np.tile(np.arange(T), n)})
    for k in range(d):
        frame[AXES[k]] = trajectories[:, :, k].ravel()
    return frame


def write_trajectories(path: str | Path, names: list[str], trajectories: np.ndarray) -> None:
    # default float format is the shortest repr: the file round-trips the plan exactly
    trajectories_frame(names, trajectories).to_csv(path, index=False)


def read_trajectories(path: str | Path, scenario: Scenario) -> np.ndarray:
    """Read a trajectories CSV for ``scenario``: (n, T, d) in the scenario's robot order."""
    src = str(path)
    p = Path(path)
    if not p.is_file():
        raise InputError(src, "no such trajectories file")
    try:
        frame = pd.read_csv(p)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise InputError(src, f"not a readable CSV ({str(exc).splitlines()[0]})") from None
    axes = list(AXES[: scenario.dimension])
    missing = [c for c in ["robot", "t", *axes] if c not in frame.columns]
    if missing:
        raise InputError(
            src, f"missing column(s) {', '.join(missing)} (expected robot,t,{','.join(axes)})"
        )
    if frame.empty:
        raise InputError(src, "has no rows")
    frame["robot"] = frame["robot"].astype(str)
    names = scenario.robot_names
    in_file = set(frame["robot"])
    unknown = sorted(in_file - set(names))
    if unknown:
        raise InputError(src, f"robot {unknown[0]!r} is not in scenario {scenario.name!r}")
    absent = [n for n in names if n not in in_file]
    if absent:
        raise InputError(src, f"no rows for robot {absent[0]!r} of scenario {scenario.name!r}")
    if not np.issubdtype(frame["t"].dtype, np.integer):
        raise InputError(f"{src}: t", "must hold whole timesteps 0, 1, 2, ...")
    for c in axes:
        values = pd.to_numeric(frame[c], errors="coerce")
        bad = ~np.isfinite(values.to_numpy(dtype=float))
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise InputError(
                f"{src}: {c}",
                f"not a finite number in data row {row + 1} "
                f"(robot {frame['robot'].iloc[row]}, "
                f"t={frame['t'].iloc[row]})",
            )
        frame[c] = values
    lengths = frame.groupby("robot")["t"].agg(["min", "max", "count", "nunique"])
    T = int(lengths["max"].max()) + 1
    out = np.empty((len(names), T, scenario.dimension))
    for i, name in enumerate(names):
        rows = frame[frame["robot"] == name].sort_values("t")
        ts = rows["t"].to_numpy()
        if len(ts) != len(np.unique(ts)):
            raise InputError(f"{src}: t", f"robot {name} has a repeated timestep")
        if ts[0] != 0 or np.any(np.diff(ts) != 1):
            gap = 0 if ts[0] != 0 else int(ts[np.flatnonzero(np.diff(ts) != 1)[0]] + 1)
            raise InputError(f"{src}: t", f"robot {name} has a gap: timestep {gap} is missing")
        pos = rows[axes].to_numpy(dtype=float)
        out[i, : len(pos)] = pos
        out[i, len(pos) :] = pos[-1]  # a shorter trajectory holds its last position
    return out


def write_plan(directory: str | Path, result: Any, scenario_text: str | None = None) -> Path:
    """Write a ``PlanResult`` as a plan directory; returns the directory."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    (out / SCENARIO).write_text(scenario_text or result.scenario.to_yaml())
    write_trajectories(out / TRAJECTORIES, result.scenario.robot_names, result.trajectories)
    (out / PLAN).write_text(json.dumps(result.to_dict(), indent=2) + "\n")
    return out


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
        try:
            meta = json.loads((d / PLAN).read_text())
        except json.JSONDecodeError as exc:
            raise InputError(str(d / PLAN), f"not valid JSON ({exc.msg})") from None
    return scenario, traj, meta


def load_plan_result(directory: str | Path):
    """A ``PlanResult`` read back from a plan directory written by ``write_plan``."""
    from lcgp_gtsam.planning.result import OrderingAttempt, PlanResult

    scenario, traj, meta = load_plan_dir(directory)
    if not meta:
        raise InputError(str(directory), f"has no {PLAN}")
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
    lam = meta.get("lambda_min")
    known = {
        "planner",
        "scenario",
        "success",
        "reason",
        "timing_s",
        "orderings_tried",
        "orderings",
        "timesteps",
        "robots",
        "mean_path_length_m",
        "lambda_min",
    }
    return PlanResult(
        planner=meta["planner"],
        scenario=scenario,
        success=bool(meta["success"]),
        trajectories=traj,
        planned=planned,
        attempts=attempts,
        timing={k: float(v) for k, v in meta.get("timing_s", {}).items()},
        reason=meta.get("reason"),
        lambda_min=None
        if lam is None
        else np.array([np.inf if v is None else v for v in lam], dtype=float),
        info={k: v for k, v in meta.items() if k not in known},
    )
