"""lcgp-gtsam: localizability-constrained prioritized planning for range-only robot networks.

The public API. Names are loaded on first use, so ``import lcgp_gtsam`` and loading a scenario
need neither GTSAM nor the planners; ``dir(lcgp_gtsam)`` and type checkers see every name.

- Model: ``load_scenario``, ``Scenario``, ``LocalizabilityConstraint``, ``RangeNoise``,
  ``World``, ``build_roadmap``, ``bundled_scenarios``
- Estimation: ``fim_gtsam``, ``localize``, ``Localizer``, ``LocalizationStatus``,
  ``localize_log``, ``LogLocalization``, ``RangeModel``
- Planning: ``plan``, ``PlanResult``, ``FailureCause``
- Verification: ``check_trajectories``
- Monte Carlo: ``evaluate``, ``EvaluationSettings``, ``EvaluationResult``
- Closed-loop execution: ``execute``, ``ExecutionResult``
- Reports: ``reproduce``
- Errors: ``InputError``, ``LCGPError``
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from lcgp_gtsam._version import __version__
from lcgp_gtsam.errors import InputError, LCGPError, ScenarioError

_LAZY = {
    "Scenario": "lcgp_gtsam.model.scenario",
    "load_scenario": "lcgp_gtsam.model.scenario",
    "bundled_scenarios": "lcgp_gtsam.model.bundled",
    "LocalizabilityConstraint": "lcgp_gtsam.model.constraints",
    "RangeNoise": "lcgp_gtsam.model.noise",
    "RangeModel": "lcgp_gtsam.model.noise",
    "World": "lcgp_gtsam.model.world",
    "build_roadmap": "lcgp_gtsam.model.roadmap",
    "fim_gtsam": "lcgp_gtsam.estimation.fim",
    "localize": "lcgp_gtsam.estimation.snapshot",
    "localize_log": "lcgp_gtsam.estimation.log_localization",
    "LogLocalization": "lcgp_gtsam.estimation.log_localization",
    "Localizer": "lcgp_gtsam.estimation.localizer",
    "LocalizationStatus": "lcgp_gtsam.estimation.localizer",
    "plan": "lcgp_gtsam.planning.api",
    "PlanResult": "lcgp_gtsam.planning.result",
    "FailureCause": "lcgp_gtsam.planning.failure",
    "check_trajectories": "lcgp_gtsam.planning.trajectory_check",
    "evaluate": "lcgp_gtsam.montecarlo.evaluation",
    "EvaluationResult": "lcgp_gtsam.montecarlo.evaluation",
    "EvaluationSettings": "lcgp_gtsam.montecarlo.settings",
    "execute": "lcgp_gtsam.execution.runs",
    "ExecutionResult": "lcgp_gtsam.execution.runs",
    "reproduce": "lcgp_gtsam.report.paper_reproduction",
    "smooth_trajectory": "lcgp_gtsam.estimation.smoother",
    "load_grid": "lcgp_gtsam.study",
    "run_study": "lcgp_gtsam.study",
}

__all__ = [
    "EvaluationResult",
    "EvaluationSettings",
    "ExecutionResult",
    "FailureCause",
    "InputError",
    "LCGPError",
    "LocalizabilityConstraint",
    "LocalizationStatus",
    "Localizer",
    "LogLocalization",
    "PlanResult",
    "RangeModel",
    "RangeNoise",
    "Scenario",
    "ScenarioError",
    "World",
    "__version__",
    "build_roadmap",
    "bundled_scenarios",
    "check_trajectories",
    "evaluate",
    "execute",
    "fim_gtsam",
    "load_grid",
    "load_scenario",
    "localize",
    "localize_log",
    "plan",
    "reproduce",
    "run_study",
    "smooth_trajectory",
]

if TYPE_CHECKING:
    from lcgp_gtsam.estimation.fim import fim_gtsam
    from lcgp_gtsam.estimation.localizer import LocalizationStatus, Localizer
    from lcgp_gtsam.estimation.log_localization import LogLocalization, localize_log
    from lcgp_gtsam.estimation.smoother import smooth_trajectory
    from lcgp_gtsam.estimation.snapshot import localize
    from lcgp_gtsam.execution.runs import ExecutionResult, execute
    from lcgp_gtsam.model.bundled import bundled_scenarios
    from lcgp_gtsam.model.constraints import LocalizabilityConstraint
    from lcgp_gtsam.model.noise import RangeModel, RangeNoise
    from lcgp_gtsam.model.roadmap import build_roadmap
    from lcgp_gtsam.model.scenario import Scenario, load_scenario
    from lcgp_gtsam.model.world import World
    from lcgp_gtsam.montecarlo.evaluation import EvaluationResult, evaluate
    from lcgp_gtsam.montecarlo.settings import EvaluationSettings
    from lcgp_gtsam.planning.api import plan
    from lcgp_gtsam.planning.failure import FailureCause
    from lcgp_gtsam.planning.result import PlanResult
    from lcgp_gtsam.planning.trajectory_check import check_trajectories
    from lcgp_gtsam.report.paper_reproduction import reproduce
    from lcgp_gtsam.study import load_grid, run_study


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'lcgp_gtsam' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
