"""The shared probabilistic roadmap every graph planner searches (paper section V).

Halton samples (scipy.stats.qmc) in the bounds shrunk by a margin, kept where a robot fits,
plus every start and goal; each node is joined to up to ``neighbors`` nearest nodes closer than
``max_edge`` whose straight segment is collision free. With speed limits (``max_speed``),
edges longer than one timestep's move are split into equal sub-edges
(:mod:`lcgp_gtsam.model.motion_limits`), so one edge per timestep respects them. The result is
deterministic for a scenario: the plain Halton sequence has no randomness, and the scrambled
one is seeded.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import networkx as nx
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from lcgp_gtsam.model.motion_limits import roadmap_step, subdivide_edges
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.model.world import World


@dataclass(frozen=True, eq=False)
class Roadmap:
    """Nodes 0..N-1 with positions, undirected edges with a ``length`` attribute.

    ``start_nodes[i]`` / ``goal_nodes[i]`` are the nodes of robot i (file order).
    ``neighbors[v]`` is an int array of v's neighbors (a fast view for the search loops).
    """

    graph: nx.Graph
    positions: np.ndarray
    start_nodes: tuple[int, ...]
    goal_nodes: tuple[int, ...]
    neighbors: tuple[np.ndarray, ...]

    @property
    def num_nodes(self) -> int:
        return len(self.positions)

    @property
    def num_edges(self) -> int:
        return self.graph.number_of_edges()

    @cached_property
    def _csr(self) -> csr_matrix:
        """The edge lengths as a symmetric sparse matrix, for scipy's C shortest paths."""
        n = self.num_nodes
        edges = np.array(
            [(u, v, w) for u, v, w in self.graph.edges(data="length")], dtype=float
        ).reshape(-1, 3)
        u, v, w = edges[:, 0].astype(np.intp), edges[:, 1].astype(np.intp), edges[:, 2]
        return csr_matrix(
            (np.concatenate([w, w]), (np.concatenate([u, v]), np.concatenate([v, u]))), shape=(n, n)
        )

    @property
    def adjacency(self) -> csr_matrix:
        """Sparse symmetric adjacency (entries are the edge lengths, all positive)."""
        return self._csr

    def distances_to(self, node: int) -> np.ndarray:
        """Exact roadmap distance from every node to ``node`` (inf where unreachable)."""
        return dijkstra(self._csr, directed=False, indices=int(node))

    def hops_to(self, node: int) -> np.ndarray:
        """Fewest roadmap edges from every node to ``node`` (a large number where unreachable)."""
        hops = dijkstra(self._csr, directed=False, indices=int(node), unweighted=True)
        out = np.full(self.num_nodes, np.iinfo(np.int32).max // 2, dtype=np.int64)
        finite = np.isfinite(hops)
        out[finite] = hops[finite].astype(np.int64)
        return out


def halton_samples(scenario: Scenario) -> np.ndarray:
    """The roadmap's raw Halton points in the bounds shrunk by the margin (before filtering)."""
    from scipy.stats import qmc  # scipy.stats takes about a second to import: only when sampling

    s = scenario.roadmap
    sampler = qmc.Halton(
        d=scenario.dimension,
        scramble=s.scramble,
        seed=np.random.default_rng(scenario.seed) if s.scramble else None,
    )
    unit = sampler.random(s.samples)
    lo = np.array([b[0] for b in scenario.bounds]) + s.margin
    hi = np.array([b[1] for b in scenario.bounds]) - s.margin
    return lo + unit * (hi - lo)


def build_roadmap(scenario: Scenario, world: World | None = None) -> Roadmap:
    """Build the scenario's roadmap (see the module docstring for the rules)."""
    world = world or World.from_scenario(scenario)
    samples = halton_samples(scenario)
    samples = samples[world.points_free(samples)]
    special = np.vstack([scenario.starts, scenario.goals])
    # Starts and goals become nodes of their own; drop a sample that coincides with one.
    if len(samples):
        d, _ = cKDTree(special).query(samples)
        samples = samples[d > 1e-9]
    positions = np.vstack([samples, special])
    n_robots = len(scenario.robots)
    base = len(samples)
    start_nodes = tuple(range(base, base + n_robots))
    goal_nodes = tuple(range(base + n_robots, base + 2 * n_robots))

    s = scenario.roadmap
    k = min(s.neighbors + 1, len(positions))
    dist, idx = cKDTree(positions).query(positions, k=k, distance_upper_bound=s.max_edge)
    dist = dist.reshape(len(positions), k)[:, 1:]
    idx = idx.reshape(len(positions), k)[:, 1:]
    src = np.repeat(np.arange(len(positions)), k - 1)
    dst = idx.ravel()
    keep = np.isfinite(dist.ravel()) & (dst < len(positions))
    # Undirected: "to up to k nearest" from either side makes an edge.
    pairs = np.unique(np.sort(np.stack([src[keep], dst[keep]], axis=1), axis=1), axis=0)
    free = world.segments_free(positions[pairs[:, 0]], positions[pairs[:, 1]])
    pairs = pairs[free]
    step = roadmap_step(scenario)
    if step is not None:  # speed limits: no edge longer than one timestep's move
        positions, pairs = subdivide_edges(positions, pairs, step)
    lengths = np.linalg.norm(positions[pairs[:, 0]] - positions[pairs[:, 1]], axis=1)

    graph = nx.Graph()
    graph.add_nodes_from(range(len(positions)))
    graph.add_weighted_edges_from(
        ((int(u), int(v), float(w)) for (u, v), w in zip(pairs, lengths, strict=True)),
        weight="length",
    )
    nbrs: list[list[int]] = [[] for _ in range(len(positions))]
    for u, v in pairs:
        nbrs[u].append(int(v))
        nbrs[v].append(int(u))
    return Roadmap(
        graph=graph,
        positions=positions,
        start_nodes=start_nodes,
        goal_nodes=goal_nodes,
        neighbors=tuple(np.array(sorted(x), dtype=np.int64) for x in nbrs),
    )
