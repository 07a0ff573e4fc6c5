"""The problem model: scenarios, constraints, noise, world geometry and the roadmap (no GTSAM)."""

from lcgp_gtsam.model.bundled import PAPER_CASES, bundled_scenarios
from lcgp_gtsam.model.constraints import LocalizabilityConstraint
from lcgp_gtsam.model.noise import RangeNoise
from lcgp_gtsam.model.roadmap import Roadmap, build_roadmap
from lcgp_gtsam.model.scenario import (
    RoadmapSettings,
    Robot,
    Scenario,
    ScenarioWarning,
    load_scenario,
    parse_scenario,
)
from lcgp_gtsam.model.world import World

__all__ = [
    "PAPER_CASES",
    "LocalizabilityConstraint",
    "RangeNoise",
    "Roadmap",
    "RoadmapSettings",
    "Robot",
    "Scenario",
    "ScenarioWarning",
    "World",
    "build_roadmap",
    "bundled_scenarios",
    "load_scenario",
    "parse_scenario",
]
