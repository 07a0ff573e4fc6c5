"""World queries and the Halton roadmap, checked against independent dense sampling."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely

from lcgp_gtsam.model.roadmap import build_roadmap, halton_samples
from lcgp_gtsam.model.scenario import Scenario, load_scenario
from lcgp_gtsam.model.world import World

HERE = Path(__file__).resolve().parent


def small_world(**kw) -> Scenario:
    data = {
        "name": "tiny",
        "bounds": {"x": [0, 10], "y": [0, 10]},
        "obstacles": [
            {"circle": {"center": [5, 5], "radius": 1.0}},
            {"polygon": {"points": [[7, 1], [9, 1], [9, 3]]}},
        ],
        "robots": [
            {"name": "a0", "start": [1, 1], "goal": [9, 9], "anchor": True},
            {"name": "a1", "start": [1, 3], "goal": [9, 7], "anchor": True},
            {"name": "a2", "start": [3, 1], "goal": [7, 9], "anchor": True},
        ],
        "roadmap": {"samples": 300, "max_edge": 1.5, "neighbors": 6},
    }
    data.update(kw)
    return Scenario.from_dict(data)


def test_points_free_respects_robot_radius():
    w = World.from_scenario(small_world(robot_radius=0.3))
    pts = np.array([[5, 5], [5, 6.25], [5, 6.35], [-0.1, 5], [0, 0], [8.5, 1.5], [1, 9]])
    # inside disc; within radius+clearance (1.3); just outside; out of bounds; corner (closed
    # box); inside the triangle; free
    assert w.points_free(pts).tolist() == [False, False, True, False, True, False, True]


def test_segments_free():
    w = World.from_scenario(small_world())
    a = np.array([[0.5, 5.0], [0.5, 3.5], [0.5, 6.3], [2.0, 2.0], [5.0, 5.0]])
    b = np.array([[9.5, 5.0], [9.5, 3.5], [9.5, 6.3], [2.0, 2.0], [5.0, 5.0]])
    # through the disc; passes 1.5 below the centre (> 1.2 clearance); passes 1.3 above the
    # centre; a wait in free space; a wait inside the disc
    assert w.segments_free(a, b).tolist() == [False, True, True, True, False]


def test_three_d_world_uses_vertical_prisms():
    scn = Scenario.from_dict(
        {
            "name": "3d",
            "dimension": 3,
            "bounds": {"x": [0, 10], "y": [0, 10], "z": [0, 5]},
            "obstacles": [{"circle": {"center": [5, 5], "radius": 1.0}}],
            "robots": [
                {"name": f"a{k}", "start": [1 + k, 1, 1], "goal": [8, 8 - k, 2], "anchor": True}
                for k in range(4)
            ],
        }
    )
    w = World.from_scenario(scn)
    assert w.points_free(np.array([[5, 5, 4.9], [5, 8, 1], [5, 8, 6]])).tolist() == [
        False,
        True,
        False,
    ]
    rm = build_roadmap(scn, w)
    assert rm.positions.shape[1] == 3


def test_halton_is_deterministic_and_scramble_is_seeded():
    scn = small_world()
    np.testing.assert_array_equal(halton_samples(scn), halton_samples(scn))
    r1, r2 = build_roadmap(scn), build_roadmap(scn)
    np.testing.assert_array_equal(r1.positions, r2.positions)
    assert sorted(r1.graph.edges()) == sorted(r2.graph.edges())
    s1 = small_world(roadmap={"samples": 50, "scramble": True}, seed=1)
    s2 = small_world(roadmap={"samples": 50, "scramble": True}, seed=2)
    np.testing.assert_array_equal(halton_samples(s1), halton_samples(s1))
    assert not np.allclose(halton_samples(s1), halton_samples(s2))
    # plain Halton in base 2 / 3: the second point is (1/2, 1/3) of the shrunk box
    p = halton_samples(small_world())
    np.testing.assert_allclose(p[1], [0.1 + 0.5 * 9.8, 0.1 + 9.8 / 3])


def _edge_clearance_ok(scn: Scenario, p: np.ndarray, q: np.ndarray) -> bool:
    """Independent check: dense points along the edge keep robot_radius from every obstacle."""
    s = np.linspace(0, 1, max(2, int(np.linalg.norm(q - p) / 0.005) + 2))[:, None]
    pts = p[None, :2] + s * (q - p)[None, :2]
    circles = scn.circle_obstacles()
    mid, half = (p[:2] + q[:2]) / 2, np.linalg.norm(q[:2] - p[:2]) / 2
    circles = circles[np.linalg.norm(circles[:, :2] - mid, axis=1) < half + circles[:, 2] + 1.0]
    if len(circles):
        d = np.linalg.norm(pts[:, None, :] - circles[None, :, :2], axis=2) - circles[None, :, 2]
        if d.min() < scn.robot_radius:
            return False
    for ob in scn.obstacles:
        for poly in ob.polygons():
            dist = shapely.distance(shapely.Polygon(poly), shapely.points(pts))
            if dist.min() < scn.robot_radius:
                return False
    return True


@pytest.mark.parametrize("which", ["tiny", "example", "case3"])
def test_no_roadmap_edge_crosses_an_obstacle(which, case_files):
    scn = {
        "tiny": small_world,
        "example": lambda: load_scenario(HERE / "scenarios" / "issue_example.yaml"),
        "case3": lambda: load_scenario(case_files[3]),
    }[which]()
    rm = build_roadmap(scn)
    assert rm.num_edges > 100
    bad = [
        (u, v)
        for u, v in rm.graph.edges()
        if not _edge_clearance_ok(scn, rm.positions[u], rm.positions[v])
    ]
    assert bad == []
    # and every node keeps its clearance too
    assert all(_edge_clearance_ok(scn, p, p) for p in rm.positions)


def test_roadmap_edges_follow_the_rules(case_files):
    scn = load_scenario(case_files[2])
    rm = build_roadmap(scn)
    world = World.from_scenario(scn)
    p = rm.positions
    s = scn.roadmap
    # starts and goals are nodes at their exact positions
    np.testing.assert_array_equal(p[list(rm.start_nodes)], scn.starts)
    np.testing.assert_array_equal(p[list(rm.goal_nodes)], scn.goals)
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    expected = set()
    for u in range(len(p)):
        order = np.argsort(d[u], kind="stable")[1 : s.neighbors + 1]
        for v in order:
            if d[u, v] < s.max_edge and world.segment_free(p[u], p[v]):
                expected.add((min(u, v), max(u, v)))
    got = {(min(u, v), max(u, v)) for u, v in rm.graph.edges()}
    assert got == expected
    for u, v, w in rm.graph.edges(data="length"):
        assert w == pytest.approx(d[u, v])
