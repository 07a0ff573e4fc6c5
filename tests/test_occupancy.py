"""The occupancy tables against brute force, and the two searches that use them."""

from __future__ import annotations

import itertools

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lcgp_gtsam.planning.motion import closest_approach, motions_clear
from lcgp_gtsam.planning.network import PlannedNetwork
from lcgp_gtsam.planning.roadmap_search.occupancy import NetworkOccupancy
from lcgp_gtsam.planning.roadmap_search.sipp import NoPath, search_path

MIN_SEP, RADIUS, STEP = 0.4, 3.0, 1.5


def random_network(rng: np.random.Generator, nodes: np.ndarray, robots: int) -> PlannedNetwork:
    """Robots walking random 0-1.5 m steps (some waiting, some ending early) near the nodes."""
    net = PlannedNetwork(2)
    for k in range(robots):
        length = int(rng.integers(0, 12))
        start = nodes[rng.integers(len(nodes))] + rng.normal(0, 0.3, 2)
        steps = rng.normal(0, 0.8, (length, 2)) * (rng.random((length, 1)) < 0.8)
        net.add(100 + k, bool(rng.random() < 0.3), np.vstack([start, start + np.cumsum(steps, 0)]))
    return net


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000))
def test_tables_match_brute_force(seed):
    rng = np.random.default_rng(seed)
    nodes = rng.uniform(0, 8, (120, 2))
    net = random_network(rng, nodes, int(rng.integers(1, 6)))
    # a random roadmap: each node joined to some of the nodes within STEP
    close = np.linalg.norm(nodes[:, None] - nodes[None], axis=2) < STEP
    np.fill_diagonal(close, False)
    close &= rng.random(close.shape) < 0.7
    close |= close.T
    nbrs = tuple(np.flatnonzero(row) for row in close)
    occ = NetworkOccupancy(nodes, nbrs, min_separation=MIN_SEP, sensing_radius=RADIUS)
    # robots join one at a time (the network's end grows), as in prioritized planning
    grown = PlannedNetwork(2)
    for k, robot in enumerate(net.robots):
        grown.add(robot, net.anchors[k], net.trajectory(robot))
        occ.sync(grown)
    assert occ.end == net.end
    for t in range(net.end + 3):
        others = net.at(t)
        d = np.linalg.norm(nodes[:, None] - others[None], axis=2)
        row = occ.row(t)
        np.testing.assert_array_equal(occ.too_close[row], (d < MIN_SEP).any(axis=1))
        np.testing.assert_array_equal(occ.in_range[row], (d < RADIUS).sum(axis=1))
        o0, o1 = net.at(t), net.at(t + 1)
        passing = closest_approach(nodes[:, None], nodes[:, None], o0[None], o1[None])
        expected = (passing < MIN_SEP).any(axis=1)
        got = occ.wait_blocked[row] | occ.too_close[row] | occ.too_close[occ.row(t + 1)]
        np.testing.assert_array_equal(got, expected)
        # every move along a directed edge: blocked exactly when it is not clear
        for v in range(len(nodes)):
            eids = occ.edge_offset[v] + np.arange(len(nbrs[v]))
            np.testing.assert_array_equal(occ.edge_from[eids], v)
            np.testing.assert_array_equal(occ.edge_to[eids], nbrs[v])
            if len(nbrs[v]):
                clear = motions_clear(nodes[v], nodes[nbrs[v]], o0, o1, MIN_SEP)
                np.testing.assert_array_equal(occ.move_blocked[row, eids], ~clear)


def grid(n: int, rng: np.random.Generator):
    pos = np.array([[x, y] for y in range(n) for x in range(n)], dtype=float) * 1.0
    edges = [
        (u, v)
        for u, v in itertools.combinations(range(n * n), 2)
        if np.linalg.norm(pos[u] - pos[v]) < 1.5 and rng.random() < 0.85
    ]
    nbrs = tuple(
        np.array(
            sorted({b for a, b in edges if a == v} | {a for a, b in edges if b == v}), dtype=np.intp
        )
        for v in range(n * n)
    )
    g = nx.Graph()
    g.add_nodes_from(range(n * n))
    g.add_weighted_edges_from((u, v, float(np.linalg.norm(pos[u] - pos[v]))) for u, v in edges)
    return pos, nbrs, g


def to_goal(g: nx.Graph, goal: int) -> tuple[np.ndarray, np.ndarray]:
    """Exact roadmap distance and fewest hops to ``goal`` from every node (networkx)."""
    lengths = nx.single_source_dijkstra_path_length(g, goal)
    hop_len = nx.single_source_shortest_path_length(g, goal)
    nodes = range(g.number_of_nodes())
    return (
        np.array([lengths.get(v, np.inf) for v in nodes]),
        np.array([hop_len.get(v, 10**6) for v in nodes]),
    )


class TableValid:
    def __init__(self, table: np.ndarray) -> None:
        self.table = table

    def valid(self, nodes, t, prefetch=None):
        return self.table[min(t, len(self.table) - 1)][nodes]


def test_valid_sets_with_tables_and_reachable_batches_equal_plain_and_gtsam(case_files):
    """ValidSets answers do not depend on the tables or on the reachable-set batches, and agree
    with the definition: separation, a planned robot in range, lambda_min of the GTSAM FIM."""
    from lcgp_gtsam.estimation.fim import fim_gtsam
    from lcgp_gtsam.model.roadmap import build_roadmap
    from lcgp_gtsam.model.scenario import load_scenario
    from lcgp_gtsam.planning import plan
    from lcgp_gtsam.planning.roadmap_search.validity import ValidSets

    scn = load_scenario(case_files[3])
    res = plan(scn, "lcgp", order="auto", anchor_release="auto")
    order = [scn.robot_names.index(name) for name in res.attempts[-1].order]
    rm = build_roadmap(scn)
    net = PlannedNetwork(2)
    for i in order[:5]:
        net.add(i, scn.robots[i].anchor, res.trajectories[i])
    robot = order[5]
    min_sep = 2 * scn.robot_radius
    common = dict(
        min_separation=min_sep,
        constraint=scn.constraints,
        sensing_radius=scn.sensing_radius,
        noise=scn.noise,
        require_connected=True,
    )
    occ = NetworkOccupancy(
        rm.positions, rm.neighbors, min_separation=min_sep, sensing_radius=scn.sensing_radius
    )
    fast = ValidSets(
        rm.positions,
        net,
        occupancy=occ,
        start=rm.start_nodes[robot],
        adjacency=rm.adjacency,
        **common,
    )
    plain = ValidSets(rm.positions, net, **common)
    nodes = np.arange(rm.num_nodes)
    rng = np.random.default_rng(0)
    for t in range(0, net.end + 2, 7):
        got = fast.valid(nodes, t)
        np.testing.assert_array_equal(got, plain.valid(nodes, t))
        others = net.at(t)
        for v in rng.choice(rm.num_nodes, 12, replace=False):
            d = np.linalg.norm(others - rm.positions[v], axis=1)
            expected = bool((d >= min_sep).all() and (d < scn.sensing_radius).any())
            if expected:
                pos = np.vstack([others, rm.positions[v]])
                anchors = np.append(net.anchor_mask, False)
                f = fim_gtsam(pos, anchors, scn.sensing_radius, scn.noise)
                expected = np.linalg.eigvalsh(f)[0] >= scn.constraints.e_bound
            assert got[v] == expected, (t, v)


def test_reachable_batches_are_forward_reachability_and_cover_every_search_question(case_files):
    """R_k (the batches of ValidSets) is forward reachability through the valid sets, computed
    independently here from plain validity; and the search never asks outside of it."""
    from lcgp_gtsam.model.roadmap import build_roadmap
    from lcgp_gtsam.model.scenario import load_scenario
    from lcgp_gtsam.planning.prioritized import resolve_order
    from lcgp_gtsam.planning.roadmap_search.planner import resolve_anchor_release
    from lcgp_gtsam.planning.roadmap_search.validity import ValidSets

    scn = load_scenario(case_files[4])
    rm = build_roadmap(scn)
    min_sep = 2 * scn.robot_radius
    common = dict(
        min_separation=min_sep,
        constraint=scn.constraints,
        sensing_radius=scn.sensing_radius,
        noise=scn.noise,
        require_connected=True,
    )
    occ = NetworkOccupancy(
        rm.positions, rm.neighbors, min_separation=min_sep, sensing_radius=scn.sensing_radius
    )
    net = PlannedNetwork(2)
    release = resolve_anchor_release(scn, rm, "auto")
    checked = 0
    for i in resolve_order(scn, "auto"):
        robot = scn.robots[i]
        goal = rm.goal_nodes[i]
        if robot.anchor:
            valid = ValidSets(
                rm.positions,
                net,
                min_separation=min_sep,
                constraint=None,
                sensing_radius=scn.sensing_radius,
                noise=scn.noise,
                require_connected=False,
                occupancy=occ,
            )
        else:
            valid = ValidSets(
                rm.positions,
                net,
                occupancy=occ,
                start=rm.start_nodes[i],
                adjacency=rm.adjacency,
                **common,
            )
        try:
            path, _ = search_path(
                rm.positions,
                rm.neighbors,
                rm.start_nodes[i],
                goal,
                rm.distances_to(goal),
                rm.hops_to(goal),
                valid,
                net,
                occ,
                release=release if robot.anchor else 0,
            )
        except NoPath as exc:
            raise AssertionError(exc.reason) from None
        if not robot.anchor and net.end > 1:
            assert valid.outside_front == 0
            plain = ValidSets(rm.positions, net, **common)
            every = np.arange(rm.num_nodes)
            reach = np.zeros(rm.num_nodes, dtype=bool)
            reach[rm.start_nodes[i]] = True
            for j in range(min(valid._front_k, net.end - 1) + 1):
                if j:
                    grown = reach.copy()
                    for v in np.flatnonzero(reach):
                        grown[rm.neighbors[v]] = True
                    reach = grown
                reach &= plain.valid(every, j)
                # every node of R_j was evaluated, and found valid, in the batch of timestep j
                assert (valid._memo[j][reach] == 1).all()
                if j == valid._front_k:
                    np.testing.assert_array_equal(valid._front, reach)
            checked += 1
        net.add(i, robot.anchor, rm.positions[np.asarray(path)])
    assert checked >= 3


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from(["distance", "time"]), st.integers(0, 3))
def test_sweep_and_label_setting_search_agree_on_cost(seed, objective, release):
    """Two independent exact searches (the vectorized time sweep and SIPP) on larger random
    instances: the same optimal (distance, arrival), or both fail."""
    from lcgp_gtsam.planning.roadmap_search.sweep import sweep_path

    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 8))
    pos, nbrs, g = grid(n, rng)
    net = random_network(rng, pos, int(rng.integers(1, 6)))
    goal = n * n - 1
    h, hops = to_goal(g, goal)
    occ = NetworkOccupancy(pos, nbrs, min_separation=MIN_SEP, sensing_radius=RADIUS).sync(net)
    table = (rng.random((net.end + 1, n * n)) < 0.85) & ~occ.too_close
    outcomes = []
    for method in ("sipp", "sweep"):
        try:
            if method == "sweep":
                from_0 = nx.single_source_dijkstra_path_length(g, 0)
                d_start = np.array([from_0.get(v, np.inf) for v in range(n * n)])
                path, _ = sweep_path(
                    pos,
                    0,
                    goal,
                    h,
                    TableValid(table),
                    net,
                    occ,
                    objective=objective,
                    release=release,
                    from_start=d_start,
                )
            else:
                path, _ = search_path(
                    pos,
                    nbrs,
                    0,
                    goal,
                    h,
                    hops,
                    TableValid(table),
                    net,
                    occ,
                    objective=objective,
                    release=release,
                )
        except NoPath:
            outcomes.append(None)
            continue
        assert path[0] == 0 and path[-1] == goal
        assert all(p == 0 for p in path[: release + 1])
        steps = np.linalg.norm(np.diff(pos[path], axis=0), axis=1)
        outcomes.append((round(float(steps.sum()), 9), len(path) - 1))
    assert outcomes[0] == outcomes[1]


@pytest.mark.parametrize("scale", [1.0, 1e5])
def test_sweep_static_ties_go_to_fewer_hops_at_any_scale(scale):
    """Two static routes of exactly equal length, 2 and 3 hops, at coordinates up to 2e5 m
    (where a per-hop weight of 1e-12 m is below float resolution): both searches arrive after
    2 steps."""
    from lcgp_gtsam.planning.roadmap_search.sweep import sweep_path

    x = np.array([0.0, 0.25, 0.5, 1.5, 2.0]) * scale  # goal, x1, a, b, start on a line
    pos = np.column_stack([x, np.zeros(5)])
    goal, x1, a, b, v = range(5)
    pairs = [(v, a), (a, x1), (x1, goal), (v, b), (b, goal)]
    nbrs = tuple(
        np.array(
            sorted({q for p, q in pairs if p == i} | {p for p, q in pairs if q == i}), dtype=np.intp
        )
        for i in range(5)
    )
    h = np.abs(x - x[goal])
    hops = np.array([0, 1, 2, 1, 2])
    net = PlannedNetwork(2)  # nobody planned: all of it is the static continuation
    occ = NetworkOccupancy(pos, nbrs, min_separation=0.4, sensing_radius=3.0).sync(net)
    table = np.ones((1, 5), dtype=bool)
    sipp, _ = search_path(pos, nbrs, v, goal, h, hops, TableValid(table), net, occ)
    sweep, _ = sweep_path(pos, v, goal, h, TableValid(table), net, occ)
    assert sipp == sweep == [v, b, goal]


def test_sweep_static_tie_tolerance_does_not_add_up_along_a_path():
    """A 3-hop zigzag whose edges are each within 1e-9 m of tight, 1.9e-9 m longer in all than
    the straight 4-hop route of exactly 4 m: the shortest route wins, as in
    SIPP, since the zigzag is not a tie as a whole."""
    from lcgp_gtsam.planning.roadmap_search.sweep import sweep_path

    y1 = np.sqrt(0.85e-9)
    pos = np.array([[0, 0], [1, 0], [2, 0], [3, 0], [4, 0], [8 / 3, y1], [4 / 3, -y1]], float)
    goal, a1, a2, a3, v0, v1, v2 = range(7)
    pairs = [(v0, a3), (a3, a2), (a2, a1), (a1, goal), (v0, v1), (v1, v2), (v2, goal), (v1, a2)]
    nbrs = tuple(
        np.array(
            sorted({q for p, q in pairs if p == i} | {p for p, q in pairs if q == i}), dtype=np.intp
        )
        for i in range(7)
    )
    g = nx.Graph()
    g.add_weighted_edges_from((p, q, float(np.linalg.norm(pos[p] - pos[q]))) for p, q in pairs)
    lengths = nx.single_source_dijkstra_path_length(g, goal)
    h = np.array([lengths[v] for v in range(7)])
    hops = np.array([nx.shortest_path_length(g, v, goal) for v in range(7)])
    net = PlannedNetwork(2)
    occ = NetworkOccupancy(pos, nbrs, min_separation=1e-6, sensing_radius=3.0).sync(net)
    table = np.ones((1, 7), dtype=bool)
    sipp, _ = search_path(pos, nbrs, v0, goal, h, hops, TableValid(table), net, occ)
    sweep, _ = sweep_path(pos, v0, goal, h, TableValid(table), net, occ)
    assert sipp == sweep == [v0, a3, a2, a1, goal]
