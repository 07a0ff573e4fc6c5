"""The compiled per-timestep work of the roadmap sweep (``sweep._sweep``), around its LC call.

One layer of the sweep is three calls: :func:`layer_candidates` (the clear waits and moves out of
the live states and the nodes whose validity is needed), the validity question itself (Python,
``ValidSets.valid``), then :func:`layer_advance` (the next layer's distances, predecessors and
live states). The floating-point work is fixed operation by operation: a move's cost is
``g[u] + |uv|``, its cost-limit key ``(g[u] + |uv|) + h(v)``, rounded to 9 decimals the way
``np.round`` rounds (``rint(x * 1e9) / 1e9``), so the kernels give the same bits as the same
formulas evaluated with numpy arrays.

Directed edge ids follow the occupancy's CSR layout (the edges out of v are ``offset[v]`` ..
``offset[v + 1] - 1``); live states are kept in increasing node order, so moves are visited in
increasing edge id and the first equally good move into a node is the one with the lowest id.
"""

from __future__ import annotations

import numpy as np

from lcgp_gtsam._jit import jit

#: Predecessor codes besides edge ids: reached by waiting, not reached.
WAIT, NONE = -1, -2


@jit
def round9(x: float) -> float:
    """``np.round(x, 9)`` for a float: numpy scales by 1e9, rounds half to even, scales back."""
    return np.rint(x * 1e9) / 1e9


@jit
def layer_candidates(
    live: np.ndarray,
    g: np.ndarray,
    wait_blocked: np.ndarray,
    move_blocked: np.ndarray,
    offset: np.ndarray,
    edge_to: np.ndarray,
    edge_length: np.ndarray,
    edge_useful: np.ndarray,
    heuristic: np.ndarray,
    moving: bool,
    limited: bool,
    limit: float,
    goal: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """(waits, moves, their targets, their costs, candidates, motion rejections) of one layer.

    ``wait_blocked`` and ``move_blocked`` are the occupancy rows of the step. Waits are the live
    nodes whose wait is clear; moves (when ``moving``) are the edges out of live nodes toward a
    node from which the goal is reachable (``edge_useful``), within the cost limit (when
    ``limited``: the rounded key is at most ``limit``, the already rounded limit) and clear;
    moves within the limit but blocked are counted as rejections. A move's cost is
    ``g[u] + |uv|``. The candidates are the nodes one clear wait or move away, and the goal,
    each once, in increasing order.
    """
    n = len(g)
    mark = np.zeros(n, dtype=np.bool_)
    waits = np.empty(len(live), dtype=np.intp)
    nw = 0
    total = 0
    for i in range(len(live)):
        v = live[i]
        if not wait_blocked[v]:
            waits[nw] = v
            nw += 1
            mark[v] = True
        total += offset[v + 1] - offset[v]
    if not moving:
        total = 0
    moves = np.empty(total, dtype=np.intp)
    move_to = np.empty(total, dtype=np.intp)
    move_cost = np.empty(total)
    nm = 0
    rejections = 0
    if moving:
        for i in range(len(live)):
            u = live[i]
            gu = g[u]
            for e in range(offset[u], offset[u + 1]):
                if not edge_useful[e]:
                    continue
                v = edge_to[e]
                c = gu + edge_length[e]
                if limited and not round9(c + heuristic[v]) <= limit:
                    continue
                if move_blocked[e]:
                    rejections += 1
                    continue
                moves[nm] = e
                move_to[nm] = v
                move_cost[nm] = c
                nm += 1
                mark[v] = True
    mark[goal] = True
    cand = np.empty(n, dtype=np.intp)
    k = 0
    for v in range(n):  # without a branch: write every node, keep the marked ones
        cand[k] = v
        k += mark[v]
    return waits[:nw], moves[:nm], move_to[:nm], move_cost[:nm], cand[:k], rejections


@jit
def layer_advance(
    g: np.ndarray,
    waits: np.ndarray,
    moves: np.ndarray,
    move_to: np.ndarray,
    move_cost: np.ndarray,
    cand: np.ndarray,
    ok: np.ndarray,
    heuristic: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """(next g, predecessors, next live nodes, live node nearest the goal) of one layer.

    ``moves``, ``move_to`` and ``move_cost`` are those of :func:`layer_candidates`; ``ok[i]``
    is the validity of ``cand[i]`` at the next timestep. A node's next distance is the least
    of its valid wait (distance unchanged) and its valid moves' costs; its predecessor is the
    wait when the wait is as good, else the lowest-id best move (edge id; ``WAIT`` / ``NONE``
    otherwise). The nearest live node is the first of least heuristic, -1 when none is live.
    """
    n = len(g)
    is_valid = np.zeros(n, dtype=np.bool_)
    for i in range(len(cand)):
        if ok[i]:
            is_valid[cand[i]] = True
    new_g = np.full(n, np.inf)
    for i in range(len(waits)):
        w = waits[i]
        if is_valid[w]:
            new_g[w] = g[w]
    # a strictly better move replaces the best so far, so the first (lowest id) of equally
    # good moves is kept; a wait as good as the best move wins below
    pred = np.full(n, NONE, dtype=np.int32)
    for i in range(len(moves)):
        v = move_to[i]
        if is_valid[v] and move_cost[i] < new_g[v]:
            new_g[v] = move_cost[i]
            pred[v] = moves[i]
    for i in range(len(waits)):
        w = waits[i]
        if is_valid[w] and g[w] == new_g[w]:
            pred[w] = WAIT
    live = np.empty(len(cand), dtype=np.intp)
    k = 0
    for i in range(len(cand)):  # without a branch: write every candidate, keep the reached
        v = cand[i]
        live[k] = v
        k += np.isfinite(new_g[v])
    nearest = -1
    for i in range(k):
        v = live[i]
        if nearest < 0 or heuristic[v] < heuristic[nearest]:
            nearest = v
    return new_g, pred, live[:k], nearest
