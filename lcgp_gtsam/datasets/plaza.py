"""GTSAM's bundled Plaza 1 / Plaza 2 range-only datasets, loaded and validated.

The gtsam wheel ships ``gtsam/Data/Plaza1_.mat`` and ``Plaza2_.mat`` (with the same odometry and
ranges as text in ``*_DR.txt`` and ``*_TD.txt``): a vehicle with a UWB radio ranging to four
beacons at known positions (Djugash et al., CMU "Plaza" range data). The arrays of a ``.mat``
file (``scipy.io.loadmat``):

- ``DR`` (M, 3): time (s), distance travelled (m), heading change (rad) since the previous row;
- ``GT`` (M + 1, 4): time, x, y, heading of the ground truth; ``GT[1:, 0]`` are ``DR``'s times,
  so the ground-truth rows are the odometry states (``GT[0]`` is the initial pose);
- ``TD`` (K, 4): time, sender id, beacon id, measured range (m); not sorted by time in every
  file, so :func:`load_plaza` sorts it (stably);
- ``TL`` (B, 3): beacon id, x, y.

The files are found through the installed ``gtsam`` package, never a fixed path.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from lcgp_gtsam.errors import InputError

__all__ = ["PLAZA_DATASETS", "PlazaData", "dataset_files", "load_plaza"]

PLAZA_DATASETS: dict[str, str] = {"plaza1": "Plaza1", "plaza2": "Plaza2"}
"""Dataset name (as given by a user, any case) -> file stem in ``gtsam/Data``."""


@dataclass(frozen=True)
class PlazaData:
    """One Plaza dataset as numpy arrays (validated by :func:`load_plaza`).

    ``times`` (N,): state time stamps (the ground-truth times; N = M + 1); ``distance`` and
    ``heading_change`` (N - 1,): odometry from state i to i + 1; ``truth`` (N, 3): x, y,
    heading; ``range_times``, ``range_beacon_ids``, ``ranges`` (K,), sorted by time;
    ``beacon_ids`` (B,) and ``beacons`` (B, 2): the beacons' ids and known positions;
    ``files``: the dataset files read or shipped alongside (name -> path).
    """

    name: str
    times: np.ndarray
    distance: np.ndarray
    heading_change: np.ndarray
    truth: np.ndarray
    range_times: np.ndarray
    range_beacon_ids: np.ndarray
    ranges: np.ndarray
    beacon_ids: np.ndarray
    beacons: np.ndarray
    files: dict[str, Path]

    @property
    def range_beacon_index(self) -> np.ndarray:
        """Index into ``beacons`` of every range's beacon."""
        order = np.argsort(self.beacon_ids)
        return order[np.searchsorted(self.beacon_ids, self.range_beacon_ids, sorter=order)]

    @property
    def initial_pose(self) -> np.ndarray:
        """The ground truth's first pose (x, y, heading): the only ground truth an estimator
        may use."""
        return self.truth[0].copy()


def _stem(name: str) -> str:
    key = str(name).strip().lower()
    if key not in PLAZA_DATASETS:
        raise InputError(
            "dataset", f"unknown dataset {name!r} (known: {', '.join(PLAZA_DATASETS)})"
        )
    return PLAZA_DATASETS[key]


def dataset_files(name: str) -> dict[str, Path]:
    """The files of dataset ``name`` in the installed gtsam package (``.mat`` first)."""
    stem = _stem(name)
    try:
        data = resources.files("gtsam") / "Data"
    except ModuleNotFoundError:
        raise InputError("dataset", "the gtsam package is not installed") from None
    out: dict[str, Path] = {}
    for suffix in ("_.mat", "_DR.txt", "_TD.txt"):
        path = Path(str(data / f"{stem}{suffix}"))
        if path.is_file():
            out[path.name] = path
    if f"{stem}_.mat" not in out:
        raise InputError("dataset", f"{stem}_.mat is not in the installed gtsam package")
    return out


def file_sha256(path: Path) -> str:
    """SHA-256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _array(mat: dict[str, object], key: str, cols: int, stem: str) -> np.ndarray:
    if key not in mat:
        raise InputError("dataset", f"{stem}_.mat has no array {key!r}")
    a = np.asarray(mat[key], dtype=float)
    if a.ndim != 2 or a.shape[1] != cols or len(a) == 0:
        raise InputError("dataset", f"{stem}_.mat: {key} must be (rows, {cols}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError("dataset", f"{stem}_.mat: {key} has non-finite values")
    return a


def load_plaza(name: str) -> PlazaData:
    """Load and validate Plaza dataset ``name`` (``"plaza1"`` or ``"plaza2"``, any case)."""
    from scipy.io import loadmat

    stem = _stem(name)
    files = dataset_files(name)
    mat = loadmat(files[f"{stem}_.mat"])
    dr = _array(mat, "DR", 3, stem)
    gt = _array(mat, "GT", 4, stem)
    td = _array(mat, "TD", 4, stem)
    tl = _array(mat, "TL", 3, stem)
    if len(gt) != len(dr) + 1 or not np.allclose(gt[1:, 0], dr[:, 0], rtol=0, atol=1e-9):
        raise InputError("dataset", f"{stem}: GT rows must be the initial pose and DR's times")
    times = gt[:, 0]
    if np.any(np.diff(times) <= 0):
        raise InputError("dataset", f"{stem}: time stamps must increase strictly")
    td = td[np.argsort(td[:, 0], kind="stable")]
    beacon_ids = tl[:, 0].astype(np.int64)
    if len(np.unique(beacon_ids)) != len(beacon_ids):
        raise InputError("dataset", f"{stem}: beacon ids in TL must be unique")
    range_ids = td[:, 2].astype(np.int64)
    unknown = np.setdiff1d(range_ids, beacon_ids)
    if unknown.size:
        raise InputError("dataset", f"{stem}: ranges to unknown beacons {unknown.tolist()}")
    if np.any(td[:, 3] <= 0):
        raise InputError("dataset", f"{stem}: ranges must be positive")
    return PlazaData(
        name=stem.lower(),
        times=times.copy(),
        distance=dr[:, 1].copy(),
        heading_change=dr[:, 2].copy(),
        truth=gt[:, 1:4].copy(),
        range_times=td[:, 0].copy(),
        range_beacon_ids=range_ids,
        ranges=td[:, 3].copy(),
        beacon_ids=beacon_ids,
        beacons=tl[:, 1:3].copy(),
        files=files,
    )
