"""Compile the planner's kernels before the first plan is timed.

The LC check, the FIM assembly and the roadmap sweep run as numba kernels
(:mod:`lcgp_gtsam._jit`), compiled on their first call in a process, or, once cached, loaded
from disk. Either happens outside the planning time: :func:`warm_up` plans the bundled paper
case 1 once per process (a fraction of a second once compiled), so the kernels are compiled for
the argument types real plans use, and every plan's reported time is planning only.
"""

from __future__ import annotations

import threading

_lock = threading.RLock()
_done = False
_running = False


def warm_up() -> None:
    """Compile (or load) the planner's kernels in this process; later calls return at once.

    Other threads wait until the kernels are ready; the warm-up plan's own nested call returns
    at once (the lock is re-entrant)."""
    global _done, _running
    if _done:
        return
    with _lock:
        if _done or _running:
            return
        _running = True
        try:
            from lcgp_gtsam.model.schema import load_scenario
            from lcgp_gtsam.planning.api import plan

            plan(load_scenario("case1"), "lcgp")
        finally:
            _running = False
            _done = True
