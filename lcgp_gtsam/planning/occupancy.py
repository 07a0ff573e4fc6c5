"""Where the planned robots are, per roadmap node and timestep: the cheap half of validity.

For the robot being planned, every (node, t) question that does not involve the Fisher
information is geometric: is a planned robot within the footprint separation (a vertex
conflict), how many planned robots are within sensing range (the connected set, and Lemma 1's
d-neighbour minimum), can a planned robot pass through the node's footprint while the robot
waits there, and is any planned robot close enough that a move out of the node needs the exact
motion check at all. Asking these per query costs a small numpy call each, thousands of times
per robot; here they are tables over (timestep, node), filled with KD-tree range queries when a
robot joins the network (one batch of queries per robot, not per search state) and shared by
every later robot of the same planning order.

Tables have rows 0..end (the network's last motion). After ``end`` every planned robot is at
rest, so row ``end`` holds for all later timesteps. ``wait_blocked[s]`` only records passes
during a step (both endpoints are vertex conflicts, already in ``too_close``); ``crowded[s]``
marks nodes from which some move of at most ``max_step`` could come within the separation of a
planned robot during step s (triangle inequality on both displacements), so moves from all
other nodes are clear without computing anything.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from lcgp_gtsam.planning.motion import closest_approach
from lcgp_gtsam.planning.network import PlannedNetwork


class NetworkOccupancy:
    """Per-(timestep, node) geometry of one planned network, kept in step with its robots."""

    def __init__(
        self,
        nodes: np.ndarray,
        *,
        min_separation: float,
        sensing_radius: float,
        max_step: float,
    ) -> None:
        self.nodes = np.asarray(nodes, dtype=float)
        self.tree = cKDTree(self.nodes)
        self.min_separation = float(min_separation)
        self.sensing_radius = float(sensing_radius)
        self.max_step = float(max_step)
        self.network: PlannedNetwork | None = None
        self._reset()

    def _reset(self) -> None:
        n = len(self.nodes)
        self._included = 0
        self.end = 0
        self.too_close = np.zeros((1, n), dtype=bool)
        self.in_range = np.zeros((1, n), dtype=np.int16)
        self.wait_blocked = np.zeros((1, n), dtype=bool)
        self.crowded = np.zeros((1, n), dtype=bool)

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
        """Grow the tables to rows 0..end: the robots already in are at rest after self.end."""
        if end <= self.end:
            return
        extra = end - self.end
        last = self.end

        def held(table: np.ndarray) -> np.ndarray:
            return np.concatenate([table, np.repeat(table[last:], extra, axis=0)])

        self.too_close = held(self.too_close)
        self.in_range = held(self.in_range)
        self.crowded = held(self.crowded)
        self.wait_blocked = np.concatenate(
            [self.wait_blocked, np.zeros((extra, len(self.nodes)), dtype=bool)]
        )
        self.end = end

    def _pairs(self, centres: np.ndarray, radii: np.ndarray | float) -> tuple[np.ndarray, ...]:
        """(row, node) pairs with the node within radius of centres[row] (KD-tree superset).

        The radii are widened by a relative 1e-9 so that rounding in the tree's distances can
        never drop a node on the boundary; callers filter exactly where it matters.
        """
        radii = np.asarray(radii, dtype=float) * (1.0 + 1e-9) + 1e-12
        hits = self.tree.query_ball_point(centres, radii, return_sorted=False)
        counts = np.fromiter((len(h) for h in hits), dtype=np.intp, count=len(hits))
        rows = np.repeat(np.arange(len(hits)), counts)
        cols = np.fromiter((j for h in hits for j in h), dtype=np.intp, count=int(counts.sum()))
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
        np.add.at(self.in_range, (rows[~tail], cols[~tail]), 1)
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
            # moves: nodes close enough that a move of <= max_step may need the exact check
            rows, cols = self._pairs(a0, self.min_separation + self.max_step + seg)
            self.crowded[rows, cols] = True
        rows, cols = self._pairs(pts[last:], self.min_separation + self.max_step)
        self.crowded[last:, cols] = True
