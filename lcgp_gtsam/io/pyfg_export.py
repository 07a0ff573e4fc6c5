"""A range-log folder (``lcgp simulate-ranges``) as a PyFactorGraph problem, for ``.pyfg`` export.

:func:`range_log_folder_pose_log` turns the folder's ``scenario.yaml``, ``ranges.csv``,
``anchors.csv``, ``truth.csv`` and ``odometry.csv`` into a
:class:`~lcgp_gtsam.model.pose_range_log.PoseRangeLog`:

- every robot that is not an anchor becomes a robot letter (A, B, ... without L, in scenario
  order) with one pose vertex per timestep at its ``truth.csv`` position, heading along its
  motion (:func:`~lcgp_gtsam.estimation.smoother.initial_headings`), time ``t * dt``;
- every anchor becomes a known beacon ``L0``, ``L1``, ... (anchors must stand still);
- unicycle odometry ``(distance, heading_change)`` becomes ``EDGE_SE2 (distance, 0,
  heading_change)`` with covariance ``diag(s^2, s^2, h^2)``, the odometry sigmas of the
  folder's ``summary.json`` (the smoother's model of such a step); world-frame displacements
  have no ``.pyfg`` record and are refused;
- every range becomes an ``EDGE_RANGE`` with its sigma (the ``sigma`` column, else the
  scenario's estimator sigma).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.smoother import initial_headings
from lcgp_gtsam.io.log_csv import read_log_csv
from lcgp_gtsam.model.pose_range_log import BEACON_PREFIX, PoseRangeLog, cov_columns
from lcgp_gtsam.model.range_log import (
    odometry_form,
    parse_odometry,
    parse_positions,
    parse_range_log,
)
from lcgp_gtsam.model.scenario import load_scenario

__all__ = ["range_log_folder_pose_log", "robot_letters"]

_LETTERS = [c for c in "ABCDEFGHIJKMNOPQRSTUVWXYZ"]


def robot_letters(count: int) -> list[str]:
    """The ``.pyfg`` letters of ``count`` robots (at most 25: L names beacons)."""
    if count > len(_LETTERS):
        raise InputError(
            "robots", f"a .pyfg file holds at most {len(_LETTERS)} robots, got {count}"
        )
    return _LETTERS[:count]


def _summary(directory: Path) -> dict[str, object]:
    path = directory / "summary.json"
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except ValueError:
        raise InputError(str(path), "not valid JSON") from None
    return data if isinstance(data, dict) else {}


def _sigma(summary: dict[str, object], key: str, default: float | None) -> float:
    value = summary.get(key, default)
    if not isinstance(value, int | float) or not value > 0:
        raise InputError(
            f"summary.json: {key}",
            f"needs a positive odometry sigma for the .pyfg covariance, got {value!r}",
        )
    return float(value)


def range_log_folder_pose_log(directory: str | Path) -> PoseRangeLog:
    """The range-log folder ``directory`` as a :class:`PoseRangeLog` (see the module)."""
    d = Path(directory)
    if not d.is_dir():
        raise InputError(str(d), "no such range-log folder")
    for name in ("scenario.yaml", "ranges.csv", "truth.csv"):
        if not (d / name).is_file():
            raise InputError(str(d), f"has no {name} (a folder of lcgp simulate-ranges)")
    scenario = load_scenario(d / "scenario.yaml")
    dim = scenario.dimension
    anchors_csv = read_log_csv(d / "anchors.csv") if (d / "anchors.csv").is_file() else None
    rlog = parse_range_log(
        scenario,
        read_log_csv(d / "ranges.csv", ("robot_a", "robot_b")),
        anchors_csv,
        ranges_source=str(d / "ranges.csv"),
        anchors_source=str(d / "anchors.csv"),
        span=True,
    )
    anc = np.asarray(scenario.anchors, dtype=bool)
    if not np.allclose(rlog.anchor_positions, rlog.anchor_positions[:1], rtol=0, atol=0):
        raise InputError(str(d / "anchors.csv"), "moving anchors have no .pyfg record")
    times = rlog.times
    truth = parse_positions(
        scenario, read_log_csv(d / "truth.csv"), times, np.ones(anc.shape, dtype=bool),
        source=str(d / "truth.csv"), what="a robot",
    )  # fmt: skip
    robots = np.flatnonzero(~anc)
    letters = robot_letters(robots.size)
    name_of: dict[int, tuple[str, bool]] = {
        int(r): (letters[k], True) for k, r in enumerate(robots)
    }
    for k, r in enumerate(np.flatnonzero(anc)):
        name_of[int(r)] = (f"{BEACON_PREFIX}{k}", False)
    dt = float(getattr(scenario, "dt", 1.0))
    xyz = ["x", "y", "z"][:dim]
    headings = initial_headings(truth[:, robots, :2])
    pose_rows = []
    for k, r in enumerate(robots):
        for s, t in enumerate(times.tolist()):
            p = truth[s, r]
            if dim == 2:
                pose_rows.append([letters[k], t, t * dt, p[0], p[1], headings[s, k]])
            else:
                pose_rows.append([letters[k], t, t * dt, *p, 0.0, 0.0, 0.0, 1.0])
    pose_cols = ["x", "y", "theta"] if dim == 2 else ["x", "y", "z", "qx", "qy", "qz", "qw"]
    poses = pd.DataFrame(pose_rows, columns=["robot", "t", "time", *pose_cols])
    beacon_xyz = rlog.anchor_positions[0]
    beacons = pd.DataFrame(
        [[f"{BEACON_PREFIX}{k}", *beacon_xyz[k]] for k in range(beacon_xyz.shape[0])],
        columns=["robot", *xyz],
    )
    odo_cols = ["robot", "t", "robot_to", "t_to", "time"]
    if dim == 2:
        odo_cols += ["dx", "dy", "dtheta", *cov_columns(2)]
    else:
        odo_cols += ["dx", "dy", "dz", "qx", "qy", "qz", "qw", *cov_columns(3)]
    odo_rows: list[list[object]] = []
    if (d / "odometry.csv").is_file():
        frame = read_log_csv(d / "odometry.csv")
        if odometry_form(frame, source=str(d / "odometry.csv")) != "unicycle":
            raise InputError(
                str(d / "odometry.csv"),
                "world-frame displacements have no .pyfg record: simulate with "
                "--odometry-form unicycle",
            )
        odo = parse_odometry(scenario, frame, times, source=str(d / "odometry.csv"))
        summary = _summary(d)
        s_odo = _sigma(summary, "odometry_sigma", None)
        h = _sigma(summary, "odometry_heading_sigma", None)
        cov = [s_odo**2, 0.0, 0.0, s_odo**2, 0.0, h * h]
        for k, r in enumerate(robots):
            for step, t in enumerate(times[:-1].tolist()):
                dist, turn = odo[step, r]
                if np.isfinite(dist):
                    odo_rows.append(
                        [letters[k], t, letters[k], t + 1, t * dt, dist, 0.0, turn, *cov]
                    )
    odometry = pd.DataFrame(odo_rows, columns=odo_cols)
    sigma_default = float(scenario.range_model.sigma)
    range_rows = []
    for t, (pairs, z, sig) in zip(times.tolist(), rlog.steps, strict=True):
        for (i, j), zk, sk in zip(pairs.tolist(), z.tolist(), sig.tolist(), strict=True):
            a, a_pose = name_of[i]
            b, b_pose = name_of[j]
            sk = sk if np.isfinite(sk) else sigma_default
            range_rows.append([t if a_pose else -1, a, b, t if b_pose else -1, zk, sk, t * dt])
    ranges = pd.DataFrame(
        range_rows, columns=["t", "robot_a", "robot_b", "t_b", "range", "sigma", "time"]
    )
    empty_pose_priors = pd.DataFrame(columns=["robot", "t", "time", *pose_cols, *cov_columns(dim)])
    empty_beacon_priors = pd.DataFrame(columns=["robot", "time", *xyz, *cov_columns(dim, False)])
    empty_rel = pd.DataFrame(
        columns=["robot", "t", "beacon", "time", *xyz, *cov_columns(dim, False)]
    )
    return PoseRangeLog(
        dimension=dim,
        poses=poses,
        beacons=beacons,
        odometry=odometry,
        ranges=ranges,
        pose_priors=empty_pose_priors,
        beacon_priors=empty_beacon_priors,
        relative_positions=empty_rel,
    )
