"""GOATS 2015/2016 (the gtsam wheel's ``Data/goats_15.pyfg``, ``goats_16.pyfg``) in the catalog.

An autonomous underwater vehicle with acoustic ranges to three (2015) or four (2016) beacons
at surveyed positions. The pose vertices are the dead reckoning of the odometry, so the files
hold no ground truth: the measure of an estimate is its consistency with the ranges. The
estimator (:data:`SETTINGS`) also estimates one range offset per beacon.
"""

from __future__ import annotations

from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import Any

from lcgp_gtsam.datasets.catalog import DatasetSpec
from lcgp_gtsam.datasets.pyfg_localization import localize_pyfg
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.pose_range_smoother import PoseRangeSettings

__all__ = ["DATASETS", "GOATS_FILES", "SETTINGS", "goats_file"]

GOATS_FILES: dict[str, str] = {"goats15": "goats_15.pyfg", "goats16": "goats_16.pyfg"}
_METHODS = {"smoothing": "batch", "batch": "batch", "isam2": "isam2"}
#: The estimator of the GOATS data sets: the ranges to each beacon read long by a constant
#: (acoustic turnaround and sound-speed errors), so one offset per beacon is estimated.
SETTINGS = PoseRangeSettings(beacon_bias=True)


def goats_file(name: str) -> Path:
    """The path of GOATS file ``name`` in the installed gtsam package."""
    try:
        data = resources.files("gtsam") / "Data"
    except ModuleNotFoundError:
        raise InputError("dataset", "the gtsam package is not installed") from None
    path = Path(str(data / GOATS_FILES[name]))
    if not path.is_file():
        raise InputError("dataset", f"{GOATS_FILES[name]} is not in the installed gtsam package")
    return path


def _runner(name: str) -> Any:
    def run(out_dir: Path, estimator: str | None, progress: bool) -> dict[str, Any]:
        method = _METHODS.get(estimator or "smoothing")
        if method is None:
            raise InputError("--estimator", f"{name} takes smoothing or isam2")
        settings = replace(SETTINGS, method=method)
        _, summary, _ = localize_pyfg(
            goats_file(name), out_dir, settings=settings, name=name, progress=progress
        )
        return summary

    return run


DATASETS = tuple(
    DatasetSpec(
        name,
        f"GOATS {file[6:8]} (gtsam wheel): an AUV with acoustic ranges to known beacons",
        _runner(name),
        ("smoothing", "isam2"),
    )
    for name, file in GOATS_FILES.items()
)
