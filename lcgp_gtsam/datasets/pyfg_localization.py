"""Localize a PyFactorGraph problem and describe the result as a localization folder.

:func:`localize_pyfg` reads a ``.pyfg`` file (or takes a
:class:`~lcgp_gtsam.model.pose_range_log.PoseRangeLog`), solves it with
:func:`~lcgp_gtsam.estimation.pose_range_smoother.smooth_pose_ranges` and writes the folder
of ``lcgp localize`` (:func:`~lcgp_gtsam.io.localization_dir.write_localization`, source
``dataset``):

- ``estimates.csv``: ``robot,t,time,x,y[,z],status,std_*,cov_*`` per pose vertex, with
  ``heading`` (2-D) and, where the file holds ground truth, ``true_*`` and ``error``;
- ``summary.json``: RMSE per robot and overall (also after a rigid alignment, as evo's ``-a``)
  and the dead reckoning's, where the vertices are ground truth; the range residuals at the
  estimate; the record counts (``EDGE_SE2_XY`` records are counted and not used), settings,
  the input's SHA-256, versions and time;
- ``scenario.yaml``: the problem as a scenario (:func:`pose_log_scenario`): the beacons as
  static anchors, each robot from its first to its last vertex.

The vertices are ground truth unless they are the dead reckoning of the odometry
(:func:`~lcgp_gtsam.estimation.pose_range_smoother.vertices_are_dead_reckoning`); the only
ground truth an estimate uses is a robot's first vertex, and only with a ``file`` start.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.pose_range_smoother import (
    PoseRangeEstimate,
    PoseRangeSettings,
    smooth_pose_ranges,
    used_relative_positions,
    vertices_are_dead_reckoning,
)
from lcgp_gtsam.model.pose_range_log import PoseRangeLog
from lcgp_gtsam.model.scenario import Scenario

__all__ = [
    "aligned_rmse",
    "estimates_table",
    "localize_pyfg",
    "pose_log_scenario",
    "pyfg_summary",
    "range_inliers",
]

_AXES = ("x", "y", "z")
#: Margin (m) of a problem's scenario world around the vertices and the beacons.
WORLD_MARGIN = 5.0
#: Robot radius (m) of a problem's scenario, unless its beacons and robots start or end closer.
ROBOT_RADIUS = 0.2
#: A range residual beyond this many of its sigmas is counted as an outlier in the summary.
OUTLIER_SIGMAS = 3.0


def pose_log_scenario(
    log: PoseRangeLog, name: str, positions: np.ndarray | None = None
) -> Scenario:
    """A problem as a scenario: its beacons as static anchors, each robot from its first to
    its last vertex (or of ``positions`` (N, d), the rows of ``log.poses``), in a world
    spanning them and the beacons; the sensing radius covers the whole world, the range
    sigma is the ranges' RMS sigma and the robot radius :data:`ROBOT_RADIUS`, or less than half
    the smallest gap between two starts or two goals (beacons that stand close together)."""
    d = log.dimension
    pos = log.positions() if positions is None else positions
    beacons = log.beacon_positions()
    points = np.vstack([pos, beacons]) if len(beacons) else pos
    low = np.floor(points.min(axis=0) - WORLD_MARGIN)
    high = np.ceil(points.max(axis=0) + WORLD_MARGIN)
    robots: list[dict[str, Any]] = [
        {"name": b, "start": p.tolist(), "goal": p.tolist(), "anchor": True}
        for b, p in zip(log.beacon_names, beacons, strict=True)
    ]
    chain = log.poses.assign(_row=np.arange(len(log.poses))).sort_values(["robot", "t"])
    for robot in log.robots:
        rows = chain.loc[chain["robot"] == robot, "_row"].to_numpy()
        robots.append(
            {"name": robot, "start": pos[rows[0]].tolist(), "goal": pos[rows[-1]].tolist()}
        )
    sig = log.range_sigmas()
    sigma = float(np.sqrt(np.mean(sig**2))) if sig.size else 1.0
    radius = ROBOT_RADIUS
    for which in ("start", "goal"):
        gap = _smallest_gap(np.array([r[which] for r in robots], dtype=float))
        if gap > 0:
            radius = min(radius, 0.45 * gap)
    return Scenario.from_dict(
        {
            "name": name,
            "description": f"{name}: a PyFactorGraph problem (beacons as anchors)",
            "dimension": d,
            "bounds": {a: [float(low[k]), float(high[k])] for k, a in enumerate(_AXES[:d])},
            "robots": robots,
            "sensing_radius": float(np.ceil(np.linalg.norm(high - low))),
            "robot_radius": radius,
            "noise": {"model": "gaussian", "sigma": sigma},
        },
        source=name,
    )


def _smallest_gap(points: np.ndarray) -> float:
    """The smallest distance between two of ``points`` (inf for fewer than two)."""
    from scipy.spatial import cKDTree

    if len(points) < 2:
        return math.inf
    dist, _ = cKDTree(points).query(points, k=2)
    return float(dist[:, 1].min())


def aligned_rmse(estimate: np.ndarray, truth: np.ndarray) -> float:
    """RMSE after the rigid motion (rotation and translation, no scale) that best maps the
    estimate onto the truth (Umeyama / Kabsch, as evo's ``-a``)."""
    ok = np.isfinite(estimate).all(axis=1) & np.isfinite(truth).all(axis=1)
    a, b = estimate[ok], truth[ok]
    if len(a) == 0:
        return math.nan
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    u, _, vt = np.linalg.svd((b - cb).T @ (a - ca))
    sign = np.ones(a.shape[1])
    sign[-1] = np.sign(np.linalg.det(u @ vt)) or 1.0
    rot = u @ np.diag(sign) @ vt
    moved = (a - ca) @ rot.T + cb
    return float(np.sqrt(np.mean(np.sum((moved - b) ** 2, axis=1))))


def _rmse(err: np.ndarray) -> float:
    err = err[np.isfinite(err)]
    return float(np.sqrt(np.mean(err**2))) if err.size else math.nan


def estimates_table(log: PoseRangeLog, est: PoseRangeEstimate, has_truth: bool) -> pd.DataFrame:
    """The ``estimates.csv`` frame of an estimate (rows of ``log.poses``, robot-major)."""
    d = log.dimension
    frame = pd.DataFrame(
        {
            "robot": log.poses["robot"].to_numpy(dtype=object),
            "t": log.poses["t"].to_numpy(dtype=np.int64),
            "time": log.poses["time"].to_numpy(dtype=float),
        }
    )
    for k in range(d):
        frame[_AXES[k]] = est.positions[:, k]
    if d == 2:
        frame["heading"] = est.headings
    frame["status"] = est.status
    for k in range(d):
        frame[f"std_{_AXES[k]}"] = np.sqrt(est.covariances[:, k, k])
    for p in range(d):
        for q in range(p + 1, d):
            frame[f"cov_{_AXES[p]}{_AXES[q]}"] = est.covariances[:, p, q]
    if has_truth:
        truth = log.positions()
        for k in range(d):
            frame[f"true_{_AXES[k]}"] = truth[:, k]
        frame["error"] = np.linalg.norm(est.positions - truth, axis=1)
    rank = {r: i for i, r in enumerate(log.robots)}
    order = np.lexsort((frame["t"].to_numpy(), frame["robot"].map(rank).to_numpy()))
    return frame.iloc[order].reset_index(drop=True)


def range_inliers(residuals: np.ndarray, sigmas: np.ndarray) -> dict[str, Any]:
    """The range residuals within :data:`OUTLIER_SIGMAS` of each range's own sigma: their RMS
    (``range_residual_inlier_rms_m``) and the count of the others (``range_outliers``), so a
    few gross errors (acoustic multipath, a non-line-of-sight UWB range) neither hide behind
    nor dominate the RMS of all residuals."""
    ok = np.isfinite(residuals)
    inlier = ok & (np.abs(residuals) <= OUTLIER_SIGMAS * sigmas)
    return {
        "range_outlier_sigmas": OUTLIER_SIGMAS,
        "range_outliers": int(np.sum(ok & ~inlier)),
        "range_residual_inlier_rms_m": _rmse(residuals[inlier]),
    }


def pyfg_summary(
    log: PoseRangeLog, est: PoseRangeEstimate, has_truth: bool, seconds: float
) -> dict[str, Any]:
    """The accuracy and consistency of an estimate (the ``summary.json`` numbers)."""
    res = est.range_residuals
    sig = log.range_sigmas()
    ok = np.isfinite(res)
    out: dict[str, Any] = {
        "dimension": log.dimension,
        "robots": log.robots,
        "records": log.counts(),
        "unused_records": {
            "relative_positions": len(log.relative_positions)
            - used_relative_positions(log, est.settings)
        },
        "estimator": est.settings.to_dict(),
        "starts": est.starts,
        "ground_truth": (
            "the pose vertices"
            if has_truth
            else "none: the pose vertices are the dead reckoning of the odometry"
        ),
        "ground_truth_used": sorted(r for r, s in est.starts.items() if s == "file"),
        "status": {
            str(k): int(v) for k, v in zip(*np.unique(est.status, return_counts=True), strict=True)
        },
        "iterations": est.iterations,
        "final_error": est.final_error,
        "range_residual_rms_m": _rmse(res),
        "range_residual_median_abs_m": float(np.median(np.abs(res[ok]))) if ok.any() else math.nan,
        "range_residual_mad_sigma_m": (
            float(1.4826 * np.median(np.abs(res[ok] - np.median(res[ok]))))
            if ok.any()
            else math.nan
        ),
        "range_sigma_rms_m": float(np.sqrt(np.mean(sig**2))) if sig.size else math.nan,
        **range_inliers(res, sig),
        "beacon_biases_m": est.beacon_biases,
        "range_scale": est.range_scale if math.isfinite(est.range_scale) else None,
        "notes": est.notes,
        "seconds": seconds,
    }
    if sig.size:
        out["range_residual_rms_over_sigma"] = (
            out["range_residual_rms_m"] / out["range_sigma_rms_m"]
        )
    if has_truth:
        truth = log.positions()
        err = np.linalg.norm(est.positions - truth, axis=1)
        dr = np.linalg.norm(est.dead_reckoning - truth, axis=1)
        robots = log.poses["robot"].to_numpy()
        out["rmse_m"] = _rmse(err)
        out["rmse_aligned_m"] = aligned_rmse(est.positions, truth)
        out["dead_reckoning_rmse_m"] = _rmse(dr)
        out["rmse_per_robot_m"] = {r: _rmse(err[robots == r]) for r in log.robots}
        out["dead_reckoning_rmse_per_robot_m"] = {r: _rmse(dr[robots == r]) for r in log.robots}
    return out


def localize_pyfg(
    source: str | Path | PoseRangeLog,
    out_dir: str | Path | None = None,
    *,
    settings: PoseRangeSettings | None = None,
    name: str | None = None,
    progress: bool = False,
    force: bool = False,
) -> tuple[pd.DataFrame, dict[str, Any], PoseRangeEstimate]:
    """Localize a ``.pyfg`` file or a log; write ``out_dir`` (when given) as the folder of
    ``lcgp localize`` (``force``: into a folder holding other files too, see
    :func:`~lcgp_gtsam.io.localization_dir.write_localization`). Returns (estimates frame,
    summary, estimate)."""
    from tqdm.auto import tqdm

    from lcgp_gtsam.io.localization_dir import write_localization
    from lcgp_gtsam.io.provenance import input_files, provenance
    from lcgp_gtsam.io.pyfg import read_pyfg

    inputs: dict[str, Any] = {}
    if isinstance(source, PoseRangeLog):
        log = source
        label = name or "pose-range-log"
    else:
        path = Path(source)
        log = read_pyfg(path)
        inputs = input_files({"pyfg": path})
        label = name or path.stem
    s = PoseRangeSettings() if settings is None else settings
    if not isinstance(s, PoseRangeSettings):
        raise InputError("settings", "expected PoseRangeSettings")
    has_truth = not vertices_are_dead_reckoning(log)
    start = time.perf_counter()
    show = progress and s.method == "isam2"
    with tqdm(total=len(log.poses), desc="isam2", unit="pose", disable=not show) as bar:
        est = smooth_pose_ranges(log, s, progress=bar.update)
    seconds = time.perf_counter() - start
    summary: dict[str, Any] = {"dataset": label, "format": "pyfg"}
    summary.update(pyfg_summary(log, est, has_truth, seconds))
    located = np.isfinite(est.positions).all()
    scenario = pose_log_scenario(log, label, None if has_truth or not located else est.positions)
    summary["scenario"] = scenario.name
    summary.update(provenance(inputs=inputs, settings=s.to_dict()))
    frame = estimates_table(log, est, has_truth)
    if out_dir is not None:
        write_localization(
            Path(out_dir),
            estimates=frame,
            scenario_text=scenario.to_yaml(),
            source="dataset",
            summary=summary,
            force=force,
        )
    return frame, summary, est
