"""What a closed-loop run did, measured at the true positions.

Per run and timestep t (a "step" is the motion t -> t + 1, straight at constant velocity):

- the LC: lambda_min and trace(F^-1) of the FIM of the true configuration (recorded while the
  run was simulated) against the scenario's bounds (``satisfied_measures``);
- collisions, obstacle intrusions and bounds exits: the violations that
  :func:`~lcgp_gtsam.planning.trajectory_check.check_trajectories` finds in the executed true
  trajectories with ``motion="continuous"`` (two robots closer than 2 robot_radius at or
  between timesteps, a step closer than robot_radius to an obstacle, a position outside the
  bounds). The checker is given
  the scenario with every robot as an anchor, so that it checks the geometry only (the LC is
  measured above, on the same FIM definition);
- ``min_separation``: the closest approach of any two robots during step t; ``min_clearance``:
  the smallest distance of any robot's step t to an obstacle (exact discs and polygons;
  negative inside a disc);
  ``deviation``: the largest distance of a robot from its planned position;
- the estimation error ``e_t``: the mean over the non-anchors of ``||estimate - true||`` at a
  localized timestep (NaN otherwise), as in :mod:`lcgp_gtsam.montecarlo.metrics`.

Per run: ALE (mean of ``e_t``), MLE (max), availability (fraction of localized timesteps),
the fraction of timesteps violating the LC, the counts of collisions, intrusions and bounds
exits (checker violations, one per robot or pair and step), ``safe`` (none of the three), the
final distance of the non-anchors to their goals (mean and max), the mean executed path length
per robot, and the replans. Events: one row per collision, intrusion, bounds exit and
LC-violating timestep with its depth (how far the figure is on the wrong side: 2r minus the
closest approach, r minus the clearance, the distance outside the bounds, and the largest
shortfall of the LC measures, beta - lambda_min or alpha + trace(F^-1)).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import shapely

from lcgp_gtsam.execution.closed_loop import RunRecord
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.model.segment_clearance import circle_clearance
from lcgp_gtsam.montecarlo import metrics
from lcgp_gtsam.planning.trajectory_check import check_trajectories

#: The checker's violation kinds counted per run, and their column names.
GEOMETRY_KINDS = {"collision": "collisions", "obstacle": "intrusions", "bounds": "bounds_exits"}
EVENT_KINDS: tuple[str, ...] = ("collision", "intrusion", "bounds", "lc")
EVENT_COLUMNS = ["run", "t", "kind", "robots", "depth"]


@dataclass
class RunMeasures:
    """One run's row of runs.csv, its rows of timesteps.csv and of events.csv."""

    row: dict[str, Any]
    timesteps: pd.DataFrame
    events: pd.DataFrame


def geometry_scenario(scenario: Scenario) -> Scenario:
    """``scenario`` with every robot an anchor: the checker then skips the LC."""
    robots = tuple(dataclasses.replace(r, anchor=True) for r in scenario.robots)
    return dataclasses.replace(scenario, robots=robots)


def _steps(traj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (n, S, d) of every step of (n, T, d) trajectories (S = max(T - 1, 1))."""
    if traj.shape[1] > 1:
        return traj[:, :-1], traj[:, 1:]
    return traj, traj


def closest_approach(traj: np.ndarray) -> np.ndarray:
    """(S, n, n) closest approach of every robot pair during every step (inf on the diagonal)."""
    a, b = _steps(traj)
    r0 = a[:, None] - a[None, :]  # (n, n, S, d)
    dv = (b[:, None] - b[None, :]) - r0
    aa = np.sum(dv * dv, axis=-1)
    bb = np.sum(r0 * dv, axis=-1)
    s = np.clip(np.divide(-bb, aa, out=np.zeros_like(aa), where=aa > 0), 0.0, 1.0)
    r = r0 + s[..., None] * dv
    dist = np.sqrt(np.sum(r * r, axis=-1)).transpose(2, 0, 1)
    n = traj.shape[0]
    dist[:, np.arange(n), np.arange(n)] = np.inf
    return dist


def obstacle_clearance(scenario: Scenario, traj: np.ndarray) -> np.ndarray:
    """(n, S) distance of each robot's step to the nearest obstacle (inf without obstacles):
    signed for discs (a step through a disc is negative, by how deep it gets), 0 for a step
    that touches or enters a polygon."""
    a, b = _steps(traj[..., :2])
    n, S, _ = a.shape
    pa, pb = a.reshape(-1, 2), b.reshape(-1, 2)
    out = np.full(n * S, np.inf)
    circles = scenario.circle_obstacles()
    if len(circles):
        out = circle_clearance(
            np.ascontiguousarray(pa), np.ascontiguousarray(pb), np.ascontiguousarray(circles)
        )
    polys = [shapely.Polygon(p) for ob in scenario.obstacles for p in ob.polygons()]
    if polys:
        lines = shapely.linestrings(np.stack([pa, pb + 1e-12], axis=1))
        for poly in polys:
            out = np.minimum(out, shapely.distance(poly, lines))
    return out.reshape(n, S)


def _outside(scenario: Scenario, point: np.ndarray) -> float:
    lo = np.array([b[0] for b in scenario.bounds])
    hi = np.array([b[1] for b in scenario.bounds])
    return float(np.max(np.maximum(lo - point, point - hi)))


def lc_shortfall(scenario: Scenario, lam: np.ndarray, trace_inv: np.ndarray) -> np.ndarray:
    """How far the LC measures are on the wrong side of the active bounds (> 0: violated)."""
    c = scenario.constraints
    out = np.full(np.shape(lam), -np.inf)
    if c.active_e_bound is not None:
        out = np.maximum(out, c.active_e_bound - np.asarray(lam))
    if c.a_bound is not None:
        out = np.maximum(out, float(c.a_bound) + np.asarray(trace_inv))
    return out


def measure_run(scenario: Scenario, record: RunRecord) -> RunMeasures:
    """The measures of one run (see the module docstring)."""
    names = scenario.robot_names
    index = {name: i for i, name in enumerate(names)}
    anchors = scenario.anchors
    na = np.flatnonzero(~anchors)
    traj = np.ascontiguousarray(np.transpose(record.true, (1, 0, 2)))  # (n, T, d)
    n, T, _ = traj.shape
    radius = scenario.robot_radius

    report = check_trajectories(geometry_scenario(scenario), traj, motion="continuous")
    sep = closest_approach(traj)
    clearance = obstacle_clearance(scenario, traj)
    lam, trace = record.lambda_min, record.trace_inv
    lc_ok = scenario.constraints.satisfied_measures(lam, trace)
    shortfall = lc_shortfall(scenario, lam, trace)

    events: list[tuple[int, int, str, str, float]] = []
    per_t = {kind: np.zeros(T, dtype=np.int64) for kind in GEOMETRY_KINDS}
    for v in report.violations:
        if v.kind not in GEOMETRY_KINDS:
            continue
        per_t[v.kind][v.t] += 1
        who = [index[r] for r in v.robots]
        if v.kind == "collision":
            depth = 2 * radius - float(sep[min(v.t, sep.shape[0] - 1), who[0], who[1]])
            kind = "collision"
        elif v.kind == "obstacle":
            depth = radius - float(clearance[who[0], min(v.t, clearance.shape[1] - 1)])
            kind = "intrusion"
        else:
            depth = _outside(scenario, traj[who[0], v.t])
            kind = "bounds"
        events.append((record.run, int(v.t), kind, " ".join(v.robots), depth))
    for t in np.flatnonzero(~lc_ok).tolist():
        events.append((record.run, int(t), "lc", "", float(shortfall[t])))
    events.sort(key=lambda e: (e[1], EVENT_KINDS.index(e[2]), e[3]))
    event_frame = pd.DataFrame(events, columns=EVENT_COLUMNS)

    err = metrics.robot_errors(record.belief[:, na], record.true[:, na])  # (T, m)
    err[~record.localized] = np.nan
    e = err.mean(axis=1) if na.size else np.zeros(T)
    step_sep = sep.min(axis=(1, 2)) if n > 1 else np.full(sep.shape[0], np.inf)
    step_clear = clearance.min(axis=0)
    pad = T - step_sep.shape[0]  # the last timestep has no step of its own
    deviation = np.sqrt(np.sum((record.true - record.planned) ** 2, axis=2)).max(axis=1)
    timesteps = pd.DataFrame(
        {
            "run": record.run,
            "t": np.arange(T),
            "lambda_min": lam,
            "lc_ok": lc_ok,
            "localized": record.localized,
            "error": e,
            "deviation": deviation,
            "min_separation": np.concatenate([step_sep, np.full(pad, np.nan)]),
            "min_clearance": np.concatenate([step_clear, np.full(pad, np.nan)]),
            "collisions": per_t["collision"],
            "intrusions": per_t["obstacle"],
            "bounds_exits": per_t["bounds"],
        }
    )
    goals = scenario.goals[na]
    goal_error = np.sqrt(np.sum((record.true[-1, na] - goals) ** 2, axis=1))
    counts = {col: int(per_t[kind].sum()) for kind, col in GEOMETRY_KINDS.items()}
    ale, mle, _ = metrics.trial_metrics(e[None, :])
    row: dict[str, Any] = {
        "run": record.run,
        "timesteps": T,
        "lc_violating_fraction": float((~lc_ok).mean()),
        **counts,
        "safe": not any(counts.values()),
        "min_lambda": float(np.min(lam)),
        "min_separation": float(np.min(step_sep)),
        "min_clearance": float(np.min(step_clear)),
        "goal_error_mean": float(goal_error.mean()) if goal_error.size else 0.0,
        "goal_error_max": float(goal_error.max()) if goal_error.size else 0.0,
        "ale": float(ale[0]),
        "mle": float(mle[0]),
        "availability": float(record.localized.mean()),
        "path_length": metrics.average_distance(traj),
        "replans": len(record.replans),
        "replans_failed": sum(not r.success for r in record.replans),
    }
    return RunMeasures(row=row, timesteps=timesteps, events=event_frame)
