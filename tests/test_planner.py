"""LCGP and prioritized A*: hand-made cases with known answers, brute force, and the checker."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.fim import fim_gtsam
from lcgp_gtsam.model.scenario import Scenario, load_scenario
from lcgp_gtsam.planning import plan
from lcgp_gtsam.planning.network import PlannedNetwork
from lcgp_gtsam.planning.roadmap_search.occupancy import NetworkOccupancy
from lcgp_gtsam.planning.roadmap_search.sipp import NoPath, search_path
from lcgp_gtsam.planning.roadmap_search.sweep import sweep_path
from lcgp_gtsam.planning.trajectory_check import check_trajectories


def lam_min(scn: Scenario, positions: np.ndarray) -> float:
    return float(
        np.linalg.eigvalsh(fim_gtsam(positions, scn.anchors, scn.sensing_radius, scn.noise))[0]
    )


def corridor(**kw) -> Scenario:
    """A 30 x 10 box: anchors cross it as a triangle; one non-anchor goes the same way."""
    data = {
        "name": "corridor",
        "bounds": {"x": [0, 30], "y": [0, 10]},
        "robots": [
            {"name": "a0", "start": [2, 2], "goal": [26, 2], "anchor": True},
            {"name": "a1", "start": [2, 6], "goal": [26, 6], "anchor": True},
            {"name": "a2", "start": [5, 4], "goal": [29, 4], "anchor": True},
            {"name": "n0", "start": [1, 4], "goal": [28, 8]},
        ],
        "sensing_radius": 6.0,
        "constraints": {"e_optimality": 2.0},
        "roadmap": {"samples": 300, "max_edge": 2.5, "neighbors": 8},
    }
    data.update(kw)
    return Scenario.from_dict(data)


def occupancy_for(positions, neighbors, network, min_separation, sensing_radius=3.0):
    """The occupancy tables of ``network`` on a roadmap, as the planners build them."""
    occ = NetworkOccupancy(
        positions, neighbors, min_separation=min_separation, sensing_radius=sensing_radius
    )
    return occ.sync(network)


def test_lcgp_keeps_lc_at_every_timestep_and_astar_does_not_need_to():
    scn = corridor()
    res = plan(scn, "lcgp")
    assert res.success, res.reason
    rep = check_trajectories(scn, res.trajectories, "roadmap")
    assert rep.ok, rep.text()
    for t in range(res.num_timesteps):
        assert lam_min(scn, res.trajectories[:, t]) >= 2.0 - 1e-9
    ref = plan(scn, "astar")
    assert ref.success
    assert check_trajectories(scn, ref.trajectories, "roadmap").geometry_ok


def test_robot_must_wait_for_the_network_to_move():
    """The anchors hold still for 8 timesteps, then move right as a triangle. The non-anchor
    cannot leave their range, so it waits (waits cost no distance) and arrives no earlier
    than the network lets it; at every timestep its LC holds (checked with GTSAM)."""
    from lcgp_gtsam.model.roadmap import build_roadmap
    from lcgp_gtsam.planning.roadmap_search.validity import ValidSets

    scn = corridor(sensing_radius=8.0, constraints={"e_optimality": 3.0})
    rm = build_roadmap(scn)
    hold, speed, steps = 8, 1.5, 14
    net = PlannedNetwork(2)
    for k in range(3):
        start = scn.starts[k]
        xs = [start[0]] * hold + [start[0] + speed * j for j in range(1, steps + 1)]
        net.add(k, True, np.column_stack([xs, np.full(len(xs), start[1])]))
    occ = occupancy_for(rm.positions, rm.neighbors, net, 0.4, sensing_radius=8.0)
    valid = ValidSets(
        rm.positions,
        net,
        min_separation=0.4,
        constraint=scn.constraints,
        sensing_radius=8.0,
        noise=scn.noise,
        require_connected=True,
        occupancy=occ,
    )
    start, goal = rm.start_nodes[3], rm.goal_nodes[3]
    goal_pos = np.array([net.at(net.end)[:, 0].mean() + 1.0, 4.0])
    goal = int(np.argmin(np.linalg.norm(rm.positions - goal_pos, axis=1)))
    path, _ = search_path(
        rm.positions,
        rm.neighbors,
        start,
        goal,
        rm.distances_to(goal),
        rm.hops_to(goal),
        valid,
        net,
        occ,
    )
    hops = int(rm.hops_to(goal)[start])
    traj = rm.positions[path]
    assert len(path) - 1 > hops  # later than its unconstrained fewest-hop path
    assert np.any(np.all(traj[1 : hold + 1] == traj[:hold], axis=1)), "it should wait"
    for t, p in enumerate(traj):
        network = np.vstack([net.at(t), p[None]])
        assert lam_min(scn, network) >= 3.0 - 1e-9
    # and it could not have gone ahead at t = 1 beyond the anchors' range
    assert np.max(traj[: hold + 1, 0]) < scn.starts[:3, 0].max() + 8.0


def test_detour_when_the_shortest_path_breaks_the_lc():
    """In the corridor the non-anchor's unconstrained plan leaves the anchors' triangle and
    breaks the LC; LCGP finds a different, longer path that keeps it at every timestep (with the
    paper's free anchors, so that the anchors' plans are the same as A*'s)."""
    scn = corridor()
    free = plan(scn, "astar")
    res = plan(scn, "lcgp", anchor_release=0)
    assert res.success, res.reason
    lam_free = [lam_min(scn, free.trajectories[:, t]) for t in range(free.num_timesteps)]
    assert min(lam_free) < 2.0
    for t in range(res.num_timesteps):
        assert lam_min(scn, res.trajectories[:, t]) >= 2.0 - 1e-9
    n0 = scn.robot_index("n0")
    # anchors are planned identically (no LC on them): only the non-anchor changed
    np.testing.assert_array_equal(
        res.trajectories[:3, : free.num_timesteps], free.trajectories[:3, : res.num_timesteps]
    )
    assert res.path_lengths()[n0] > free.path_lengths()[n0] + 1e-6


def test_impossible_case_fails_with_robot_and_reason():
    """The non-anchor's goal is out of every anchor's range: no valid path can exist."""
    scn = corridor(
        robots=[
            {"name": "a0", "start": [2, 2], "goal": [2, 2], "anchor": True},
            {"name": "a1", "start": [2, 6], "goal": [2, 6], "anchor": True},
            {"name": "a2", "start": [5, 4], "goal": [5, 4], "anchor": True},
            {"name": "n0", "start": [4, 7], "goal": [28, 8]},
        ]
    )
    res = plan(scn, "lcgp", max_orderings=3)
    assert not res.success
    # proven infeasible before any ordering: the goal configuration violates the LC
    assert res.attempts == []
    assert "n0" in res.reason and "goal configuration" in res.reason
    assert res.info["infeasible"]


def test_paper_rules_case5_reorders_into_a_plan(case_files):
    """Under the paper's rules case 5 fails in file order (r3 starts unlocalizable) and must be
    rescued by reordering: the order is steered by what cut the failing robot's valid sets most,
    not only by whether the LC cut its path (which it nearly always does)."""
    res = plan(load_scenario(case_files[5]), "lcgp", rules="paper")
    assert res.success
    assert 1 < len(res.attempts) <= 4
    assert res.attempts[0].failed_robot == "r3" and res.attempts[0].cause == "localizability"


def test_anchors_never_change_with_reordering(case_files):
    """Under the paper's rules (file order, free anchors) case 4 needs reordering."""
    scn = load_scenario(case_files[4])
    res = plan(scn, "lcgp", rules="paper", max_orderings=4)
    assert len(res.attempts) > 1
    for a in res.attempts:
        assert a.order[:3] == ["r0", "r1", "r2"]
        assert sorted(a.order) == sorted(scn.robot_names)
    assert len({tuple(a.order) for a in res.attempts}) == len(res.attempts)


# -- search against brute force on tiny roadmaps -----------------------------------------------


class TableValid:
    """A validity oracle from a fixed table: valid[t][node] for t <= end, then static."""

    def __init__(self, table: np.ndarray) -> None:
        self.table = table

    def valid(self, nodes: np.ndarray, t: int, prefetch: np.ndarray | None = None) -> np.ndarray:
        return self.table[min(t, len(self.table) - 1)][nodes]


def brute_force(
    positions,
    nbrs,
    start,
    goal,
    table,
    other: np.ndarray,
    min_sep,
    horizon,
    release=0,
    time_first=False,
):
    """Exhaustive DFS over node sequences up to ``horizon``: best (distance, time), or best
    (time, distance) with ``time_first``; no move before ``release``.

    A branch is cut only when it is dominated: the same (node, t) was already reached at no
    greater cost (the future from a state does not depend on how it was reached).
    """
    end = len(table) - 1
    best = None
    seen: dict[tuple[int, int], float] = {}

    def at(t):
        return other[min(t, len(other) - 1)]

    def clear(p0, p1, t):
        a0, a1 = at(t), at(t + 1)
        for s in np.linspace(0, 1, 41):
            if np.linalg.norm((p0 + s * (p1 - p0)) - (a0 + s * (a1 - a0))) < min_sep - 1e-9:
                return False
        return True

    def stays(t):
        return all(
            table[min(k, end)][goal] and (k >= end or clear(positions[goal], positions[goal], k))
            for k in range(t, end + 1)
        )

    def key(dist, t):
        return (t, dist) if time_first else (dist, t)

    def dfs(v, t, dist):
        nonlocal best
        if best is not None and key(dist, t) >= key(*best):
            return
        if seen.get((v, t), np.inf) <= dist:
            return
        seen[(v, t)] = dist
        if v == goal and stays(t):
            best = (dist, t)
            return
        if t == horizon:
            return
        for u in [v, *nbrs[v]] if t >= release else [v]:
            if table[min(t + 1, end)][u] and clear(positions[v], positions[u], t):
                dfs(u, t + 1, dist + float(np.linalg.norm(positions[u] - positions[v])))

    if table[0][start]:
        dfs(start, 0, 0.0)
    return best


@pytest.mark.parametrize("method", ["sipp", "sweep"])
@settings(max_examples=int(__import__("os").environ.get("BF_EXAMPLES", "120")), deadline=None)
@given(seed=st.integers(0, 10_000))
def test_search_matches_brute_force(method, seed):
    rng = np.random.default_rng(seed)
    # a 3 x 3 grid with diagonals dropped at random
    pos = np.array([[x, y] for y in range(3) for x in range(3)], dtype=float) * 2.0
    edges = set()
    for u, v in itertools.combinations(range(9), 2):
        d = np.linalg.norm(pos[u] - pos[v])
        if d < 2.1 or (d < 2.9 and rng.random() < 0.5):
            edges.add((u, v))
    nbrs = tuple(
        np.array(sorted({b for a, b in edges if a == v} | {a for a, b in edges if b == v}))
        for v in range(9)
    )
    end = 4
    table = rng.random((end + 1, 9)) < 0.75
    table[:, 0] |= rng.random() < 0.8
    # one planned robot walking a random walk on the grid for `end` steps
    walk = [int(rng.integers(9))]
    for _ in range(end):
        walk.append(int(rng.choice([walk[-1], *nbrs[walk[-1]]])))
    other = pos[walk]
    net = PlannedNetwork(2)
    net.add(99, True, other)
    start, goal = 0, 8
    import networkx as nx

    g = nx.Graph()
    g.add_nodes_from(range(9))
    g.add_weighted_edges_from((u, v, float(np.linalg.norm(pos[u] - pos[v]))) for u, v in edges)
    h = np.array([nx.dijkstra_path_length(g, v, goal) for v in range(9)])
    hops = np.array([nx.shortest_path_length(g, v, goal) for v in range(9)])
    min_sep = 0.4
    release = int(rng.choice([0, 0, 1, 2, 3]))
    objective = "time" if rng.random() < 0.3 else "distance"
    occ = NetworkOccupancy(pos, nbrs, min_separation=min_sep, sensing_radius=3.0).sync(net)
    table &= ~occ.too_close  # validity includes the vertex separation (the ValidSets contract)
    expected = brute_force(
        pos,
        nbrs,
        start,
        goal,
        table,
        other,
        min_sep,
        horizon=end + 9,
        release=release,
        time_first=objective == "time",
    )
    try:
        if method == "sweep":
            d_start = np.array(
                [
                    nx.dijkstra_path_length(g, start, v) if nx.has_path(g, start, v) else np.inf
                    for v in range(9)
                ]
            )
            path, _ = sweep_path(
                pos,
                start,
                goal,
                h,
                TableValid(table),
                net,
                occ,
                release=release,
                objective=objective,
                from_start=d_start,
            )
        else:
            path, _ = search_path(
                pos,
                nbrs,
                start,
                goal,
                h,
                hops,
                TableValid(table),
                net,
                occ,
                release=release,
                objective=objective,
            )
    except NoPath:
        assert expected is None
        return
    assert expected is not None
    dist = float(np.linalg.norm(np.diff(pos[path], axis=0), axis=1).sum())
    assert (round(dist, 9), len(path) - 1) == (round(expected[0], 9), expected[1])
    assert all(n == start for n in path[: release + 1])


# -- the checker catches corrupted trajectories -----------------------------------------------


@pytest.fixture(scope="module")
def good_plan():
    scn = corridor()
    res = plan(scn, "lcgp")
    assert res.success
    return scn, res.trajectories.copy()


def test_checker_accepts_the_plan(good_plan):
    scn, traj = good_plan
    assert check_trajectories(scn, traj, "roadmap").ok


def test_checker_catches_collision(good_plan):
    scn, traj = good_plan
    bad = traj.copy()
    bad[3, 5] = bad[2, 5] + np.array([0.1, 0.0])
    rep = check_trajectories(scn, bad, "continuous")
    assert rep.counts.get("collision", 0) >= 1
    assert any(v.kind == "collision" and set(v.robots) == {"a2", "n0"} for v in rep.violations)


def test_checker_catches_swap_between_timesteps():
    scn = corridor()
    traj = np.repeat(scn.starts[:, None, :], 3, axis=1)
    traj[:, -1] = scn.goals
    # n0 and a2 swap places in one step: never together at a timestep, but they meet midway
    traj[3, 1], traj[2, 1] = scn.starts[2], scn.starts[3]
    rep = check_trajectories(scn, traj[:, :2], "continuous")
    assert any(v.kind == "collision" and v.t == 0 for v in rep.violations)


def test_checker_catches_teleport_and_obstacle(case_files):
    scn = load_scenario(case_files[3])
    res = plan(scn, "astar")
    traj = res.trajectories.copy()
    assert check_trajectories(scn, traj, "roadmap").geometry_ok
    bad = traj.copy()
    bad[4, 10] = [35 / 3, 10.0]  # on the left divider
    rep = check_trajectories(scn, bad, "roadmap")
    assert rep.counts.get("obstacle", 0) >= 1 and rep.counts.get("teleport", 0) >= 1
    jump = traj.copy()
    jump[4, 10:] = traj[4, -1]  # jumps to the goal
    assert check_trajectories(scn, jump, "roadmap").counts.get("teleport", 0) >= 1


def test_checker_catches_lc_violation(good_plan):
    scn, traj = good_plan
    bad = traj.copy()
    bad[3, 4] = bad[0, 4] + np.array([0.0, 0.5]) * 0 + (bad[1, 4] - bad[0, 4]) * 2.0
    rep = check_trajectories(scn, bad, "continuous")
    assert rep.lc_violating_timesteps >= 1 and not rep.lc_ok[4]


# -- planner options: anchor release and the "auto" order -------------------------------------


def test_anchor_release_holds_anchors_and_plan_stays_valid():
    scn = corridor()
    res = plan(scn, "lcgp", anchor_release=3)
    assert res.success, res.reason
    assert check_trajectories(scn, res.trajectories, "roadmap").ok
    for k in range(3):  # anchors wait at their start for 3 timesteps
        np.testing.assert_array_equal(res.trajectories[k, :4], np.repeat(scn.starts[k][None], 4, 0))
    # the paper's unconstrained anchors are planned exactly as prioritized A* plans them
    free, base = plan(scn, "astar"), plan(scn, "lcgp", anchor_release=0)
    n = min(free.num_timesteps, base.num_timesteps)
    np.testing.assert_array_equal(base.trajectories[:3, :n], free.trajectories[:3, :n])


def test_release_search_is_complete_and_waits():
    """With a release time the search still finds the best path among those that respect it."""
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    nbrs = (np.array([1]), np.array([0, 2]), np.array([1]))
    table = np.ones((1, 3), dtype=bool)
    net = PlannedNetwork(2)
    h, hops = np.array([2.0, 1.0, 0.0]), np.array([2, 1, 0])

    class Valid:
        def valid(self, nodes, t, prefetch=None):
            return table[0][nodes]

    occ = occupancy_for(pos, nbrs, net, 0.1)
    path, _ = search_path(pos, nbrs, 0, 2, h, hops, Valid(), net, occ, release=4)
    assert path == [0, 0, 0, 0, 0, 1, 2]


def test_auto_order_starts_localizable(case_files):
    """Case 5 in file order is doomed at t=0 (r3's start violates the LC with only the anchors);
    the auto order avoids it, and anchors stay first and unchanged."""
    scn = load_scenario(case_files[5])
    res = plan(scn, "lcgp", order="auto", max_orderings=1)
    first = res.attempts[0]
    assert first.order[:3] == ["r0", "r1", "r2"]
    assert not (first.failed_robot == "r3" and first.failed_timestep == 0)
    with pytest.raises(InputError, match="order"):
        plan(scn, "lcgp", order="bogus")


@pytest.mark.parametrize("objective", ["distance", "time"])
def test_search_enters_the_next_run_when_a_pass_blocks_the_wait(objective):
    """Line s - v - g: a planned robot cuts past v during step 1 (waiting at v from t=1 to 2 is
    blocked though v is valid at both), g opens at t=3. The only plan waits at s and enters v at
    t=2, the start of v's second run, from the last timestep s is valid."""
    pos = np.array([[-1.0, 0.0], [0.0, 0.0], [0.0, -1.0]])
    nbrs = (np.array([1]), np.array([0, 2]), np.array([1]))
    h, hops = np.array([2.0, 1.0, 0.0]), np.array([2, 1, 0])
    net = PlannedNetwork(2)
    net.add(7, False, np.array([[0, 1], [0, 1], [1, 0], [1, 0], [1, 0]], float))
    table = np.array([[1, 1, 0], [1, 1, 0], [0, 1, 0], [0, 1, 1], [0, 1, 1]], bool)

    class Valid:
        def valid(self, nodes, t, prefetch=None):
            return table[min(t, 4)][nodes]

    occ = occupancy_for(pos, nbrs, net, 0.8)
    # the pass blocks the wait at v during step 1 without a vertex conflict at either end
    assert occ.wait_blocked[1, 1] and not occ.too_close[1, 1] and not occ.too_close[2, 1]
    path, _ = search_path(pos, nbrs, 0, 2, h, hops, Valid(), net, occ, objective=objective)
    assert path == [0, 0, 1, 2]


def test_planning_runs_on_one_blas_thread():
    """Planners run with BLAS limited to one thread (lcgp_gtsam._blas_threads: with the other
    cores busy, multithreaded OpenBLAS made planning many times slower)."""
    from threadpoolctl import threadpool_info

    from lcgp_gtsam.planning import PlannerSpec, register_planner, unregister_planner

    seen = []
    expected = plan(corridor(), "astar")

    def spy(scenario):
        seen.extend(p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas")
        return expected

    register_planner(PlannerSpec("spy", spy, "roadmap", prioritized=False))
    try:
        assert plan(corridor(), "spy") is expected
    finally:
        unregister_planner("spy")
    assert seen and all(n == 1 for n in seen)


@pytest.mark.slow
@pytest.mark.parametrize("case", [1, 2, 3, 4, 5])
def test_defaults_plan_every_paper_case_with_one_ordering(case, case_files):
    """With no options (order and anchor release "auto"), LCGP plans each of the paper's cases
    in its first ordering, and the independent checker finds no violation."""
    scn = load_scenario(case_files[case])
    res = plan(scn, "lcgp")
    assert res.success, res.reason
    assert res.orderings_tried == 1
    assert check_trajectories(scn, res.trajectories, "roadmap").ok
