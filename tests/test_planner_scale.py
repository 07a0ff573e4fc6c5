"""The planner's fast paths for large teams, each against an independent computation.

The LC checker's pair-list geometry against plain distances and the GTSAM FIM (neighbor sets
decided at the sensing radius exactly as the FIM decides them), its Cholesky inverse against
numpy's, the sweep's cost-limit passes against a sweep without any limit, and the
automatic anchor release against a hand computation from the roadmap's edges.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lcgp_gtsam.estimation.fim import fim_gtsam
from lcgp_gtsam.estimation.lc import IncrementalLCChecker
from lcgp_gtsam.model.constraints import LocalizabilityConstraint
from lcgp_gtsam.model.noise import RangeNoise
from lcgp_gtsam.model.roadmap import build_roadmap
from lcgp_gtsam.model.scenario import Scenario, load_scenario
from lcgp_gtsam.planning import plan
from lcgp_gtsam.planning.network import PlannedNetwork
from lcgp_gtsam.planning.roadmap_search import sweep
from lcgp_gtsam.planning.roadmap_search.occupancy import NetworkOccupancy
from lcgp_gtsam.planning.roadmap_search.planner import resolve_anchor_release
from lcgp_gtsam.planning.roadmap_search.sipp import NoPath
from lcgp_gtsam.planning.roadmap_search.validity import ValidSets
from lcgp_gtsam.planning.trajectory_check import check_trajectories


# ----------------------------------------------------------------------------- LC checker
def test_neighbor_sets_at_the_radius_match_the_gtsam_fim():
    """Candidates exactly at the sensing radius (not measured) and one ulp inside it
    (measured): the pair list must agree with the ranges GTSAM's FIM contains."""
    radius = 8.0
    planned = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0], [20.0, 20.0]])
    anchors = np.array([True, True, True, False])
    inside = np.nextafter(radius, 0.0)
    cands = np.array(
        [[radius, 0.0], [inside, 0.0], [0.0, radius], [0.0, inside], [20.0, 20.0 - radius]]
    )
    noise = RangeNoise()
    checker = IncrementalLCChecker(
        planned, anchors, radius, noise, LocalizabilityConstraint(e_bound=0.1)
    )
    got = checker.neighbor_counts(cands)
    for k, x in enumerate(cands):
        pos = np.vstack([planned, x])
        f = fim_gtsam(pos, np.r_[anchors, False], radius, noise)
        # the candidate's diagonal block sums one w u u^T per range it takes part in
        expected = sum(
            1 for p in planned if np.sqrt(((x - p) ** 2).sum()) < radius
        )  # the same strict test
        assert got[k] == expected
        # and GTSAM agrees: the candidate's own block is zero exactly when nothing is in range
        assert (np.abs(f[-2:, -2:]).max() > 0) == (expected > 0)
    assert list(got) == [1, 2, 1, 2, 0]


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), factor=st.floats(0.3, 0.999))
def test_sparse_large_network_check_equals_gtsam(seed, factor):
    """A 40-robot network spread over 35 m with a 7 m radius (each candidate measures a few
    robots of it), beta below lambda_min(F_old) so the Schur route decides: the E check equals
    lambda_min of the GTSAM FIM with the candidate added, screened or not."""
    rng = np.random.default_rng(seed)
    gx, gy = np.meshgrid(np.arange(8) * 5.0, np.arange(5) * 3.0)
    planned = np.stack([gx.ravel(), gy.ravel()], 1) + rng.uniform(-0.5, 0.5, (40, 2))
    anchors = np.zeros(40, bool)
    anchors[[0, 1, 5, 19, 22, 34, 38, 39]] = True
    radius, noise = 7.0, RangeNoise("gaussian", 0.3)
    cands = rng.uniform([-3, -3], [38, 15], (40, 2))
    dist = np.linalg.norm(cands[:, None] - planned[None], axis=2)
    cands = cands[np.all((np.abs(dist - radius) > 1e-6) & (dist > 0.05), axis=1)]
    lam_old = np.linalg.eigvalsh(fim_gtsam(planned, anchors, radius, noise))[0]
    lam = np.array(
        [
            np.linalg.eigvalsh(
                fim_gtsam(np.vstack([planned, x]), np.r_[anchors, False], radius, noise)
            )[0]
            for x in cands
        ]
    )
    beta = factor * lam_old
    con = LocalizabilityConstraint(e_bound=beta)
    checker = IncrementalLCChecker(planned, anchors, radius, noise, con)
    assert not checker.e_fallback
    got = checker.check(cands)
    near = np.abs(lam - beta) <= 1e-9 * max(1.0, abs(beta))
    np.testing.assert_array_equal(got[~near], (lam >= beta)[~near])
    unscreened = IncrementalLCChecker(planned, anchors, radius, noise, con, screen=False)
    np.testing.assert_array_equal(unscreened.check(cands), got)
    counts = (dist[np.all((np.abs(dist - radius) > 1e-6) & (dist > 0.05), axis=1)] < radius).sum(1)
    np.testing.assert_array_equal(checker.neighbor_counts(cands), counts)


def test_cholesky_inverse_matches_numpy_and_rejects_indefinite():
    rng = np.random.default_rng(4)
    for m in (1, 2, 7, 40):
        a = rng.normal(size=(m, m))
        spd = a @ a.T + 0.5 * np.eye(m)
        inv = IncrementalLCChecker._spd_inverse(spd)
        assert inv is not None
        np.testing.assert_array_equal(inv, inv.T)
        np.testing.assert_allclose(inv @ spd, np.eye(m), atol=1e-9 * np.abs(spd).max())
        np.testing.assert_allclose(inv, np.linalg.inv(spd), rtol=1e-9, atol=1e-12)
        assert (
            IncrementalLCChecker._spd_inverse(spd - 2 * np.linalg.eigvalsh(spd)[-1] * np.eye(m))
            is None
        )


# ----------------------------------------------------------------------------- the sweep
def _random_instance(seed: int):
    """A jittered grid roadmap, one planned robot walking across it, validity from a random
    table plus the vertex separation (as in the brute-force tests of test_planner.py)."""
    rng = np.random.default_rng(seed)
    side = 5
    pos = np.array([[x, y] for y in range(side) for x in range(side)], float) * 2.0
    pos += rng.uniform(-0.3, 0.3, pos.shape)
    nbrs = []
    for v in range(len(pos)):
        d = np.linalg.norm(pos - pos[v], axis=1)
        nbrs.append(np.flatnonzero((d > 0) & (d < 3.1)))
    walk = [int(rng.integers(len(pos)))]
    for _ in range(8):
        walk.append(int(rng.choice([walk[-1], *nbrs[walk[-1]]])))
    net = PlannedNetwork(2)
    net.add(99, True, pos[walk])
    return rng, pos, tuple(nbrs), net


class _TableValid:
    """Validity from a fixed (t, node) table (rows after the end repeat the last one)."""

    def __init__(self, table: np.ndarray) -> None:
        self.table = table

    def valid(self, nodes, t, prefetch=None):
        return self.table[min(t, len(self.table) - 1)][nodes]


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_cost_limit_ladder_returns_the_unlimited_sweeps_path(seed):
    """The passes with cost limits (COST_LIMIT_GROWTH times the roadmap distance, then none)
    must return exactly the path of one sweep without any limit, on instances with detours."""
    import scipy.sparse.csgraph as csg
    from scipy.sparse import csr_matrix

    rng, pos, nbrs, net = _random_instance(seed)
    occ = NetworkOccupancy(pos, nbrs, min_separation=0.4, sensing_radius=3.0).sync(net)
    table = rng.random((net.end + 1, len(pos))) < 0.8
    table &= ~occ.too_close
    start, goal = 0, len(pos) - 1
    table[:, goal] = True
    table[0, start] = True
    rows = np.repeat(np.arange(len(pos)), [len(n) for n in nbrs])
    cols = np.concatenate(nbrs)
    w = np.linalg.norm(pos[rows] - pos[cols], axis=1)
    graph = csr_matrix((w, (rows, cols)), shape=(len(pos), len(pos)))
    h = csg.dijkstra(graph, indices=goal)
    valid = _TableValid(table)

    def run():
        try:
            return sweep.sweep_path(pos, start, goal, h, valid, net, occ)[0]
        except NoPath:
            return None

    saved = sweep.COST_LIMIT_GROWTH
    paths = {}
    try:
        # the shipped limits, tight ones (most passes fail or end above their limit), none
        for growth in (saved, (1.0, 1.01, 1.05), ()):
            sweep.COST_LIMIT_GROWTH = growth
            paths[growth] = run()
    finally:
        sweep.COST_LIMIT_GROWTH = saved
    assert paths[saved] == paths[()]
    assert paths[(1.0, 1.01, 1.05)] == paths[()]


@pytest.mark.filterwarnings("ignore:robots. only 1 anchor")
def test_valid_sets_memo_is_shared_by_the_passes():
    """A robot whose optimal path needs more than the first limit: the later passes ask only
    about states the earlier ones did not, so each (node, t) is evaluated once."""
    scn = Scenario.from_dict(
        {
            "name": "detour",
            "bounds": {"x": [0, 20], "y": [0, 12]},
            "obstacles": [{"polygon": {"points": [[9, 0], [11, 0], [11, 9], [9, 9]]}}],
            "robots": [
                {"name": "a0", "start": [2, 10], "goal": [18, 10], "anchor": True},
                {"name": "n0", "start": [2, 2], "goal": [18, 2]},
            ],
            "sensing_radius": 30.0,
            "constraints": {"e_bound": None},
            "roadmap": {"samples": 250, "max_edge": 2.5, "neighbors": 8},
        }
    )
    rm = build_roadmap(scn)
    net = PlannedNetwork(2)
    net.add(0, True, np.repeat(scn.starts[:1], 5, axis=0))
    occ = NetworkOccupancy(rm.positions, rm.neighbors, min_separation=0.4, sensing_radius=30.0)
    counted: dict[tuple[int, int], int] = {}

    class Counting(ValidSets):
        def _evaluate(self, nodes, t):
            for v in nodes:
                counted[int(v), t] = counted.get((int(v), t), 0) + 1
            return super()._evaluate(nodes, t)

    valid = Counting(
        rm.positions,
        net,
        min_separation=0.4,
        constraint=None,
        sensing_radius=30.0,
        noise=scn.noise,
        require_connected=False,
        occupancy=occ,
    )
    h = rm.distances_to(rm.goal_nodes[1])
    path, _ = sweep.sweep_path(
        rm.positions, rm.start_nodes[1], rm.goal_nodes[1], h, valid, net, occ
    )
    length = float(np.linalg.norm(np.diff(rm.positions[path], axis=0), axis=1).sum())
    assert length == pytest.approx(h[rm.start_nodes[1]], rel=1e-9)  # optimal
    assert max(counted.values()) == 1


# ----------------------------------------------------------------------------- anchor release
def test_auto_anchor_release_is_one_sensing_radius_of_travel():
    scn = load_scenario("case3")
    rm = build_roadmap(scn)
    lengths = [float(np.linalg.norm(rm.positions[u] - rm.positions[v])) for u, v in rm.graph.edges]
    expected = math.ceil(scn.sensing_radius / (sum(lengths) / len(lengths)))
    assert resolve_anchor_release(scn, rm, "auto") == expected
    assert resolve_anchor_release(scn, rm, 4) == 4


@pytest.mark.slow
def test_scale_20_plans_with_defaults_in_one_ordering_and_checks_clean():
    scn = load_scenario("scale-20robots")
    res = plan(scn, "lcgp")
    assert res.success and res.orderings_tried == 1
    rep = check_trajectories(scn, res.trajectories, "roadmap")
    assert rep.lc_violating_timesteps == 0 and rep.geometry_ok
    held = res.info["anchor_release_timesteps"]
    for i in np.flatnonzero(scn.anchors):  # every anchor waits at its start until released
        assert np.all(res.trajectories[i, : held + 1] == scn.starts[i])
