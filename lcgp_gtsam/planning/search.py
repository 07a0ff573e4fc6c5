"""A* over (roadmap node, timestep) for one robot against the robots planned before it.

Moves along a roadmap edge and waits in place each take one timestep. A state is admissible
when its node is valid at its timestep (``ValidSets``) and the motion into it keeps the
footprint separation from every planned robot during the step (``motion.motions_clear``).

Cost is lexicographic: distance travelled first (the paper's objective), arrival time second,
so waits are free in distance but never taken without need. The heuristic is the pair (exact
roadmap distance to the goal, fewest roadmap hops to the goal), one reverse Dijkstra and one BFS
per robot; both obey the triangle inequality, so the pair is admissible and consistent for the
lexicographic cost. Among equal priorities the deepest state goes first.

Horizon, derived rather than guessed: after the planned network's last motion (``end``) the
world no longer changes, so every state (v, t >= end) is equivalent to (v, end). The search
collapses them into one static layer, which makes the state space finite and the search
complete for a fixed order: if a valid path exists it is found, and when none exists the
search stops after exhausting (nodes x (end + 1)) states at most.

A robot may stop at its goal at t only if staying there is valid for every timestep up to
``end``; after that the network is static and the goal stays valid.
"""

from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass

import numpy as np

from lcgp_gtsam.planning.motion import motions_clear
from lcgp_gtsam.planning.network import PlannedNetwork
from lcgp_gtsam.planning.validity import ValidSets


@dataclass
class SearchStats:
    expanded: int = 0
    max_t: int = 0
    best_h: float = np.inf
    best_node: int = -1
    motion_rejections: int = 0


class NoPath(Exception):
    """The search space was exhausted; ``timestep`` and ``reason`` say where and why."""

    def __init__(self, timestep: int | None, reason: str, stats: SearchStats) -> None:
        super().__init__(reason)
        self.timestep = timestep
        self.reason = reason
        self.stats = stats


def search_path(
    positions: np.ndarray,
    neighbors: tuple[np.ndarray, ...],
    start: int,
    goal: int,
    heuristic: np.ndarray,
    hops: np.ndarray,
    valid: ValidSets,
    network: PlannedNetwork,
    min_separation: float,
    max_expansions: int | None = None,
    objective: str = "distance",
) -> tuple[list[int], SearchStats]:
    """Nodes per timestep from ``start`` (t = 0) to ``goal``; raises ``NoPath`` if none."""
    end = network.end
    stats = SearchStats()
    if not np.isfinite(heuristic[start]):
        raise NoPath(0, "the goal is not connected to the start on the roadmap", stats)
    if not valid.valid(np.array([start]), 0)[0]:
        raise NoPath(0, "its start is not in its valid set at t=0", stats)

    goal_ok: dict[int, bool] = {}  # filled from `end` downwards, so keys are contiguous

    def can_stop_at_goal(t: int) -> bool:
        """Staying at the goal from t through the network's end is valid and collision free."""
        if t >= end:
            return True
        lowest = min(goal_ok, default=end + 1)
        ok = goal_ok.get(lowest, True)
        here = positions[goal]
        for s in range(lowest - 1, t - 1, -1):
            if ok:
                ok = bool(valid.valid(np.array([goal]), s)[0])
            if ok and s < end:
                ok = bool(motions_clear(here, here[None], network.at(s), network.at(s + 1),
                                       min_separation)[0])
            goal_ok[s] = ok
        return goal_ok[t]

    if objective not in ("distance", "time"):
        raise ValueError(f"objective must be 'distance' or 'time', got {objective!r}")
    time_first = objective == "time"

    def cost(g_dist: float, t: int) -> tuple[float, float]:
        return (t, g_dist) if time_first else (g_dist, t)

    def priority(g_dist: float, t: int, u: int) -> tuple[float, float, float]:
        """Lexicographic f = g + h over (distance, time) or (time, distance), deepest first."""
        f_dist = round(g_dist + float(heuristic[u]), 9)
        f_time = t + int(hops[u])
        return (f_time, f_dist, -t) if time_first else (f_dist, f_time, -g_dist)

    two_hop: dict[int, np.ndarray] = {}

    def ball(v: int) -> np.ndarray:
        """Nodes within two roadmap edges of v: the frontier the next expansions will ask."""
        b = two_hop.get(v)
        if b is None:
            nb = neighbors[v]
            b = np.unique(np.concatenate([nb, *(neighbors[u] for u in nb)])) if len(nb) else nb
            two_hop[v] = b
        return b

    counter = itertools.count()
    # heap entries: (priority..., tie, g_dist, t, node)
    heap: list[tuple[float, float, float, int, float, int, int]] = [
        (*priority(0.0, 0, start), next(counter), 0.0, 0, start)
    ]
    parent: dict[tuple[int, int], tuple[int, int] | None] = {(start, 0): None}
    best_g: dict[tuple[int, int], tuple[float, float]] = {(start, 0): cost(0.0, 0)}
    closed: set[tuple[int, int]] = set()

    while heap:
        _, _, _, _, g, t, v = heapq.heappop(heap)
        key = (v, min(t, end))
        if key in closed:
            continue
        closed.add(key)
        stats.expanded += 1
        stats.max_t = max(stats.max_t, t)
        if heuristic[v] < stats.best_h:
            stats.best_h, stats.best_node = float(heuristic[v]), v
        if v == goal and can_stop_at_goal(t):
            return _unwind(parent, (v, t)), stats
        if max_expansions is not None and stats.expanded >= max_expansions:
            break
        t1 = t + 1
        cand = np.concatenate(([v], neighbors[v]))
        cand = cand[np.isfinite(heuristic[cand])]
        if t >= end:
            cand = cand[cand != v]  # waiting in the static layer leads back to the same state
        if len(cand) == 0:
            continue
        ok = valid.valid(cand, t1, prefetch=ball(v))
        cand = cand[ok]
        if len(cand) == 0:
            continue
        here = positions[v]
        step = np.sqrt(((positions[cand] - here) ** 2).sum(axis=1))
        others0, others1 = network.at(t), network.at(t1)
        if len(others0):
            # Only robots that could come within min_separation during the step matter
            # (triangle inequality on both displacements).
            reach = min_separation + step.max() + np.sqrt(((others1 - others0) ** 2).sum(1))
            near = np.sqrt(((others0 - here) ** 2).sum(axis=1)) < reach
            if near.any():
                ok = motions_clear(here, positions[cand], others0[near], others1[near],
                                   min_separation)
                stats.motion_rejections += int((~ok).sum())
                cand, step = cand[ok], step[ok]
        for u, du in zip(cand.tolist(), step.tolist(), strict=True):
            k1 = (u, min(t1, end))
            if k1 in closed:
                continue
            g1 = g + du
            c1 = cost(g1, t1)
            prev = best_g.get(k1)
            if prev is not None and prev <= c1:
                continue
            best_g[k1] = c1
            parent[(u, t1)] = (v, t)
            heapq.heappush(heap, (*priority(g1, t1, u), next(counter), g1, t1, u))

    if max_expansions is not None and stats.expanded >= max_expansions:
        raise NoPath(stats.max_t, f"search budget of {max_expansions} expansions exhausted", stats)
    if stats.max_t < end:
        reason = (f"its valid set ran out at t={stats.max_t + 1}: no valid, collision-free "
                  f"state is reachable then ({stats.expanded} states explored; closest approach "
                  f"{stats.best_h:.2f} m of roadmap distance to the goal)")
        raise NoPath(stats.max_t + 1, reason, stats)
    reason = (f"the goal is not reachable within its valid set, even after every planned robot "
              f"is at rest (t={end}); closest approach {stats.best_h:.2f} m of roadmap distance "
              f"to the goal ({stats.expanded} states explored)")
    raise NoPath(end, reason, stats)


def _unwind(
    parent: dict[tuple[int, int], tuple[int, int] | None], state: tuple[int, int]
) -> list[int]:
    path: list[int] = []
    cur: tuple[int, int] | None = state
    while cur is not None:
        path.append(cur[0])
        cur = parent[cur]
    return path[::-1]
