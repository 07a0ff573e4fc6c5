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

``release`` (default 0) holds the robot at its start until that timestep (waits only); the
static layer then begins at max(end, release). The search stays complete for the paths that
respect the release time. LCGP uses it only as a heuristic constraint on anchors (paper
footnote on anchor behaviour), see ``graph.roadmap_robot_planner``.
"""

from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass
from functools import partial

import numpy as np

from lcgp_gtsam.planning.motion import motions_clear
from lcgp_gtsam.planning.network import PlannedNetwork
from lcgp_gtsam.planning.validity import ValidSets

#: Radius (in roadmap edges) of the validity prefetch around an expanded node; 3 measured best
#: on the paper cases (2: more small LC batches, 4+: more unused candidates).
PREFETCH_HOPS = 3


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
    release: int = 0,
) -> tuple[list[int], SearchStats]:
    """Nodes per timestep from ``start`` (t = 0) to ``goal``; raises ``NoPath`` if none."""
    end = network.end
    release = max(int(release), 0)
    layer = max(end, release)  # from here on every state (v, t) equals (v, layer)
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

    balls: dict[int, np.ndarray] = {}

    def ball(v: int) -> np.ndarray:
        """Nodes within PREFETCH_HOPS roadmap edges of v: the frontier the next expansions
        will ask about (one larger LC batch costs far less than several small ones)."""
        b = balls.get(v)
        if b is None:
            b = np.array([v])
            for _ in range(PREFETCH_HOPS):
                b = np.unique(np.concatenate([b, *(neighbors[u] for u in b)]))
            balls[v] = b
        return b

    # Per node, computed once per search: successors (v itself first, i.e. the wait) with
    # finite heuristic and their step lengths.
    succ: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def successors(v: int) -> tuple[np.ndarray, np.ndarray]:
        out = succ.get(v)
        if out is None:
            cand = np.concatenate(([v], neighbors[v])).astype(np.intp)
            cand = cand[np.isfinite(heuristic[cand])]
            step = np.sqrt(((positions[cand] - positions[v]) ** 2).sum(axis=1))
            out = succ[v] = (cand, step)
        return out

    # Per timestep: planned positions at t and t + 1 and how far each planned robot moves.
    motion_at: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def planned_motion(t: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        k = min(t, end)
        out = motion_at.get(k)
        if out is None:
            o0, o1 = network.at(k), network.at(k + 1)
            out = motion_at[k] = (o0, o1, np.sqrt(((o1 - o0) ** 2).sum(axis=1)))
        return out

    has_planned = len(network) > 0
    counter = itertools.count()
    # heap entries: (priority..., tie, g_dist, t, node)
    heap: list[tuple[float, float, float, int, float, int, int]] = [
        (*priority(0.0, 0, start), next(counter), 0.0, 0, start)
    ]
    parent: dict[tuple[int, int], tuple[int, int] | None] = {(start, 0): None}
    best_g: dict[tuple[int, int], tuple[float, float]] = {(start, 0): cost(0.0, 0)}
    closed: set[tuple[int, int]] = set()
    heappop, heappush = heapq.heappop, heapq.heappush

    while heap:
        _, _, _, _, g, t, v = heappop(heap)
        key = (v, t if t < layer else layer)
        if key in closed:
            continue
        closed.add(key)
        stats.expanded += 1
        if t > stats.max_t:
            stats.max_t = t
        if heuristic[v] < stats.best_h:
            stats.best_h, stats.best_node = float(heuristic[v]), v
        if v == goal and can_stop_at_goal(t):
            return _unwind(parent, (v, t)), stats
        if max_expansions is not None and stats.expanded >= max_expansions:
            break
        t1 = t + 1
        cand, step = successors(v)
        if t < release:
            cand, step = cand[:1], step[:1]  # held at the start: waits only
        elif t >= layer:
            cand, step = cand[1:], step[1:]  # waiting in the static layer: the same state
        if len(cand) == 0:
            continue
        ok = valid.valid(cand, t1, prefetch=partial(ball, v))
        if not ok.all():
            cand, step = cand[ok], step[ok]
            if len(cand) == 0:
                continue
        if has_planned:
            others0, others1, moved = planned_motion(t)
            here = positions[v]
            # Only robots that could come within min_separation during the step matter
            # (triangle inequality on both displacements).
            reach = (min_separation + float(step.max())) + moved
            dx = others0 - here
            near = (dx * dx).sum(axis=1) < reach * reach
            if near.any():
                ok = motions_clear(here, positions[cand], others0[near], others1[near],
                                   min_separation)
                if not ok.all():
                    stats.motion_rejections += int(len(ok) - ok.sum())
                    cand, step = cand[ok], step[ok]
        k_t1 = t1 if t1 < layer else layer
        for u, du in zip(cand.tolist(), step.tolist(), strict=True):
            k1 = (u, k_t1)
            if k1 in closed:
                continue
            g1 = g + du
            c1 = cost(g1, t1)
            prev = best_g.get(k1)
            if prev is not None and prev <= c1:
                continue
            best_g[k1] = c1
            parent[(u, t1)] = (v, t)
            heappush(heap, (*priority(g1, t1, u), next(counter), g1, t1, u))

    if max_expansions is not None and stats.expanded >= max_expansions:
        raise NoPath(stats.max_t, f"search budget of {max_expansions} expansions exhausted", stats)
    if stats.max_t < layer:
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
