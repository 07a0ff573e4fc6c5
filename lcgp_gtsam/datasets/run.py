"""Localize the vehicle of a bundled Plaza dataset and write the result folder.

:func:`localize_dataset` loads the dataset (:func:`~lcgp_gtsam.datasets.plaza.load_plaza`),
runs :func:`~lcgp_gtsam.estimation.range_slam.solve_range_slam` with the beacons as anchors and
only the initial ground-truth pose as input, and writes ``DIR`` as a localization folder
(:mod:`lcgp_gtsam.io.localization_dir`, source ``dataset``), atomically:

- ``estimates.csv``: ``robot,t,time,x,y,true_x,true_y``: the robot ``vehicle`` at every
  ground-truth time stamp (``t`` its index, ``time`` in seconds as in ``GT``), with the
  ground truth;
- ``scenario.yaml``: the dataset as a scenario (:func:`dataset_scenario`): the beacons as
  anchors, the vehicle as the one robot, so that ``lcgp plot`` and ``lcgp export`` read the
  folder like any localization;
- ``summary.json``: RMSE against the ground truth, the dead-reckoning RMSE, the estimated
  beacon offsets and range scale, the noise settings, the dataset files' SHA-256 and the
  package versions;
- ``trajectory.png``: ground truth, dead reckoning, estimate and beacons.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from lcgp_gtsam.datasets.plaza import PlazaData, file_sha256, load_plaza
from lcgp_gtsam.errors import InputError, LCGPError
from lcgp_gtsam.estimation.range_slam import RangeSlamResult, RangeSlamSettings, solve_range_slam
from lcgp_gtsam.model.noise import RangeModel
from lcgp_gtsam.model.scenario import Scenario

__all__ = ["dataset_scenario", "dataset_settings", "localize_dataset", "position_rmse"]

#: The robot name of a dataset's vehicle in estimates.csv and scenario.yaml.
VEHICLE = "vehicle"
#: Margin (m) of a dataset scenario's world around the track and the beacons.
WORLD_MARGIN = 5.0

_RANGE_MODEL_KEYS = {
    "robust": "robust",
    "robust_k": "robust_k",
    "sigma": "sigma",
    "range_sigma": "sigma",
    "bias": "bias",
    "estimate_bias": "estimate_bias",
    "bias_prior_sigma": "bias_prior_sigma",
}
_BIAS_ALIASES = {"per_beacon": "per_anchor"}
_TUPLE_FIELDS = ("odometry_sigmas", "prior_sigmas")


def dataset_settings(**settings: Any) -> RangeSlamSettings:
    """:class:`RangeSlamSettings` from keyword settings.

    Any field of :class:`RangeSlamSettings`, a whole ``range_model``, or the range model's
    fields by name (``robust``, ``robust_k``, ``sigma`` or ``range_sigma``, ``bias``,
    ``estimate_bias`` with ``per_beacon`` meaning ``per_anchor``, ``bias_prior_sigma``).
    Unknown names raise :class:`~lcgp_gtsam.errors.InputError`.
    """
    base = RangeSlamSettings()
    names = {f.name for f in fields(RangeSlamSettings)}
    model_changes: dict[str, Any] = {}
    changes: dict[str, Any] = {}
    for key, value in settings.items():
        if key in _RANGE_MODEL_KEYS:
            if key == "estimate_bias":
                value = _BIAS_ALIASES.get(value, value)
            model_changes[_RANGE_MODEL_KEYS[key]] = value
        elif key in names:
            if key in _TUPLE_FIELDS:
                try:
                    value = tuple(float(v) for v in value)
                except (TypeError, ValueError):
                    raise InputError(key, f"must be three numbers, got {value!r}") from None
            changes[key] = value
        else:
            raise InputError(key, "unknown setting of the dataset localization")
    model = changes.pop("range_model", base.range_model)
    if not isinstance(model, RangeModel):
        raise InputError("range_model", "must be a RangeModel")
    if model_changes:
        model = replace(model, **model_changes)
    return replace(base, range_model=model, **changes)


def position_rmse(
    times: np.ndarray, xy: np.ndarray, truth_times: np.ndarray, truth_xy: np.ndarray
) -> float:
    """RMSE (m) of positions ``xy`` at ``times``, linearly interpolated to ``truth_times``."""
    est = interpolate_positions(times, xy, truth_times)
    return float(np.sqrt(np.mean(np.sum((est - truth_xy) ** 2, axis=1))))


def interpolate_positions(times: np.ndarray, xy: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Positions ``xy`` (N, 2) at ``times`` interpolated linearly to the time stamps ``at``."""
    return np.column_stack([np.interp(at, times, xy[:, c]) for c in range(2)])


def _settings_json(settings: RangeSlamSettings) -> dict[str, Any]:
    out = asdict(settings)
    out["range_model"] = settings.range_model.as_fields()
    return out


def _summary(
    data: PlazaData, settings: RangeSlamSettings, result: RangeSlamResult, seconds: float
) -> dict[str, Any]:
    truth_xy = data.truth[:, :2]
    rmse = position_rmse(data.times, result.poses[:, :2], data.times, truth_xy)
    dr = position_rmse(data.times, result.dead_reckoning[:, :2], data.times, truth_xy)
    filt = position_rmse(data.times, result.filtered[:, :2], data.times, truth_xy)
    ids = [int(i) for i in data.beacon_ids]
    return {
        "dataset": data.name,
        "method": settings.method,
        "rmse_m": rmse,
        "dead_reckoning_rmse_m": dr,
        "filtered_rmse_m": filt,
        "filtered_note": (
            "estimate of each state right after the ISAM2 update that added it, in the last "
            "ISAM2 pass (method batch: the first pass, with unit scale and no offsets)"
        ),
        "beacon_bias_m": dict(zip(map(str, ids), map(float, result.biases), strict=True)),
        "range_scale": result.scale,
        "calibration_bias_m": dict(
            zip(map(str, ids), map(float, result.calibration_biases), strict=True)
        ),
        "calibration_scale": result.calibration_scale,
        "range_sigma_m": result.range_sigma,
        "range_residual_mad_sigma_m": float(
            1.4826 * np.median(np.abs(result.range_residuals - np.median(result.range_residuals)))
        ),
        "initial_heading_rad": result.initial_heading,
        "iterations": result.iterations,
        "final_error": result.final_error,
        "states": len(data.times),
        "ranges": len(data.ranges),
        "beacons": {
            str(i): [float(x), float(y)] for i, (x, y) in zip(ids, data.beacons, strict=True)
        },
        "settings": _settings_json(settings),
        "ground_truth_used": "GT[0] position (the initial pose); the heading is searched",
        "files": {name: {"sha256": file_sha256(p)} for name, p in data.files.items()},
        "seconds": seconds,
    }


def dataset_scenario(data: PlazaData, settings: RangeSlamSettings) -> Scenario:
    """A dataset as a scenario: its beacons (``beacon<id>``) as static anchors, the vehicle as
    the one robot from its first to its last ground-truth position, in a world spanning the
    track and the beacons; the sensing radius covers the whole world (every range is kept)."""
    points = np.vstack([data.truth[:, :2], data.beacons])
    low = np.floor(points.min(axis=0) - WORLD_MARGIN)
    high = np.ceil(points.max(axis=0) + WORLD_MARGIN)

    def xy(p: np.ndarray) -> list[float]:
        return [float(p[0]), float(p[1])]

    robots: list[dict[str, Any]] = [
        {"name": f"beacon{int(i)}", "start": xy(p), "goal": xy(p), "anchor": True}
        for i, p in zip(data.beacon_ids, data.beacons, strict=True)
    ]
    robots.append({"name": VEHICLE, "start": xy(data.truth[0]), "goal": xy(data.truth[-1])})
    return Scenario.from_dict(
        {
            "name": data.name,
            "description": f"{data.name} dataset: UWB beacons (anchors) and one vehicle",
            "dimension": 2,
            "bounds": {"x": [float(low[0]), float(high[0])], "y": [float(low[1]), float(high[1])]},
            "robots": robots,
            "sensing_radius": float(np.ceil(np.hypot(*(high - low)))),
            "noise": {"model": "gaussian", "sigma": float(settings.range_model.sigma)},
        },
        source=data.name,
    )


def _estimates(data: PlazaData, result: RangeSlamResult) -> pd.DataFrame:
    """The vehicle's estimates in the layout of every localization folder (6 decimals)."""
    xy = interpolate_positions(data.times, result.poses[:, :2], data.times)
    return pd.DataFrame(
        {
            "robot": VEHICLE,
            "t": np.arange(len(data.times)),
            "time": np.round(data.times, 6),
            "x": np.round(xy[:, 0], 6),
            "y": np.round(xy[:, 1], 6),
            "true_x": np.round(data.truth[:, 0], 6),
            "true_y": np.round(data.truth[:, 1], 6),
        }
    )


def _figure(data: PlazaData, result: RangeSlamResult, summary: dict[str, Any], path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 6.0), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(data.truth[:, 0], data.truth[:, 1], color="black", lw=1.2, label="ground truth")
    ax.plot(
        result.dead_reckoning[:, 0],
        result.dead_reckoning[:, 1],
        color="tab:gray",
        lw=0.8,
        ls="--",
        label=f"dead reckoning (RMSE {summary['dead_reckoning_rmse_m']:.2f} m)",
    )
    ax.plot(
        result.poses[:, 0],
        result.poses[:, 1],
        color="tab:blue",
        lw=0.9,
        label=f"estimate, {summary['method']} (RMSE {summary['rmse_m']:.2f} m)",
    )
    ax.scatter(
        data.beacons[:, 0],
        data.beacons[:, 1],
        marker="^",
        s=60,
        color="tab:red",
        zorder=5,
        label="beacons",
    )
    for bid, (x, y) in zip(data.beacon_ids, data.beacons, strict=True):
        ax.annotate(str(int(bid)), (x, y), textcoords="offset points", xytext=(5, 5))
    ax.set_title(f"{data.name}: UWB range-only localization")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)


def localize_dataset(
    name: str, out_dir: Path, *, progress: bool = False, **settings: Any
) -> dict[str, Any]:
    """Localize the vehicle of bundled dataset ``name`` (``plaza1``/``plaza2``) and write
    ``out_dir`` (estimates.csv, summary.json, trajectory.png) atomically; returns the summary.

    ``settings``: see :func:`dataset_settings`. ``progress`` shows a tqdm bar (stderr) over the
    states of the ISAM2 passes.
    """
    from tqdm.auto import tqdm

    from lcgp_gtsam.io.localization_dir import TRAJECTORY_FIGURE, write_localization
    from lcgp_gtsam.io.provenance import provenance

    slam_settings = dataset_settings(**settings)
    data = load_plaza(name)
    passes = 2 if slam_settings.method == "isam2" else 1
    start_time = time.perf_counter()
    with tqdm(
        total=passes * len(data.times), desc=data.name, unit="state", disable=not progress
    ) as bar:
        try:
            result = solve_range_slam(
                data.times,
                data.distance,
                data.heading_change,
                data.initial_pose,
                data.beacons,
                data.range_times,
                data.range_beacon_index,
                data.ranges,
                slam_settings,
                progress=bar.update,
            )
        except RuntimeError as exc:  # GTSAM: e.g. an indeterminate linear system
            first = next((line for line in str(exc).splitlines() if line.strip()), repr(exc))
            raise LCGPError(f"{data.name}: the solve failed ({first.strip()})") from exc
    seconds = time.perf_counter() - start_time
    summary = _summary(data, slam_settings, result, seconds)
    if not all(math.isfinite(v) for v in (summary["rmse_m"], summary["range_scale"])):
        raise LCGPError(f"{data.name}: the solve did not give a finite estimate")

    scenario = dataset_scenario(data, slam_settings)
    written = {
        **summary,
        "scenario": scenario.name,
        **provenance(
            inputs={
                name: {"path": str(p), **summary["files"][name]} for name, p in data.files.items()
            },
            settings=summary["settings"],
        ),
    }
    write_localization(
        Path(out_dir),
        estimates=_estimates(data, result),
        scenario_text=scenario.to_yaml(),
        source="dataset",
        summary=written,
        extra=lambda tmp: _figure(data, result, summary, tmp / TRAJECTORY_FIGURE),
    )
    return summary
