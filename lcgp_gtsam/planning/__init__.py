"""Planners: LCGP, prioritized A*, RRT and the potential field, behind ``plan()``."""

from lcgp_gtsam.planning.api import PLANNERS, plan, register_planner
from lcgp_gtsam.planning.result import OrderingAttempt, PlanningFailure, PlanResult

__all__ = [
    "PLANNERS",
    "OrderingAttempt",
    "PlanResult",
    "PlanningFailure",
    "plan",
    "register_planner",
]
