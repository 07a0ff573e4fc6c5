"""Why a plan failed: one enum for every planner (in the spirit of OMPL's ``PlannerStatus``).

A failed ordering attempt (``OrderingAttempt.cause``), the exception a per-robot planner
raises (``PlanningFailure.cause``), a proven infeasibility (``InfeasibilityReason.kind``) and
the plan as a whole (``PlanResult.cause``) all carry a ``FailureCause``. It is a ``str``
enum whose values are the words plan.json has always held, so folders written before read back
unchanged and a member compares equal to its text (``FailureCause.COLLISION == "collision"``).
"""

from __future__ import annotations

from enum import StrEnum


class FailureCause(StrEnum):
    """Why a robot, an ordering or a whole plan failed."""

    #: a path avoiding the planned robots exists, but the localizability constraint cuts it off
    LOCALIZABILITY = "localizability"
    #: the planned robots block every path of the robot
    COLLISION = "collision"
    #: the robot's goal is not connected to its start on the roadmap (no order helps)
    UNREACHABLE = "unreachable"
    #: the planning budget (``time_limit``) ran out
    TIME_LIMIT = "time_limit"
    #: the planner's own iteration budget ran out (RRT's tree, the potential field's steps)
    ITERATION_LIMIT = "iteration_limit"
    #: the potential field stopped making progress towards the goals
    LOCAL_MINIMUM = "local_minimum"
    #: a maximal-guarantee (or minimal-risk) search found no plan within its distance budget
    DISTANCE_BUDGET = "distance_budget"
    #: a risk-bounded plan was found but its certified risk bound exceeds delta
    #: (``planning.risk_certified``)
    RISK_BOUND = "risk_bound"
    #: proven before any search (``planning.feasibility``): the start configuration violates
    #: the localizability constraint
    START_LC = "start_lc"
    #: proven: the goal configuration violates the localizability constraint
    GOAL_LC = "goal_lc"
    #: proven: the start configuration cannot meet the risk margins (``planning.risk``)
    START_RISK = "start_risk"
    #: proven: the goal configuration cannot meet the risk margins
    GOAL_RISK = "goal_risk"
    #: proven: a goal is not connected to its start on the roadmap
    ROADMAP = "roadmap"
    #: proven: a goal is not connected to its start in free space
    FREE_SPACE = "free_space"
    #: proven: two starts or two goals are closer than twice the robot radius
    SEPARATION = "separation"
    #: proven: a non-anchor can never come within sensing range of another robot
    ISOLATED = "isolated"
    #: not determined (e.g. the time ran out while finding out, or a third-party planner's
    #: own word that this enum does not know)
    UNKNOWN = "unknown"

    @classmethod
    def of(cls, value: str | FailureCause | None) -> FailureCause | None:
        """The member for ``value`` (its text, as plan.json holds it); None stays None, and a
        text this enum does not know is ``UNKNOWN``."""
        if value is None or isinstance(value, cls):
            return value
        try:
            return cls(value)
        except ValueError:
            return cls.UNKNOWN

    @property
    def proven(self) -> bool:
        """Whether this is an infeasibility proven before any search (no order can help)."""
        return self in _PROVEN


_PROVEN = frozenset(
    {
        FailureCause.START_LC,
        FailureCause.GOAL_LC,
        FailureCause.START_RISK,
        FailureCause.GOAL_RISK,
        FailureCause.ROADMAP,
        FailureCause.FREE_SPACE,
        FailureCause.SEPARATION,
        FailureCause.ISOLATED,
    }
)
