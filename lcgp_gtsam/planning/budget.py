"""One planning budget for every planner: a wall-clock time limit (OMPL's timed termination).

``time_limit`` (seconds; None: unlimited) covers the whole ``plan()`` call, every ordering
included. Each planner builds one ``Deadline`` when it starts and asks it at its natural
checkpoints: before each robot of a prioritized plan, once per timestep of the time sweep,
every few label expansions of SIPP, every few RRT iterations and once per potential-field
iteration. When it has passed, the plan fails with a reason that says so, and no further
ordering is tried.
"""

from __future__ import annotations

import math
import time

from lcgp_gtsam.planning.registry import OptionSpec

#: The ``time_limit`` option, shared by every built-in planner.
TIME_LIMIT = OptionSpec(
    "time_limit",
    float,
    None,
    help="wall-clock budget of the whole plan() call in seconds, every ordering included "
    "(None: unlimited); when it runs out the plan fails and says so",
    nullable=True,
    minimum=0.0,
)


class TimeLimitReached(Exception):
    """The deadline passed during a search; ``timestep`` says how far the search had got."""

    def __init__(self, reason: str, timestep: int | None = None) -> None:
        super().__init__(reason)
        self.reason = reason
        self.timestep = timestep


class Deadline:
    """The end of a time limit counted from construction (``time_limit`` None: never)."""

    def __init__(self, time_limit: float | None = None) -> None:
        self.time_limit = time_limit
        self.at = math.inf if time_limit is None else time.perf_counter() + float(time_limit)

    @property
    def reason(self) -> str:
        return f"time limit of {self.time_limit:g} s reached"

    def expired(self) -> bool:
        return self.at != math.inf and time.perf_counter() >= self.at

    def check(self, timestep: int | None = None) -> None:
        """Raise ``TimeLimitReached`` if the deadline has passed."""
        if self.at != math.inf and time.perf_counter() >= self.at:
            raise TimeLimitReached(self.reason, timestep)
