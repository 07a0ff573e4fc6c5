"""A* over (roadmap node, timestep) for one robot against the robots planned before it.

Moves along a roadmap edge and waits in place each take one timestep. A state is admissible
when its node is valid at its timestep (``ValidSets``) and the motion into it keeps the
footprint separation from every planned robot during the step (the occupancy tables,
``NetworkOccupancy``, exact against ``motion.motions_clear``).

Cost is lexicographic: distance travelled first (the paper's objective), arrival time second,
so waits are free in distance but never taken without need. The heuristic is the pair (exact
roadmap distance to the goal, fewest roadmap hops to the goal), one reverse Dijkstra and one BFS
per robot; both obey the triangle inequality, so the pair is admissible and consistent for the
lexicographic cost. Among equal priorities the deepest state goes first.

Safe intervals (Phillips and Likhachev, SIPP, ICRA 2011): the search does not expand every
waiting state (v, t), (v, t + 1), ... one by one. A node's timeline splits into *runs*: maximal
stretches of timesteps where it is valid and waiting in it is collision free. A search label is
(node, arrival time, distance); from a label the robot may leave at any timestep of its run, and
for every neighbor only the earliest arrival in each of the neighbor's runs is generated (a
later arrival in the same run, at the same distance, can be reached by waiting). A label is
dominated, and not expanded, when a label already expanded in the same run arrived no later at
no greater distance. This is exact: the search returns the same optimal cost as the plain
(node, t) search, with far fewer expansions when robots must wait or detour. Later arrivals
(into later runs of a neighbor, or after a failed first attempt) are generated lazily by
continuation entries whose priority bounds the labels they produce, so A*'s order is kept.

Horizon, derived rather than guessed: after the planned network's last motion (``end``) the
world no longer changes, so a run that reaches ``end`` lasts forever and every arrival after
``end`` is equivalent to one at ``end``. The state space is finite and the search complete for a
fixed order: if a valid path exists it is found.

A robot may stop at its goal only if staying there is valid for every timestep up to ``end``
(its run at the goal lasts forever); after that the network is static.

``release`` (default 0) holds the robot at its start until that timestep (waits only). The
search stays complete for the paths that respect the release time. LCGP uses it only as a
heuristic constraint on anchors (paper footnote on anchor behaviour), see
``planner.roadmap_robot_planner``.

``deadline`` (a ``budget.Deadline``) is asked every ``DEADLINE_EVERY`` expansions; when it has
passed the search raises ``budget.TimeLimitReached``.
"""

from __future__ import annotations

import heapq
import itertools
import sys
from dataclasses import dataclass
from functools import partial

import numpy as np

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.planning.budget import Deadline
from lcgp_gtsam.planning.network import PlannedNetwork
from lcgp_gtsam.planning.roadmap_search.occupancy import NetworkOccupancy
from lcgp_gtsam.planning.roadmap_search.validity import ValidSets

#: Radius (in roadmap edges) of the validity prefetch around an expanded node: smaller radii
#: mean more, smaller LC batches; larger ones evaluate candidates the search never reaches.
PREFETCH_HOPS = 3
#: Label expansions between two looks at the clock (for ``deadline``).
DEADLINE_EVERY = 64
#: The objectives of both roadmap searches (see the module docstrings).
OBJECTIVES = ("distance", "time")
#: Run end of a run that reaches the network's end: the node stays valid forever.
FOREVER = sys.maxsize

_LABEL, _RETRY, _LATER = 0, 1, 2


@dataclass
class SearchStats:
    """Counters of one search: ``expanded`` labels (a label is a node with an arrival time),
    ``dominated`` labels dropped at expansion, ``max_t`` the latest timestep some expanded
    label could stay until (its run's end, the static layer for runs that last), ``best_h`` and
    ``best_node`` the closest approach to the goal, ``motion_rejections`` moves refused."""

    expanded: int = 0
    max_t: int = 0
    best_h: float = np.inf
    best_node: int = -1
    motion_rejections: int = 0
    dominated: int = 0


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
    occupancy: NetworkOccupancy,
    objective: str = "distance",
    release: int = 0,
    deadline: Deadline | None = None,
) -> tuple[list[int], SearchStats]:
    """Nodes per timestep from ``start`` (t = 0) to ``goal``; raises ``NoPath`` if none.

    ``valid`` must include the vertex separation from the planned robots (the ``ValidSets``
    contract): waits are then checked only for passes during a step. ``occupancy`` (built for
    these ``positions`` and ``neighbors`` with the robot's footprint separation, synced with
    ``network`` here) answers the wait and move questions from its tables.
    """
    if objective not in OBJECTIVES:
        raise InputError("objective", f"must be 'distance' or 'time', got {objective!r}")
    occupancy = occupancy.sync(network)
    deadline = deadline if deadline is not None else Deadline(None)
    deadline.check(0)
    time_first = objective == "time"
    end = network.end
    release = max(int(release), 0)
    layer = max(end, release)
    stats = SearchStats()
    if not np.isfinite(heuristic[start]):
        raise NoPath(0, "the goal is not connected to the start on the roadmap", stats)
    if not valid.valid(np.array([start]), 0)[0]:
        raise NoPath(0, "its start is not in its valid set at t=0", stats)

    has_planned = len(network) > 0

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

    vcache: dict[tuple[int, int], bool] = {}

    def is_valid(u: int, s: int, around: int) -> bool:
        """Validity of node u at timestep s (prefetching the ball around ``around``)."""
        k = s if s < end else end
        r = vcache.get((u, k))
        if r is None:
            r = vcache[(u, k)] = bool(valid.valid(np.array([u]), k, partial(ball, around))[0])
        return r

    def valid_batch(cand: np.ndarray, s: int, around: int) -> np.ndarray:
        k = s if s < end else end
        ok = valid.valid(cand, k, partial(ball, around))
        for u, r in zip(cand.tolist(), ok.tolist(), strict=True):
            vcache[(u, k)] = r
        return ok

    risk = getattr(valid, "risk", None)  # the chance-constraint margins, if any

    def wait_clear(v: int, s: int) -> bool:
        """Waiting at v from s to s + 1 keeps the separation from every planned robot."""
        if s >= end:
            return True  # static world: the separation (and its margin) is part of validity
        if occupancy.wait_blocked[s, v]:
            return False
        here = np.array([v])
        return risk is None or bool(valid.motions_safe(s, here, here, None)[0])

    run_memo: dict[tuple[int, int], int] = {}

    def run_end(v: int, t: int) -> int:
        """Last timestep of the run of v that contains t (v valid at t), or FOREVER."""
        if t >= end:
            return FOREVER
        e = run_memo.get((v, t))
        if e is not None:
            return e
        s = t
        while s < end and wait_clear(v, s) and is_valid(v, s + 1, v):
            s += 1
        e = FOREVER if s >= end else s
        for k in range(t, min(s, end) + 1):
            run_memo[(v, k)] = e
        return e

    def moves_clear(eids: np.ndarray, s: int) -> np.ndarray:
        """Moves along the directed edges ``eids`` during timestep s keep the separation from
        the planned robots."""
        if not has_planned:
            ok = np.ones(len(eids), dtype=bool)
        else:
            ok = ~occupancy.move_blocked[s if s < end else end, eids]
            stats.motion_rejections += int(len(ok) - ok.sum())
        if risk is not None and ok.any():
            idx = np.flatnonzero(ok)
            e = eids[idx]
            ok[idx] = valid.motions_safe(s, occupancy.edge_from[e], occupancy.edge_to[e], e)
        return ok

    succ: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def successors(v: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Neighbors of v with finite heuristic, their step lengths and directed edge ids
        (the occupancy's), computed once."""
        out = succ.get(v)
        if out is None:
            cand = np.asarray(neighbors[v], dtype=np.intp)
            keep = np.flatnonzero(np.isfinite(heuristic[cand]))
            cand = cand[keep]
            step = np.sqrt(((positions[cand] - positions[v]) ** 2).sum(axis=1))
            eids = keep + occupancy.edge_offset[v]
            out = succ[v] = (cand, step, eids)
        return out

    def priority(g: float, t: int, u: int) -> tuple[float, float, float]:
        """Lexicographic f = g + h over (distance, time) or (time, distance), deepest first."""
        f_dist = round(g + float(heuristic[u]), 9)
        f_time = t + int(hops[u])
        return (f_time, f_dist, -t) if time_first else (f_dist, f_time, -g)

    # labels[i] = (node, arrival, distance, parent label, departure from the parent, step
    # length, directed edge id from the parent)
    labels: list[tuple[int, int, float, int, int, float, int]] = [(start, 0, 0.0, -1, -1, 0.0, -1)]
    window: dict[int, int] = {}  # expanded label -> last timestep it may depart
    closed: dict[tuple[int, int], list[tuple[int, float]]] = {}
    best_at: dict[tuple[int, int], float] = {}
    counter = itertools.count()
    heap: list[tuple] = [(*priority(0.0, 0, start), next(counter), _LABEL, 0)]
    heappop, heappush = heapq.heappop, heapq.heappush

    def push_label(u: int, a: int, g: float, parent: int, dep: int, du: float, eid: int) -> None:
        gr = round(g, 9)
        labels.append((u, a, g, parent, dep, du, eid))
        lid = len(labels) - 1
        prev = best_at.get((u, a))
        if prev is not None and prev <= gr:
            # dominated at birth, but the parent's later departures may still reach later
            # runs of u that nothing else reaches
            if window[parent] > dep:
                heappush(heap, (*priority(g, a + 1, u), next(counter), _LATER, lid))
            return
        best_at[(u, a)] = gr
        heappush(heap, (*priority(g, a, u), next(counter), _LABEL, lid))

    def scan(parent: int, u: int, du: float, eid: int, s: int) -> None:
        """From the parent label, the earliest departure >= s that reaches u validly."""
        v, _, g, _, _, _, _ = labels[parent]
        last = window[parent]
        edge = np.array([eid])
        while s <= last:
            if is_valid(u, s + 1, v) and moves_clear(edge, s)[0]:
                push_label(u, s + 1, g + du, parent, s, du, eid)
                return
            s += 1

    found: int | None = None
    pops = 0
    while heap:
        pops += 1
        if pops % DEADLINE_EVERY == 0:
            deadline.check(stats.max_t)
        entry = heappop(heap)
        kind = entry[4]
        if kind == _RETRY:
            _, _, _, _, _, parent, u, du, eid, s = entry
            scan(parent, u, du, eid, s)
            continue
        lid = entry[5]
        v, t, g, parent, dep, du, eid = labels[lid]
        if kind == _LATER:
            # the parent's later departures that reach v's next run
            e = run_end(v, t)
            if e != FOREVER and e <= window[parent]:
                scan(parent, v, du, eid, e)
            continue
        e = run_end(v, t)
        if parent >= 0 and window[parent] > dep:
            # later runs of v reachable from the parent: bounded below by this label
            heappush(heap, (*priority(g, t + 1, v), next(counter), _LATER, lid))
        key = (v, e)
        gr = round(g, 9)
        bucket = closed.get(key)
        if bucket is not None and any(t0 <= t and g0 <= gr for t0, g0 in bucket):
            stats.dominated += 1
            continue
        if bucket is None:
            closed[key] = [(t, gr)]
        else:
            bucket.append((t, gr))
        stats.expanded += 1
        e_eff = layer if e == FOREVER else e
        if e_eff > stats.max_t:
            stats.max_t = e_eff
        if heuristic[v] < stats.best_h:
            stats.best_h, stats.best_node = float(heuristic[v]), v
        if v == goal and e == FOREVER:
            found = lid
            break
        s0 = max(t, release)
        last = e if e != FOREVER else max(s0, layer)
        if s0 > last:
            continue
        window[lid] = last
        cand, step, eids = successors(v)
        if len(cand) == 0:
            continue
        ok = valid_batch(cand, s0 + 1, v)
        if ok.any():
            ok[ok] = moves_clear(eids[ok], s0)
        for u, du_, e_, good in zip(
            cand.tolist(), step.tolist(), eids.tolist(), ok.tolist(), strict=True
        ):
            if good:
                push_label(u, s0 + 1, g + du_, lid, s0, du_, e_)
            elif s0 < last:
                heappush(
                    heap,
                    (*priority(g + du_, s0 + 2, u), next(counter), _RETRY, lid, u, du_, e_, s0 + 1),
                )

    if found is not None:
        return _unwind(labels, found), stats
    if stats.max_t < layer:
        reason = (
            f"its valid set ran out at t={stats.max_t + 1}: no valid, collision-free "
            f"state is reachable then ({stats.expanded} states explored; closest approach "
            f"{stats.best_h:.2f} m of roadmap distance to the goal)"
        )
        raise NoPath(stats.max_t + 1, reason, stats)
    reason = (
        f"the goal is not reachable within its valid set, even after every planned robot "
        f"is at rest (t={end}); closest approach {stats.best_h:.2f} m of roadmap distance "
        f"to the goal ({stats.expanded} states explored)"
    )
    raise NoPath(end, reason, stats)


def _unwind(labels: list[tuple[int, int, float, int, int, float, int]], lid: int) -> list[int]:
    """Nodes per timestep: each label's node is held from its arrival until the next
    label's departure."""
    chain: list[tuple[int, int, int]] = []
    while lid >= 0:
        node, arrival, _, parent, dep, _, _ = labels[lid]
        chain.append((node, arrival, dep))
        lid = parent
    chain.reverse()
    path: list[int] = []
    for k, (node, arrival, _) in enumerate(chain):
        leave = chain[k + 1][2] if k + 1 < len(chain) else arrival
        path.extend([node] * (leave - arrival + 1))
    return path
