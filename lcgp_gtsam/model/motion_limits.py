"""Speed and acceleration limits of a scenario's robots and the roadmap subdivision that
enforces them.

A scenario may give ``max_speed`` (m/s) and ``max_accel`` (m/s^2) for all robots and per robot;
with ``dt`` (seconds per timestep) they bound how far a robot moves in one timestep, its
**step**. A plan moves each robot at constant velocity ``d_k / dt`` along the straight step
``d_k`` of timestep k, and its acceleration is the change of that velocity from one timestep to
the next over ``dt``: ``|d_(k+1) - d_k| / dt**2``, starting and ending at rest. Every step at
most ``s`` long keeps the speed within ``s / dt`` and the acceleration within ``2 s / dt**2``
(the largest change, a reversal), so a robot keeps to both limits when every step is at most

    step = min(max_speed * dt, max_accel * dt**2 / 2)

(a limit not given is no bound). This bound is what the planners keep to: it is exact for the
speed and conservative for the acceleration (a plan that never reverses could go faster).

The graph planners move one roadmap edge (or wait) per timestep, so the roadmap enforces the
limits: every edge longer than the shortest step is split into equal sub-edges joined by
intermediate nodes, and every consumer of the roadmap (the time-expanded search, the occupancy
tables, the checker, the Monte Carlo, which all count one edge per timestep) sees the same
timing.

One roadmap serves every robot, so it is split at the slowest robot's step: a faster robot
keeps to the slowest one's step on the roadmap (a conservative choice that keeps one roadmap
and one time axis for all). The continuous planners (RRT, potential field) bound each robot's
step by its own limits. Without any limit nothing is split and nothing changes.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np
from scipy.spatial import cKDTree

from lcgp_gtsam.model.scenario_parts import Robot


class Scenario(Protocol):
    """What the limits are read from (a :class:`lcgp_gtsam.model.scenario.Scenario`)."""

    @property
    def robots(self) -> Sequence[Robot]: ...
    @property
    def max_speed(self) -> float | None: ...
    @property
    def max_accel(self) -> float | None: ...
    @property
    def dt(self) -> float: ...


#: Largest number of sub-edges one roadmap edge may be split into (``max_edge`` over the
#: shortest step): past it a scenario is refused rather than building a huge roadmap.
MAX_SUBDIVISION = 1000
#: Intermediate points closer than this (m) to a node are that node (the checker reads
#: positions back to a micrometre).
MERGE_TOL = 1e-6
#: Relative slack on the step bound: an edge at most this much longer than the step is not
#: split (float round-off), and a checked step may exceed the bound by as much.
STEP_RTOL = 1e-9


def speed_limits(scenario: Scenario) -> np.ndarray:
    """Each robot's speed limit in m/s, file order: its own ``max_speed``, else the scenario's,
    else ``inf`` (no limit)."""
    return _per_robot(scenario, "max_speed")


def accel_limits(scenario: Scenario) -> np.ndarray:
    """Each robot's acceleration limit in m/s^2, file order: its own ``max_accel``, else the
    scenario's, else ``inf`` (no limit)."""
    return _per_robot(scenario, "max_accel")


def _per_robot(scenario: Scenario, key: str) -> np.ndarray:
    """Every robot's own value of ``key``, else the scenario's, else ``inf``."""
    shared = getattr(scenario, key)
    out = np.full(len(scenario.robots), np.inf)
    for i, robot in enumerate(scenario.robots):
        own = getattr(robot, key)
        limit = own if own is not None else shared
        if limit is not None:
            out[i] = limit
    return out


def step_limits(scenario: Scenario) -> np.ndarray:
    """Each robot's longest move in one timestep (m): ``min(max_speed * dt,
    max_accel * dt**2 / 2)`` (``inf``: no limit; see the module docstring)."""
    dt = scenario.dt
    return np.minimum(speed_limits(scenario) * dt, accel_limits(scenario) * dt * dt / 2)


def roadmap_step(scenario: Scenario) -> float | None:
    """The longest roadmap sub-edge: the slowest robot's step, or None when no robot has a
    speed limit (the roadmap is then not split)."""
    steps = step_limits(scenario)
    low = float(steps.min()) if len(steps) else math.inf
    return low if math.isfinite(low) else None


def pieces(length: float, step: float) -> int:
    """Into how many equal sub-edges an edge of ``length`` is split for ``step`` (>= 1)."""
    return max(1, math.ceil(length / step - STEP_RTOL * length / step))


def subdivide_edges(
    positions: np.ndarray, pairs: np.ndarray, step: float
) -> tuple[np.ndarray, np.ndarray]:
    """Split every edge ``pairs[k] = (u, v)`` longer than ``step`` into equal sub-edges.

    Returns the positions with the intermediate nodes appended (edge by edge, from u to v) and
    the new (m, 2) edge list: short edges unchanged and in place, each long edge replaced by
    its chain u - w1 - ... - v. Node indices of ``positions`` are kept. An intermediate point
    within ``MERGE_TOL`` of a node or of an earlier intermediate point (two edges crossing at
    their midpoints, as the diagonals of a parallelogram of samples do) becomes that node, so
    every point of the roadmap is one node and crossing edges meet there.
    """
    lengths = np.linalg.norm(positions[pairs[:, 1]] - positions[pairs[:, 0]], axis=1)
    counts = np.array([pieces(float(L), step) for L in lengths], dtype=np.int64)
    if not (counts > 1).any():
        return positions, pairs
    extra: list[np.ndarray] = []
    chains: list[list[int]] = []
    next_node = len(positions)
    for (u, v), k in zip(pairs.tolist(), counts.tolist(), strict=True):
        if k == 1:
            chains.append([u, v])
            continue
        frac = np.arange(1, k, dtype=float)[:, None] / k
        extra.append(positions[u] + frac * (positions[v] - positions[u]))
        chains.append([u, *range(next_node, next_node + k - 1), v])
        next_node += k - 1
    every = np.vstack([positions, *extra])
    # each new point to the lowest-numbered point it coincides with, then renumbered densely
    target = np.arange(len(every))
    for a, b in sorted(cKDTree(every).query_pairs(MERGE_TOL)):
        if b >= len(positions):
            target[b] = min(target[b], target[a])
    kept = np.flatnonzero(target == np.arange(len(every)))
    renumber = np.full(len(every), -1, dtype=np.int64)
    renumber[kept] = np.arange(len(kept))
    node = renumber[target]
    out_pairs: list[tuple[int, int]] = []
    seen: set[tuple[int, int]] = set()
    for chain in chains:
        for a, b in itertools.pairwise(chain):
            u, v = int(node[a]), int(node[b])
            key = (min(u, v), max(u, v))
            if u != v and key not in seen:
                seen.add(key)
                out_pairs.append(key)
    return every[kept], np.array(out_pairs, dtype=np.int64).reshape(-1, 2)
