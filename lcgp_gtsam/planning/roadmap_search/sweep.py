"""Optimal (node, timestep) planning for one robot as a forward sweep over time.

The same problem, objective and answers as the label-setting search (``sipp.search_path``):
moves along a roadmap edge and waits take one timestep, states must be valid (``ValidSets``)
and every motion must keep the footprint separation from the planned robots during the step;
cost is lexicographic, distance first and arrival time second (or the reverse with
``objective="time"``); a robot may stop at its goal only if staying there is valid until the
planned network is at rest (``end``), after which the world is static.

Why a sweep: the best distance to be at node v at timestep t+1 depends only on layer t,

    g[t+1][v] = min(g[t][v] if the wait at v during t is clear,
                    min over clear moves u -> v during t of g[t][u] + |uv|),   v valid at t+1,

so each timestep is one pass over the directed roadmap edges out of the live states (two
compiled calls of ``sweep_kernel`` around the validity question, not a Python loop per search
state). Validity is asked for exactly the nodes one clear move or wait away from a reachable
state, one batch per timestep: the forward reachable set, which the label-setting search also
ends up evaluating, since its runs walk every timestep to ``end``. After ``end`` the world is
static and the rest is one Dijkstra (scipy, compiled) to the goal over the static valid graph.

Exact and complete for a fixed order, like the label-setting search: every (node, t) layer up
to ``end`` is exhausted and the static continuation is a shortest path. Ties (equal distance
to 1e-9 m) go to the earlier arrival, also in the static layer (a second Dijkstra, by hops,
over the edges on shortest paths; for the time objective by length over the fewest-hop
edges). It needs the occupancy tables (``NetworkOccupancy``) for the per-edge move checks.

``deadline`` (a ``budget.Deadline``) is asked once per timestep of every pass; when it has
passed the sweep raises ``budget.TimeLimitReached``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.planning.budget import Deadline
from lcgp_gtsam.planning.network import PlannedNetwork
from lcgp_gtsam.planning.roadmap_search.occupancy import NetworkOccupancy
from lcgp_gtsam.planning.roadmap_search.sipp import OBJECTIVES, NoPath, SearchStats
from lcgp_gtsam.planning.roadmap_search.sweep_kernel import (
    NONE,
    WAIT,
    layer_advance,
    layer_candidates,
)

#: Cost limits of the successive sweeps, as multiples of the start's heuristic (then none).
#: The validity memo is shared by the passes, so a state a failed pass evaluated is not
#: evaluated again; but every pass asks again about each timestep, one more LC batch with its
#: fixed cost, so more and tighter limits do not pay (benchmarks/README.md, planner scaling).
COST_LIMIT_GROWTH = (1.1, 1.3)
#: Distances closer than this are ties (the label-setting search rounds to 1e-9 m likewise).
TIE_TOL = 1e-9


def sweep_path(
    positions: np.ndarray,
    start: int,
    goal: int,
    heuristic: np.ndarray,
    valid,
    network: PlannedNetwork,
    occupancy: NetworkOccupancy,
    objective: str = "distance",
    release: int = 0,
    from_start: np.ndarray | None = None,
    deadline: Deadline | None = None,
) -> tuple[list[int], SearchStats]:
    """Nodes per timestep from ``start`` (t = 0) to ``goal``; raises ``NoPath`` if none.

    ``heuristic`` is the exact roadmap distance to the goal (consistent). For the distance
    objective each pass has a cost limit: states with g + h above a limit C are not expanded,
    so validity (the LC) is never asked about nodes far off every good path. Since f = g + h
    never decreases along a path, every state with f <= C is still reached with its exact g, so
    a path of cost <= C found this way is optimal; otherwise C grows (COST_LIMIT_GROWTH, then
    none, so completeness and the failure report are those of the full sweep). ``valid`` must
    include the vertex separation (the ``ValidSets`` contract); ``occupancy`` must be built for
    ``positions`` and the roadmap's neighbors and is synced with ``network`` here.
    ``from_start`` (optional, the roadmap distance from the start) limits the static layer's
    validity questions too: a node u on a path of cost <= C has d(start, u) + h(u) <= C.
    """
    if objective not in OBJECTIVES:
        raise InputError("objective", f"must be 'distance' or 'time', got {objective!r}")
    deadline = deadline if deadline is not None else Deadline(None)
    limits = [math.inf]
    h0 = float(heuristic[start])
    if objective == "distance" and np.isfinite(h0) and h0 > 0:
        limits = [h0 * f for f in COST_LIMIT_GROWTH] + [math.inf]
    k = 0
    done = SearchStats()  # the states and rejections of the passes so far, for the totals
    while True:
        cost_limit = limits[k]
        try:
            path, stats, cost = _sweep(
                positions,
                start,
                goal,
                heuristic,
                valid,
                network,
                occupancy,
                objective,
                release,
                cost_limit,
                from_start,
                deadline,
            )
        except NoPath as exc:
            _add_counts(exc.stats, done)
            if cost_limit == math.inf:
                raise
        else:
            _add_counts(stats, done)
            if round(cost, 9) <= round(cost_limit, 9):
                return path, stats
            # a path exists; every state on a better one has f < cost: the next limit
            limits[k + 1 : k + 1] = [cost]
        k += 1


def _add_counts(stats: SearchStats, done: SearchStats) -> None:
    """Count the earlier passes in ``stats`` too, and remember the total in ``done``."""
    stats.expanded += done.expanded
    stats.motion_rejections += done.motion_rejections
    done.expanded, done.motion_rejections = stats.expanded, stats.motion_rejections


def _sweep(
    positions: np.ndarray,
    start: int,
    goal: int,
    heuristic: np.ndarray,
    valid,
    network: PlannedNetwork,
    occupancy: NetworkOccupancy,
    objective: str,
    release: int,
    cost_limit: float,
    from_start: np.ndarray | None,
    deadline: Deadline,
) -> tuple[list[int], SearchStats, float]:
    """One sweep expanding only states with g + h <= cost_limit: (path, stats, its cost)."""
    occ = occupancy.sync(network)
    end = network.end
    release = max(int(release), 0)
    n = len(positions)
    stats = SearchStats()
    if not np.isfinite(heuristic[start]):
        raise NoPath(0, "the goal is not connected to the start on the roadmap", stats)
    if not valid.valid(np.array([start]), 0)[0]:
        raise NoPath(0, "its start is not in its valid set at t=0", stats)
    ef, et, el = occ.edge_from, occ.edge_to, occ.edge_length
    offset = occ.edge_offset
    useful = np.isfinite(heuristic)
    edge_useful = useful[et]

    g = np.full(n, np.inf)
    g[start] = 0.0
    live = np.array([start], dtype=np.intp)
    preds: list[np.ndarray] = []  # preds[t][v]: how (v, t + 1) was reached
    goal_g = [0.0 if start == goal else np.inf]
    goal_valid = [bool(valid.valid(np.array([goal]), 0)[0])]
    _note(stats, heuristic, live, 0)
    limited = cost_limit < math.inf
    limit = round(cost_limit, 9) if limited else math.inf
    for t in range(end):
        deadline.check(t)
        # clear waits and moves out of the live states during step t, and the nodes they reach
        waits, moves, move_to, move_cost, cand, rejected = layer_candidates(
            live,
            g,
            occ.wait_blocked[t],
            occ.move_blocked[t],
            offset,
            et,
            el,
            edge_useful,
            heuristic,
            t >= release,
            limited,
            limit,
            goal,
        )
        stats.motion_rejections += rejected
        ok = np.asarray(valid.valid(cand, t + 1), dtype=np.bool_)
        if getattr(valid, "risk", None) is not None:  # the chance-constraint margins en route
            waits = waits[valid.motions_safe(t, waits, waits, None)]
            safe = valid.motions_safe(t, ef[moves], move_to, moves)
            moves, move_to, move_cost = moves[safe], move_to[safe], move_cost[safe]
        goal_valid.append(bool(ok[np.searchsorted(cand, goal)]))
        g, pred, live, nearest = layer_advance(
            g, waits, moves, move_to, move_cost, cand, ok, heuristic
        )
        preds.append(pred)
        goal_g.append(float(g[goal]))
        if len(live) == 0:
            reason = (
                f"its valid set ran out at t={t + 1}: no valid, collision-free state is "
                f"reachable then ({stats.expanded} states explored; closest approach "
                f"{stats.best_h:.2f} m of roadmap distance to the goal)"
            )
            raise NoPath(t + 1, reason, stats)
        stats.expanded += len(live)
        stats.max_t = t + 1
        if heuristic[nearest] < stats.best_h:
            stats.best_h, stats.best_node = float(heuristic[nearest]), int(nearest)

    # the goal may be the last stop at layer t only if staying there is valid until end
    stay = np.zeros(end + 1, dtype=bool)
    ok_after = True
    for t in range(end, -1, -1):
        ok_after = ok_after and goal_valid[t] and (t == end or not occ.wait_blocked[t, goal])
        if ok_after and t < end and getattr(valid, "risk", None) is not None:
            ok_after = bool(valid.motions_safe(t, np.array([goal]), np.array([goal]), None)[0])
        stay[t] = ok_after
    layer_g = np.where(stay, np.array(goal_g), np.inf)
    best_layer = _best_layer(layer_g, objective)

    # static continuation from layer end: Dijkstra to the goal over the static valid graph
    deadline.check(end)
    candidates = useful
    if cost_limit < math.inf and from_start is not None:
        candidates = useful & (from_start + heuristic <= cost_limit + TIE_TOL)
    static = _static_distances(occ, valid, goal, end, candidates, objective)
    hold = max(release, end)
    best_static = None
    finite = live[np.isfinite(static[0][live])] if static is not None else live[:0]
    if static is not None and len(finite):
        dist, _, hops = static
        total = g[finite] + dist[finite]
        if objective == "time":
            key = np.lexsort((total, hops[finite]))
        else:
            key = np.lexsort((hops[finite], np.round(total, 9)))
        v = int(finite[key[0]])
        best_static = (float(total[key[0]]), hold + int(hops[v]), v)

    use_static = best_static is not None and (
        best_layer is None
        or (objective == "distance" and round(best_static[0], 9) < round(layer_g[best_layer], 9))
    )
    if best_layer is None and best_static is None:
        reason = (
            f"the goal is not reachable within its valid set, even after every planned "
            f"robot is at rest (t={end}); closest approach {stats.best_h:.2f} m of roadmap "
            f"distance to the goal ({stats.expanded} states explored)"
        )
        raise NoPath(end, reason, stats)
    if use_static:
        assert best_static is not None and static is not None
        v = best_static[2]
        path = _unwind(preds, ef, v, end, start)
        path.extend([v] * (hold - end))
        nxt = static[1]
        while v != goal:
            v = int(nxt[v])
            path.append(v)
        return path, stats, best_static[0]
    assert best_layer is not None
    return _unwind(preds, ef, goal, best_layer, start), stats, float(layer_g[best_layer])


def _note(stats: SearchStats, heuristic: np.ndarray, live: np.ndarray, t: int) -> None:
    stats.expanded += len(live)
    stats.max_t = t
    k = int(np.argmin(heuristic[live]))
    if heuristic[live[k]] < stats.best_h:
        stats.best_h, stats.best_node = float(heuristic[live[k]]), int(live[k])


def _best_layer(layer_g: np.ndarray, objective: str) -> int | None:
    """The arrival layer: least distance then earliest, or earliest (then least distance)."""
    finite = np.flatnonzero(np.isfinite(layer_g))
    if not len(finite):
        return None
    if objective == "time":
        return int(finite[0])
    rounded = np.round(layer_g[finite], 9)
    return int(finite[np.flatnonzero(rounded == rounded.min())[0]])


def _static_distances(
    occ: NetworkOccupancy, valid, goal: int, end: int, useful: np.ndarray, objective: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(distance to the goal, next node toward it, hops) over the static valid graph, where
    the planned robots are at rest: edges between valid nodes whose move stays clear."""
    nodes = np.flatnonzero(useful)
    ok = np.zeros(len(useful), dtype=bool)
    ok[nodes[valid.valid(nodes, end)]] = True
    if not ok[goal]:
        return None
    e = np.flatnonzero(ok[occ.edge_from] & ok[occ.edge_to] & ~occ.move_blocked[occ.row(end)])
    if getattr(valid, "risk", None) is not None:
        e = e[valid.motions_safe(end, occ.edge_from[e], occ.edge_to[e], e)]
    n = len(useful)
    src, dst, w = occ.edge_from[e], occ.edge_to[e], occ.edge_length[e]

    def from_goal(sel: np.ndarray, weight: np.ndarray | None):
        # reversed edges: distances from the goal here are distances to it in the roadmap
        graph = csr_matrix(
            (np.ones(int(sel.sum())) if weight is None else weight[sel], (dst[sel], src[sel])),
            shape=(n, n),
        )
        return dijkstra(
            graph, directed=True, indices=goal, return_predecessors=True, unweighted=weight is None
        )

    # Lexicographic, in two exact passes: the primary cost to the goal, then the secondary
    # one over the edges that keep the primary optimal (to TIE_TOL for distances).
    every = np.ones(len(e), dtype=bool)
    if objective == "time":
        first, _ = from_goal(every, None)  # fewest hops
        tight = np.isfinite(first[dst]) & (first[dst] + 1 == first[src])
        dist, nxt = from_goal(tight, w)
    else:
        first, shortest = from_goal(every, w)  # shortest
        tight = np.isfinite(first[dst]) & (w + first[dst] <= first[src] + TIE_TOL)
        dist, nxt = from_goal(tight, None)
    reach = np.isfinite(dist)
    length, hops = _along(occ.nodes, nxt, reach)
    if objective != "time":
        # per-edge slack adds up along a path: where the fewest-hop path drifted more than
        # TIE_TOL from the shortest, follow the shortest-path tree instead (a path can only get
        # shorter by it, so every node's path stays within TIE_TOL of its shortest)
        over = reach & (length > first + TIE_TOL)
        if over.any():
            nxt = np.where(over, shortest, nxt)
            length, hops = _along(occ.nodes, nxt, reach)
    return length, nxt, hops


def _along(nodes: np.ndarray, nxt: np.ndarray, reach: np.ndarray) -> tuple[np.ndarray, ...]:
    """Length and hops of each node's path along a next-hop tree, by pointer jumping."""
    n = len(nxt)
    parent = np.where(reach & (nxt >= 0), nxt, np.arange(n))
    step = nodes[parent] - nodes
    length = np.where(reach, np.sqrt((step * step).sum(axis=1)), np.inf)
    hops = np.where(parent != np.arange(n), 1, 0).astype(np.int64)
    while True:
        up = parent[parent]
        if np.array_equal(up, parent):
            break
        length = length + np.where(parent != np.arange(n), length[parent], 0.0)
        hops = hops + np.where(parent != np.arange(n), hops[parent], 0)
        parent = up
    hops = np.where(reach, hops, np.iinfo(np.int64).max // 4)
    return length, hops


def _unwind(
    preds: list[np.ndarray], edge_from: np.ndarray, node: int, layer: int, start: int
) -> list[int]:
    """Nodes per timestep 0..layer ending at ``node``, from the per-layer predecessors."""
    path = [node]
    v = node
    for t in range(layer - 1, -1, -1):
        p = int(preds[t][v])
        if p == NONE:
            raise AssertionError("broken predecessor chain")  # pragma: no cover
        if p != WAIT:
            v = int(edge_from[p])
        path.append(v)
    path.reverse()
    assert path[0] == start
    return path
