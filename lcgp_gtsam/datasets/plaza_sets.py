"""Plaza 1 and Plaza 2 (GTSAM's bundled UWB range data, docs/plaza.md) in the data set catalog."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from lcgp_gtsam.datasets.catalog import DatasetSpec
from lcgp_gtsam.datasets.plaza import PLAZA_DATASETS
from lcgp_gtsam.datasets.run import localize_dataset
from lcgp_gtsam.errors import InputError

__all__ = ["DATASETS"]

_METHODS = {"smoothing": "batch", "batch": "batch", "isam2": "isam2"}


def _runner(name: str) -> Any:
    def run(out_dir: Path, estimator: str | None, progress: bool) -> dict[str, Any]:
        settings: dict[str, Any] = {}
        if estimator is not None:
            if estimator not in _METHODS:
                raise InputError("--estimator", f"{name} takes smoothing or isam2")
            settings["method"] = _METHODS[estimator]
        return localize_dataset(name, out_dir, progress=progress, **settings)

    return run


DATASETS = tuple(
    DatasetSpec(
        name,
        f"GTSAM's {stem}: one vehicle, UWB ranges to four beacons, ground truth",
        _runner(name),
        ("smoothing", "isam2"),
    )
    for name, stem in PLAZA_DATASETS.items()
)
