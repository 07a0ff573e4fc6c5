"""The valid sets of one robot: which roadmap nodes it may occupy at each timestep.

For the robot being planned, a node is valid at t when it keeps the footprint separation from
every planned robot at t (vertex conflicts) and, for a non-anchor under LCGP, when it is in the
connected set and the LC-SAT set (paper eqs. connected / LC-SAT / valid): the network of the
planned robots at t plus this robot at the node satisfies the localizability constraint.
Reachability is the search's business. Results are memoized per timestep and computed in
batches with the fast exact incremental check; after the network's last motion every timestep
shares one entry, so the static valid set is computed once.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.sparse import csr_matrix

from lcgp_gtsam.estimation.lc import IncrementalLCChecker
from lcgp_gtsam.model.constraints import LocalizabilityConstraint
from lcgp_gtsam.model.noise import RangeNoise
from lcgp_gtsam.planning.network import PlannedNetwork
from lcgp_gtsam.planning.risk import RobotRisk
from lcgp_gtsam.planning.roadmap_search.occupancy import NetworkOccupancy

UNKNOWN, INVALID, VALID = -1, 0, 1


class CheckerChain:
    """The latest LC checker per timestep, shared by the robots of one planning order.

    Robots are planned one after another, so the network the next robot is checked against at
    t is the previous robot's network at t plus the previous robot: its checker is built as an
    update of the previous one (``IncrementalLCChecker(previous=...)``) instead of from
    scratch. Asked again for the same network (a robot searched a second time), it returns
    the same checker.
    """

    def __init__(self) -> None:
        self._latest: dict[int, IncrementalLCChecker] = {}

    def get(
        self,
        t: int,
        positions: np.ndarray,
        anchors: np.ndarray,
        sensing_radius: float,
        noise: RangeNoise,
        constraint: LocalizabilityConstraint,
    ) -> IncrementalLCChecker:
        prev = self._latest.get(t)
        if (
            prev is not None
            and prev.positions.shape == positions.shape
            and prev.constraint == constraint
            and prev.noise == noise
            and prev.sensing_radius == sensing_radius
            and np.array_equal(prev.anchors, anchors)
            and np.array_equal(prev.positions, positions)
        ):
            return prev
        checker = IncrementalLCChecker(
            positions, anchors, sensing_radius, noise, constraint, previous=prev
        )
        self._latest[t] = checker
        return checker


class ValidSets:
    """Lazily evaluated, memoized node validity for one robot against a planned network."""

    def __init__(
        self,
        nodes: np.ndarray,
        network: PlannedNetwork,
        *,
        min_separation: float,
        constraint: LocalizabilityConstraint | None,
        sensing_radius: float,
        noise: RangeNoise,
        require_connected: bool,
        occupancy: NetworkOccupancy | None = None,
        start: int | None = None,
        adjacency: csr_matrix | None = None,
        checkers: CheckerChain | None = None,
        risk: RobotRisk | None = None,
    ) -> None:
        self.nodes = nodes
        self.network = network
        self.min_separation = min_separation
        self.constraint = constraint
        self.sensing_radius = sensing_radius
        self.noise = noise
        self.require_connected = require_connected
        # forward reachability from the robot's start through the valid sets (see ``_advance``)
        if (start is None) != (adjacency is None):
            raise ValueError("give both start and adjacency, or neither")
        self.start = None if start is None else int(start)
        self.adjacency = adjacency
        self._front: np.ndarray | None = None  # R_k as a node mask, k = self._front_k
        self._front_k = -1
        # the geometric half from precomputed tables when given (synced with ``network``)
        self.occupancy = occupancy.sync(network) if occupancy is not None else None
        self._memo: dict[int, np.ndarray] = {}
        self._checkers: dict[int, IncrementalLCChecker] = {}
        self._chain = checkers
        # the chance-constraint margins (planning.risk), None: the plain valid sets
        self.risk = risk
        self.lc_checks = 0
        self.lc_rejections = 0
        self.separation_rejections = 0
        self.outside_front = 0  # nodes asked about before the end outside the reachable batches

    def valid(
        self,
        nodes: np.ndarray,
        t: int,
        prefetch: np.ndarray | Callable[[], np.ndarray] | None = None,
    ) -> np.ndarray:
        """Validity of ``nodes`` (int array) at timestep t, computing unknown ones in one batch.

        When something must be computed, the unknown nodes of ``prefetch`` (typically the
        search's next frontier; an array, or a callable returning one, called only then) are
        computed in the same batch: one larger call to the LC check costs far less than
        several small ones.
        """
        k = t if t < self.network.end else self.network.end
        if self.adjacency is not None and k > self._front_k and k < self.network.end:
            self._advance(k)
        memo = self._row(k)
        vals = memo[nodes]
        if vals.min() != UNKNOWN:
            return vals == VALID
        todo = nodes[vals == UNKNOWN]
        if len(todo):
            if k < self.network.end and self.adjacency is not None:
                self.outside_front += len(todo)  # never, when the asker is the search
            if prefetch is not None:
                if callable(prefetch):
                    prefetch = prefetch()
                todo = np.concatenate((todo, prefetch[memo[prefetch] == UNKNOWN]))
            # unique nodes, by a mask (O(N), no sort)
            mark = np.zeros(len(self.nodes), dtype=bool)
            mark[todo] = True
            todo = np.flatnonzero(mark)
            memo[todo] = np.where(self._evaluate(todo, k), VALID, INVALID)
            vals = memo[nodes]
        return vals == VALID

    def _row(self, k: int) -> np.ndarray:
        memo = self._memo.get(k)
        if memo is None:
            memo = self._memo[k] = np.full(len(self.nodes), UNKNOWN, dtype=np.int8)
        return memo

    def _advance(self, k: int) -> None:
        """Evaluate, one batch per timestep, every node the robot could occupy up to k.

        R_0 = {start} if valid, R_j = valid nodes of D_j = R_(j-1) plus its roadmap neighbors
        (a move or a wait from a node of R_(j-1)). Every state the search asks about at j is in
        D_j: it asks about a node at j only from a state valid at j - 1 (its own node when
        waiting, a neighbor when moving), and such a node is in R_(j-1) by induction. So one
        LC batch per timestep answers the whole search, on far fewer nodes than everything
        within j hops (collisions between moving robots are ignored here, so R is a superset).
        """
        assert self.adjacency is not None and self.start is not None
        while self._front_k < k:
            j = self._front_k + 1
            if self._front is None:
                cand = np.array([self.start], dtype=np.intp)
            else:
                grown = self._front | (self.adjacency @ self._front.astype(np.float64) > 0)
                cand = np.flatnonzero(grown)
            memo = self._row(j)
            todo = cand[memo[cand] == UNKNOWN]
            if len(todo):
                memo[todo] = np.where(self._evaluate(todo, j), VALID, INVALID)
            front = np.zeros(len(self.nodes), dtype=bool)
            front[cand[memo[cand] == VALID]] = True
            self._front, self._front_k = front, j

    def _evaluate(self, nodes: np.ndarray, t: int) -> np.ndarray:
        ok = self._evaluate_plain(nodes, t)
        if self.risk is not None:
            self.risk.reject(nodes[~ok], t)
            idx = np.flatnonzero(ok)
            others = self.network.at(t)
            lc = self.constraint is not None and self.constraint.e_active

            def lambda_min(points: np.ndarray) -> np.ndarray:
                return self._checker(t, others).lambda_min(points)

            passed = self.risk.evaluate(
                nodes[idx], self.nodes[nodes[idx]], t, others, lambda_min if lc else None
            )
            ok[idx] = passed
        return ok

    def motions_safe(
        self, t: int, src: np.ndarray, dst: np.ndarray, edges: np.ndarray | None
    ) -> np.ndarray:
        """Whether the moves src -> dst during step t (along the directed ``edges``; None for
        waits) keep the risk margins (all True without risk). The ends' validity is
        computed first when unknown."""
        if self.risk is None or len(src) == 0:
            return np.ones(len(src), dtype=bool)
        for nodes, k in ((src, t), (dst, t + 1)):
            unknown = np.isnan(self.risk.rho_row(nodes, self.row_of(k)))
            if unknown.any():  # (the searches ask about evaluated states only)
                self.valid(np.unique(nodes[unknown]), k)
        return self.risk.motions_safe(t, src, dst, edges, self.row_of)

    def row_of(self, t: int) -> int:
        """The memo row of timestep t (timesteps after the network's end share one)."""
        return t if t < self.network.end else self.network.end

    def _evaluate_plain(self, nodes: np.ndarray, t: int) -> np.ndarray:
        pts = self.nodes[nodes]
        others = self.network.at(t)
        if len(others) == 0:
            return np.ones(len(nodes), dtype=bool)
        lc = self.constraint is not None and not self.constraint.is_trivial
        occ = self.occupancy
        if occ is not None:
            row = occ.row(t)
            ok = ~occ.too_close[row, nodes]
            self.separation_rejections += int((~ok).sum())
            if self.require_connected or lc:
                count = occ.in_range[row, nodes]
                if self.require_connected:
                    ok &= count > 0
                if lc:  # Lemma 1: fewer than d robots in range -> singular FIM, LC fails
                    lemma = ok & (count < others.shape[1])
                    if self.require_connected:
                        lemma &= count > 0
                    n_lemma = int(lemma.sum())
                    self.lc_checks += n_lemma  # counted as the checker would have
                    self.lc_rejections += n_lemma
                    ok &= ~lemma
        else:
            d = np.linalg.norm(pts[:, None, :] - others[None, :, :], axis=2)
            ok = np.all(d >= self.min_separation, axis=1)
            self.separation_rejections += int((~ok).sum())
            if self.require_connected:
                ok &= np.any(d < self.sensing_radius, axis=1)
        if lc and ok.any():
            idx = np.flatnonzero(ok)
            passed = self._checker(t, others).check(pts[idx])
            self.lc_checks += len(idx)
            self.lc_rejections += int((~passed).sum())
            ok[idx] = passed
        return ok

    def _checker(self, t: int, others: np.ndarray) -> IncrementalLCChecker:
        """One incremental checker per timestep: its setup (M^-1) is shared by all batches,
        and with a :class:`CheckerChain` it extends the previous robot's."""
        checker = self._checkers.get(t)
        if checker is None:
            assert self.constraint is not None
            anchors = self.network.anchor_mask
            if self._chain is not None:
                checker = self._chain.get(
                    t, others, anchors, self.sensing_radius, self.noise, self.constraint
                )
            else:
                checker = IncrementalLCChecker(
                    others, anchors, self.sensing_radius, self.noise, self.constraint
                )
            self._checkers[t] = checker
        return checker
