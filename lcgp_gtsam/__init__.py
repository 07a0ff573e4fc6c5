"""lcgp-gtsam: localizability-constrained prioritized planning for range-only robot networks.

The public API, importable from the package root (loaded lazily, so ``lcgp --help`` stays fast):

- ``load_scenario``, ``Scenario``: scenario files and objects
- ``World``, ``build_roadmap``: free-space queries and the shared Halton roadmap
- ``plan``, ``PlanResult``: LCGP and the baselines (``planner="lcgp" | "astar" | "rrt" |
  "potential-field"``)
- ``check_trajectories``: independent verification of any trajectories
- ``evaluate``, ``EvaluationResult``: Monte Carlo localization (ALE, MLE, AD, CRLB)
- ``reproduce``: the paper's Table I and figures
- ``fim_gtsam``, ``LocalizabilityConstraint``, ``localize``: the estimation core
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_EXPORTS = {
    "Scenario": "lcgp_gtsam.model.scenario",
    "load_scenario": "lcgp_gtsam.model.scenario",
    "World": "lcgp_gtsam.model.world",
    "build_roadmap": "lcgp_gtsam.model.roadmap",
    "plan": "lcgp_gtsam.planning",
    "PlanResult": "lcgp_gtsam.planning",
    "check_trajectories": "lcgp_gtsam.verify",
    "evaluate": "lcgp_gtsam.montecarlo",
    "EvaluationResult": "lcgp_gtsam.montecarlo",
    "reproduce": "lcgp_gtsam.report.reproduce",
    "fim_gtsam": "lcgp_gtsam.estimation.fim",
    "LocalizabilityConstraint": "lcgp_gtsam.estimation.lc",
    "localize": "lcgp_gtsam.estimation",
    "RangeNoise": "lcgp_gtsam.model.noise",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'lcgp_gtsam' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value
