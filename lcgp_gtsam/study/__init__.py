"""Studies: grids of (scenario, planner, settings, seed) planned, checked and evaluated.

``load_grid(path)`` reads a grid file (format: ``docs/studies.md``) into a ``StudyGrid``;
``run_study(grid, out_dir, workers=..., dask=..., resume=...)`` runs it, on local processes or
a Dask cluster with the same results, into ``out_dir/study.csv`` (one row per grid point) and
``summary.json``. ``lcgp study`` is the command-line front end.
"""

from lcgp_gtsam.study.grid import GridPoint, PlanConfig, StudyGrid, load_grid, parse_grid
from lcgp_gtsam.study.runner import TIME_COLUMNS, StudyResult, run_study

__all__ = [
    "TIME_COLUMNS",
    "GridPoint",
    "PlanConfig",
    "StudyGrid",
    "StudyResult",
    "load_grid",
    "parse_grid",
    "run_study",
]
