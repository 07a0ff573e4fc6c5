"""Estimation core: range factor graphs, the FIM, the localizability constraint, MAP solves."""

from lcgp_gtsam.estimation.fim import (
    a_optimality,
    crlb,
    e_optimality,
    fim_batch,
    fim_gtsam,
    fim_numpy,
)
from lcgp_gtsam.estimation.graph import (
    RangeGraph,
    build_range_graph,
    measured_pairs,
    robot_key,
    robot_of_key,
)
from lcgp_gtsam.estimation.lc import IncrementalLCChecker
from lcgp_gtsam.estimation.localize import LocalizationResult, LocalizationStatus, localize
from lcgp_gtsam.model.constraints import LocalizabilityConstraint
from lcgp_gtsam.model.noise import RangeNoise

__all__ = [
    "IncrementalLCChecker",
    "LocalizabilityConstraint",
    "LocalizationResult",
    "LocalizationStatus",
    "RangeGraph",
    "RangeNoise",
    "a_optimality",
    "build_range_graph",
    "crlb",
    "e_optimality",
    "fim_batch",
    "fim_gtsam",
    "fim_numpy",
    "localize",
    "measured_pairs",
    "robot_key",
    "robot_of_key",
]
