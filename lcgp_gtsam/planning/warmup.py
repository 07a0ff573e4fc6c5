"""Compile the planner's kernels before the first plan is timed.

The LC check, the FIM assembly and the roadmap sweep run as numba kernels
(:mod:`lcgp_gtsam._jit`), compiled on their first call in a process, or, once cached, loaded
from disk. Either happens outside the planning time: :func:`warm_up` runs the LCGP planner
once per process on a tiny network built here (three anchors, two robots, one obstacle, a
40-node roadmap), which calls every planner kernel with the argument types real plans use, so
every plan's reported time is planning only.
"""

from __future__ import annotations

import threading

_lock = threading.Lock()
_done = False

#: The warm-up problem: small enough to plan in milliseconds once compiled, but with an LC
#: bound that binds, so the exact check, the FIM and the sweep all run.
WARM_UP_SCENARIO = {
    "name": "warm-up",
    "dimension": 2,
    "bounds": {"x": [0.0, 10.0], "y": [0.0, 10.0]},
    "obstacles": [{"circle": {"center": [5.0, 5.0], "radius": 0.5}}],
    "robots": [
        {"name": "a0", "start": [1.0, 1.0], "goal": [8.0, 9.0], "anchor": True},
        {"name": "a1", "start": [2.0, 1.0], "goal": [9.0, 8.0], "anchor": True},
        {"name": "a2", "start": [1.0, 4.0], "goal": [9.0, 9.5], "anchor": True},
        {"name": "r0", "start": [1.0, 2.5], "goal": [8.0, 7.5], "anchor": False},
        {"name": "r1", "start": [2.5, 2.5], "goal": [7.0, 9.0], "anchor": False},
    ],
    "sensing_radius": 6.0,
    "noise": {"model": "gaussian", "sigma": 0.25},
    "constraints": {"e_bound": 0.25, "a_bound": None},
    "robot_radius": 0.2,
    "roadmap": {"samples": 40, "max_edge": 2.5, "neighbors": 8, "margin": 0.1},
    "seed": 0,
}


def warm_up() -> None:
    """Compile (or load) the planner's kernels in this process; later calls return at once.

    Other threads wait until the kernels are ready."""
    global _done
    if _done:
        return
    with _lock:
        if _done:
            return
        from lcgp_gtsam.model.scenario import Scenario
        from lcgp_gtsam.planning.registry import get_planner

        scenario = Scenario.from_dict(WARM_UP_SCENARIO)
        spec = get_planner("lcgp")
        spec.function(scenario, **spec.resolve({}))
        _done = True
