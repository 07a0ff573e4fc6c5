"""Real datasets: GTSAM's bundled Plaza 1 / Plaza 2 UWB range-only data (docs/plaza.md)."""

from lcgp_gtsam.datasets.plaza import PLAZA_DATASETS, PlazaData, dataset_files, load_plaza
from lcgp_gtsam.datasets.run import dataset_settings, localize_dataset, position_rmse

__all__ = [
    "PLAZA_DATASETS",
    "PlazaData",
    "dataset_files",
    "dataset_settings",
    "load_plaza",
    "localize_dataset",
    "position_rmse",
]
