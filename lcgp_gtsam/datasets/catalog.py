"""The data sets behind ``lcgp localize --dataset NAME``: one module per data set family.

Each module named in :data:`DATASET_MODULES` defines ``DATASETS``, a tuple of
:class:`DatasetSpec`; adding a data set is writing such a module and naming it here.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lcgp_gtsam.errors import InputError

__all__ = ["DATASET_MODULES", "DatasetSpec", "dataset", "datasets"]

#: Modules (in lcgp_gtsam.datasets) that define ``DATASETS``.
DATASET_MODULES: tuple[str, ...] = ("plaza_sets", "goats")


@dataclass(frozen=True)
class DatasetSpec:
    """A named data set: ``localize(out_dir, estimator, progress)`` writes its localization
    folder and returns the summary; ``estimators`` the estimator names it takes."""

    name: str
    description: str
    localize: Callable[[Path, str | None, bool], dict[str, Any]]
    estimators: tuple[str, ...]


def datasets() -> dict[str, DatasetSpec]:
    """Every registered data set by name."""
    out: dict[str, DatasetSpec] = {}
    for module in DATASET_MODULES:
        for spec in importlib.import_module(f"lcgp_gtsam.datasets.{module}").DATASETS:
            out[spec.name] = spec
    return out


def dataset(name: str) -> DatasetSpec:
    """The data set ``name`` (any case); unknown names are an ``InputError``."""
    known = datasets()
    key = str(name).strip().lower()
    if key not in known:
        raise InputError("dataset", f"unknown dataset {name!r} (known: {', '.join(known)})")
    return known[key]
