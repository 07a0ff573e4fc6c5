"""Planners: LCGP, prioritized A*, RRT and the potential field, behind ``plan()``.

The registry (``planners()``, ``get_planner()``, ``register_planner()``) describes every
planner and its options; third-party planners plug in through the entry-point group
``lcgp_gtsam.planners``. ``check_feasibility`` proves a scenario infeasible (for some planners)
before any search; ``plan()`` runs it first.
"""

from lcgp_gtsam.planning.api import plan
from lcgp_gtsam.planning.budget import Deadline
from lcgp_gtsam.planning.failure import FailureCause
from lcgp_gtsam.planning.feasibility import (
    FeasibilityReport,
    InfeasibilityReason,
    check_feasibility,
)
from lcgp_gtsam.planning.registry import (
    ENTRY_POINT_GROUP,
    RULES,
    OptionSpec,
    PlannerSpec,
    define_planner,
    get_planner,
    planners,
    register_planner,
    unregister_planner,
)
from lcgp_gtsam.planning.result import OrderingAttempt, PlanningFailure, PlanResult

__all__ = [
    "ENTRY_POINT_GROUP",
    "RULES",
    "Deadline",
    "FailureCause",
    "FeasibilityReport",
    "InfeasibilityReason",
    "OptionSpec",
    "OrderingAttempt",
    "PlanResult",
    "PlannerSpec",
    "PlanningFailure",
    "check_feasibility",
    "define_planner",
    "get_planner",
    "plan",
    "planners",
    "register_planner",
    "unregister_planner",
]
