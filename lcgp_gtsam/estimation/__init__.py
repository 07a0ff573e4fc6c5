"""Estimation core: range factor graphs, the FIM, the localizability constraint, MAP solves."""

from lcgp_gtsam.estimation.fim import (
    a_optimality,
    crlb,
    e_optimality,
    fim_batch,
    fim_gtsam,
    fim_numpy,
    fim_profile,
)
from lcgp_gtsam.estimation.graph import (
    RangeGraph,
    build_range_graph,
    measured_pairs,
    robot_key,
    robot_of_key,
)
from lcgp_gtsam.estimation.lc import IncrementalLCChecker
from lcgp_gtsam.estimation.localizer import (
    LMSettings,
    LocalizationResult,
    LocalizationStatus,
    Localizer,
)
from lcgp_gtsam.estimation.range_noise import gtsam_range_noise
from lcgp_gtsam.estimation.robust_snapshot import SnapshotEstimate, solve_snapshot
from lcgp_gtsam.estimation.smoother import TrajectoryEstimate, smooth_trajectory
from lcgp_gtsam.estimation.snapshot import localize
from lcgp_gtsam.model.constraints import LocalizabilityConstraint
from lcgp_gtsam.model.noise import RangeModel, RangeNoise

__all__ = [
    "IncrementalLCChecker",
    "LMSettings",
    "LocalizabilityConstraint",
    "LocalizationResult",
    "LocalizationStatus",
    "Localizer",
    "RangeGraph",
    "RangeModel",
    "RangeNoise",
    "SnapshotEstimate",
    "TrajectoryEstimate",
    "a_optimality",
    "build_range_graph",
    "crlb",
    "e_optimality",
    "fim_batch",
    "fim_gtsam",
    "fim_numpy",
    "fim_profile",
    "gtsam_range_noise",
    "localize",
    "measured_pairs",
    "robot_key",
    "robot_of_key",
    "smooth_trajectory",
    "solve_snapshot",
]
