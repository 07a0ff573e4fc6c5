"""Where the planned robots are, per roadmap node, edge and timestep: the cheap half of validity.

For the robot being planned, every (node, t) question that does not involve the Fisher
information is geometric: is a planned robot within the footprint separation (a vertex
conflict), how many planned robots are within sensing range (the connected set, and Lemma 1's
d-neighbor minimum), can a planned robot pass through the node's footprint while the robot
waits there, and does a move along a roadmap edge during a step come within the separation of
a planned robot's own motion during that step. Asking these per query costs a small numpy call
each, hundreds of thousands of times per robot at scale; here they are tables over
(timestep, node) and (timestep, directed edge), filled with KD-tree range queries when a robot
joins the network (one batch of queries per robot, not per search state) and shared by every
later robot of the same planning order.

Tables have rows 0..end (the network's last motion). After ``end`` every planned robot is at
rest, so row ``end`` holds for all later timesteps. ``wait_blocked[s]`` only records passes
during a step (both endpoints are vertex conflicts, already in ``too_close``);
``move_blocked[s, e]`` is exactly ``not motion.motions_clear`` for the move along directed edge
e during step s (its endpoints included). Directed edge ids follow ``neighbors``: the edges
out of v are ``edge_offset[v]`` .. ``edge_offset[v + 1] - 1``, in the order of ``neighbors[v]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import chain

import numpy as np
from scipy.spatial import cKDTree

from lcgp_gtsam.planning.motion import closest_approach
from lcgp_gtsam.planning.network import PlannedNetwork


class NetworkOccupancy:
    """Per-(timestep, node) geometry of one planned network, kept in step with its robots."""

    def __init__(
        self,
        nodes: np.ndarray,
        neighbors: Sequence[np.ndarray],
        *,
        min_separation: float,
        sensing_radius: float,
    ) -> None:
        self.nodes = np.asarray(nodes, dtype=float)
        self.tree = cKDTree(self.nodes)
        self.min_separation = float(min_separation)
        self.sensing_radius = float(sensing_radius)
        degree = np.array([len(nb) for nb in neighbors], dtype=np.intp)
        if len(degree) != len(self.nodes):
            raise ValueError("neighbors must have one entry per node")
        self.edge_offset = np.concatenate([[0], np.cumsum(degree)]).astype(np.intp)
        self.edge_from = np.repeat(np.arange(len(self.nodes), dtype=np.intp), degree)
        self.edge_to = (
            np.concatenate([np.asarray(nb, dtype=np.intp) for nb in neighbors])
            if degree.sum()
            else np.zeros(0, dtype=np.intp)
        )
        a, b = self.nodes[self.edge_from], self.nodes[self.edge_to]
        self.edge_length = np.sqrt(((b - a) ** 2).sum(axis=1))
        self._half_edge = 0.5 * float(self.edge_length.max()) if len(a) else 0.0
        self.edge_tree = cKDTree(0.5 * (a + b)) if len(a) else None
        self.network: PlannedNetwork | None = None
        self._reset()

    def _reset(self) -> None:
        n = len(self.nodes)
        self._included = 0
        self.end = 0
        # each table is a view of the first end + 1 rows of a buffer with spare rows, so that
        # growing it copies only the new rows (the buffers grow geometrically)
        self._buffers = {
            "too_close": np.zeros((1, n), dtype=bool),
            "in_range": np.zeros((1, n), dtype=np.int16),
            "wait_blocked": np.zeros((1, n), dtype=bool),
            "move_blocked": np.zeros((1, len(self.edge_from)), dtype=bool),
        }
        self.too_close = self._buffers["too_close"]
        self.in_range = self._buffers["in_range"]
        self.wait_blocked = self._buffers["wait_blocked"]
        self.move_blocked = self._buffers["move_blocked"]

    def sync(self, network: PlannedNetwork) -> NetworkOccupancy:
        """Bring the tables up to date with ``network`` (a new network starts from scratch)."""
        if network is not self.network or len(network) < self._included:
            self._reset()
            self.network = network
        if self._included < len(network):
            self._extend(network.end)
            stacked = network.stacked()
            for k in range(self._included, len(network)):
                self._add(stacked[k], len(network.trajectory(network.robots[k])) - 1)
            self._included = len(network)
        return self

    def row(self, t: int) -> int:
        return t if t < self.end else self.end

    # ------------------------------------------------------------------ building
    def _extend(self, end: int) -> None:
        """Grow the tables to rows 0..end: the robots already in are at rest after self.end,
        so the new rows repeat row self.end, and no robot passes a node during those steps."""
        if end <= self.end:
            return
        last = self.end
        for name, buf in self._buffers.items():
            if len(buf) < end + 1:
                grown = np.empty((max(end + 1, 2 * len(buf)), buf.shape[1]), dtype=buf.dtype)
                grown[: last + 1] = buf[: last + 1]
                self._buffers[name] = buf = grown
            buf[last + 1 : end + 1] = False if name == "wait_blocked" else buf[last]
            setattr(self, name, buf[: end + 1])
        self.end = end

    def _pairs(
        self, centres: np.ndarray, radii: np.ndarray | float, tree: cKDTree | None = None
    ) -> tuple[np.ndarray, ...]:
        """(row, point) pairs with the point of ``tree`` (default: the nodes) within radius of
        centres[row] (a KD-tree superset).

        The radii are widened by a relative 1e-9 so that rounding in the tree's distances can
        never drop a point on the boundary; callers filter exactly where it matters.
        """
        radii = np.asarray(radii, dtype=float) * (1.0 + 1e-9) + 1e-12
        tree = self.tree if tree is None else tree
        hits = tree.query_ball_point(centres, radii, return_sorted=False)
        counts = np.fromiter(map(len, hits), dtype=np.intp, count=len(hits))
        rows = np.repeat(np.arange(len(hits)), counts)
        cols = np.fromiter(chain.from_iterable(hits), dtype=np.intp, count=int(counts.sum()))
        return rows, cols

    def _add(self, path: np.ndarray, moving_until: int) -> None:
        """Add one planned robot whose positions are ``path`` (rows 0..end, held at the end)
        and which may move during steps 0..moving_until-1."""
        end = self.end
        path = path[: end + 1]
        # Rows after the robot's own end repeat its last row: compute rows 0..last only.
        last = min(moving_until, end)
        pts = path[: last + 1]

        def spread(rows: np.ndarray, cols: np.ndarray, table: np.ndarray) -> None:
            tail = rows == last
            table[rows[~tail], cols[~tail]] = True
            table[last:, cols[tail]] = True

        rows, cols = self._pairs(pts, self.min_separation)
        d = np.sqrt(((self.nodes[cols] - pts[rows]) ** 2).sum(axis=1))
        keep = d < self.min_separation
        spread(rows[keep], cols[keep], self.too_close)

        rows, cols = self._pairs(pts, self.sensing_radius)
        d = np.sqrt(((self.nodes[cols] - pts[rows]) ** 2).sum(axis=1))
        keep = d < self.sensing_radius
        rows, cols = rows[keep], cols[keep]
        tail = rows == last
        # each (row, node) pair occurs once (a ball query lists a point once), so a buffered
        # fancy-index increment counts exactly as np.add.at would
        self.in_range[rows[~tail], cols[~tail]] += 1
        self.in_range[last:, cols[tail]] += 1

        if last > 0:
            a0, a1 = pts[:-1], pts[1:]
            seg = np.sqrt(((a1 - a0) ** 2).sum(axis=1))
            # waits: nodes the robot passes within the separation of during a step
            rows, cols = self._pairs(0.5 * (a0 + a1), 0.5 * seg + self.min_separation)
            if len(rows):
                p = self.nodes[cols]
                dist = closest_approach(p, p, a0[rows], a1[rows])
                hit = dist < self.min_separation
                self.wait_blocked[rows[hit], cols[hit]] = True
            # moves along edges during the robot's own moving steps
            self._block_moves(a0, a1, np.arange(last))
        # moves along edges once it is at rest (all later steps: rows last..end)
        self._block_moves(pts[last:], pts[last:], None, rest_from=last)

    def _block_moves(
        self, a0: np.ndarray, a1: np.ndarray, steps: np.ndarray | None, rest_from: int = 0
    ) -> None:
        """Mark the directed edges whose move during step steps[i] comes within the separation
        of the motion a0[i] -> a1[i] (``steps`` None: one rest position for rows rest_from..).

        Two points closer than the separation at some instant have midpoints (of the edge and
        of the motion) closer than separation + half of each length: the KD-tree superset.
        """
        if self.edge_tree is None:
            return
        seg = np.sqrt(((a1 - a0) ** 2).sum(axis=1))
        rows, cols = self._pairs(
            0.5 * (a0 + a1), self.min_separation + self._half_edge + 0.5 * seg, self.edge_tree
        )
        if not len(rows):
            return
        dist = closest_approach(
            self.nodes[self.edge_from[cols]], self.nodes[self.edge_to[cols]], a0[rows], a1[rows]
        )
        hit = dist < self.min_separation
        if steps is None:
            self.move_blocked[rest_from:, cols[hit]] = True
        else:
            self.move_blocked[steps[rows[hit]], cols[hit]] = True
