"""The safety thresholds, pinned on both sides through the public checker ``check_trajectories``.

Each threshold (robot separation 2r, obstacle clearance r, the LC bound beta) is probed at
``EPS`` below and above, at a timestep and between timesteps, on positions built so that the
exact value is known by hand. Then a planner test where two robots must pass within a
centimetre of 2r: LCGP and A* plan it, the checker accepts it, and the closest approach,
measured here by dense sampling, lies in [2r, 2r + 1 cm).
"""

from __future__ import annotations

import numpy as np
import pytest

from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.planning import plan
from lcgp_gtsam.planning.trajectory_check import check_trajectories

R = 0.2  # robot radius
EPS = 1e-4  # far above the checker's round-off tolerance, far below any real margin


def anchors_only(robots: list[dict], obstacles: list[dict] | None = None) -> Scenario:
    """A 20 x 10 box; every robot an anchor, so only the geometry is at stake."""
    return Scenario.from_dict(
        {
            "name": "thresholds",
            "bounds": {"x": [0, 20], "y": [0, 10]},
            "obstacles": obstacles or [],
            "robots": [{**r, "anchor": True} for r in robots],
            "robot_radius": R,
            "constraints": {"e_bound": None},
        }
    )


def kinds(scn: Scenario, traj: np.ndarray) -> list[str]:
    return [v.kind for v in check_trajectories(scn, traj, "continuous").violations]


def static_pair(gap: float) -> tuple[Scenario, np.ndarray]:
    """Robot b comes to ``gap`` from robot a at t=1 and goes back."""
    scn = anchors_only(
        [
            {"name": "a", "start": [5, 5], "goal": [5, 5]},
            {"name": "b", "start": [8, 5], "goal": [8, 5]},
            {"name": "c", "start": [15, 8], "goal": [15, 8]},
        ]
    )
    traj = np.stack([scn.starts, scn.starts, scn.goals], axis=1)
    traj[1, 1] = [5 + gap, 5]
    return scn, traj


def passing_pair(offset: float) -> tuple[Scenario, np.ndarray]:
    """Robots a and b swap ends on parallel lines ``offset`` apart in one step: at both
    timesteps they are 10 m apart, at mid-step exactly ``offset``."""
    scn = anchors_only(
        [
            {"name": "a", "start": [5, 5], "goal": [15, 5]},
            {"name": "b", "start": [15, 5 + offset], "goal": [5, 5 + offset]},
            {"name": "c", "start": [10, 9], "goal": [10, 9]},
        ]
    )
    return scn, np.stack([scn.starts, scn.goals], axis=1)


@pytest.mark.parametrize(
    ("build", "gap"), [(static_pair, 2 * R), (passing_pair, 2 * R)], ids=["timestep", "between"]
)
def test_robot_separation_is_2r(build, gap):
    scn, traj = build(gap - EPS)
    rep = check_trajectories(scn, traj, "continuous")
    assert rep.violations and {v.kind for v in rep.violations} == {"collision"}
    assert all(set(v.robots) == {"a", "b"} for v in rep.violations)
    scn, traj = build(gap + EPS)
    assert kinds(scn, traj) == []


def disc_pass(clearance: float, between: bool) -> tuple[Scenario, np.ndarray]:
    """Robot a passes ``clearance`` from the surface of a disc of radius 1 at (10, 5): along a
    straight step (``between``) or standing there at t=1."""
    y = 5 + 1 + clearance
    scn = anchors_only(
        [
            {"name": "a", "start": [5, y], "goal": [15, y]},
            {"name": "b", "start": [2, 2], "goal": [2, 2]},
            {"name": "c", "start": [18, 2], "goal": [18, 2]},
        ],
        obstacles=[{"circle": {"center": [10, 5], "radius": 1.0}}],
    )
    if between:
        return scn, np.stack([scn.starts, scn.goals], axis=1)
    traj = np.stack([scn.starts, scn.starts, scn.goals], axis=1)
    traj[0, 1] = [10, y]  # the closest point, reached at t=1
    return scn, traj


def polygon_pass(clearance: float) -> tuple[Scenario, np.ndarray]:
    """Robot a slides along the top edge of the box (8, 3)-(12, 4), ``clearance`` above it."""
    y = 4 + clearance
    scn = anchors_only(
        [
            {"name": "a", "start": [5, y], "goal": [15, y]},
            {"name": "b", "start": [2, 8], "goal": [2, 8]},
            {"name": "c", "start": [18, 8], "goal": [18, 8]},
        ],
        obstacles=[{"polygon": {"points": [[8, 3], [12, 3], [12, 4], [8, 4]]}}],
    )
    return scn, np.stack([scn.starts, scn.goals], axis=1)


@pytest.mark.parametrize(
    "build",
    [
        lambda c: disc_pass(c, between=True),
        lambda c: disc_pass(c, between=False),
        polygon_pass,
    ],
    ids=["disc-between", "disc-timestep", "polygon"],
)
def test_obstacle_clearance_is_r(build):
    found = kinds(*build(R - EPS))
    assert found and set(found) == {"obstacle"}
    assert kinds(*build(R + EPS)) == []


def lc_network(beta: float) -> tuple[Scenario, np.ndarray]:
    """Non-anchor n at (5, 5) with anchors 3 m away at +x, -x and +y, for two timesteps:
    F = w diag(2, 1), w = 1 / sigma^2 = 16 (Gaussian ranges), so lambda_min = 16 exactly."""
    scn = Scenario.from_dict(
        {
            "name": "lc",
            "bounds": {"x": [0, 20], "y": [0, 10]},
            "robots": [
                {"name": "a0", "start": [8, 5], "goal": [8, 5], "anchor": True},
                {"name": "a1", "start": [2, 5], "goal": [2, 5], "anchor": True},
                {"name": "a2", "start": [5, 8], "goal": [5, 8], "anchor": True},
                {"name": "n", "start": [5, 5], "goal": [5, 5]},
            ],
            "sensing_radius": 8.0,
            "noise": {"model": "gaussian", "sigma": 0.25},
            "constraints": {"e_bound": beta},
        }
    )
    return scn, np.stack([scn.starts, scn.starts], axis=1)


def test_lc_bound_is_beta():
    lam = 16.0  # hand-worked, see lc_network
    scn, traj = lc_network(lam + EPS)
    rep = check_trajectories(scn, traj, "continuous")
    assert rep.lambda_min == pytest.approx([lam, lam], rel=1e-12)
    assert [v.kind for v in rep.violations] == ["lc", "lc"]
    scn, traj = lc_network(lam - EPS)
    assert check_trajectories(scn, traj, "continuous").ok


# -- a planner test that is tight on the separation ------------------------------------------

#: The two lanes of the corridor are 2r + LANE_SLACK apart (centre to centre).
LANE_SLACK = 0.01
#: The lanes keep r + WALL_SLACK from the walls (more than the planners' circumscribed discs
#: and polygons add to the radius).
WALL_SLACK = 0.001


def corridor() -> Scenario:
    """A wall across a 6 x 4 box with one gap, x 10..11.5, just wide enough for two lanes.

    The anchor B stands in the upper lane of the gap; the non-anchor A must get through the
    lower lane, 2r + 1 cm from B: its start and goal are on that lane, one roadmap edge apart.
    A planner that demanded more than 2r + 1 cm would find no way through; the anchors C and D
    keep A localizable.
    """
    lane = 2 * R + LANE_SLACK
    half = lane / 2 + R + WALL_SLACK  # half width of the gap
    y0 = 5.0
    lower, upper = y0 - lane / 2, y0 + lane / 2
    return Scenario.from_dict(
        {
            "name": "tight",
            "bounds": {"x": [8, 14], "y": [3, 7]},
            "obstacles": [
                {"polygon": {"points": [[10, 3], [11.5, 3], [11.5, y0 - half], [10, y0 - half]]}},
                {"polygon": {"points": [[10, y0 + half], [11.5, y0 + half], [11.5, 7], [10, 7]]}},
            ],
            "robots": [
                {"name": "B", "start": [10.75, upper], "goal": [10.75, upper], "anchor": True},
                {"name": "C", "start": [8.5, 6.5], "goal": [8.5, 6.5], "anchor": True},
                {"name": "D", "start": [13.5, 6.5], "goal": [13.5, 6.5], "anchor": True},
                {"name": "A", "start": [9.5, lower], "goal": [12.0, lower]},
            ],
            "robot_radius": R,
            "sensing_radius": 10.0,
            "constraints": {"e_bound": 1e-3},
            "roadmap": {"samples": 20, "max_edge": 3.0, "neighbors": 30},
        }
    )


def closest_approach(traj: np.ndarray, samples: int = 2001) -> float:
    """Smallest distance between any two robots, sampling every step densely (not the
    checker's closed form)."""
    s = np.linspace(0.0, 1.0, samples)[None, :, None]
    best = np.inf
    for t in range(traj.shape[1] - 1):
        pts = traj[:, t, None, :] + s * (traj[:, t + 1, None, :] - traj[:, t, None, :])
        for i in range(len(traj)):
            for j in range(i + 1, len(traj)):
                best = min(best, float(np.linalg.norm(pts[i] - pts[j], axis=1).min()))
    return best


@pytest.mark.parametrize("planner", ["lcgp", "astar"])
def test_planners_pass_within_a_centimetre_of_2r(planner):
    scn = corridor()
    res = plan(scn, planner)
    assert res.success, res.reason
    rep = check_trajectories(scn, res.trajectories, "roadmap")
    assert rep.ok, rep.text()
    gap = closest_approach(res.trajectories)
    assert 2 * R <= gap < 2 * R + 0.02
    assert gap == pytest.approx(2 * R + LANE_SLACK, abs=1e-6)  # A passes B on its lane


# -- starts, goals, roadmap nodes and the world's discs, pinned tightly -------------------------


def _three_robots() -> tuple[Scenario, np.ndarray]:
    scn = anchors_only(
        [
            {"name": "a", "start": [2, 2], "goal": [8, 2]},
            {"name": "b", "start": [2, 5], "goal": [8, 5]},
            {"name": "c", "start": [2, 8], "goal": [8, 8]},
        ]
    )
    steps = np.linspace(0.0, 1.0, 7)[:, None]
    traj = np.stack([scn.starts[i] + steps * (scn.goals[i] - scn.starts[i]) for i in range(3)])
    return scn, traj


@pytest.mark.parametrize("end", [0, -1])
def test_a_start_or_goal_off_by_a_millimetre_is_a_violation(end):
    scn, traj = _three_robots()
    assert kinds(scn, traj) == []
    moved = traj.copy()
    moved[0, end] += [1e-3, 0.0]
    assert ("start" if end == 0 else "goal") in kinds(scn, moved)


def test_a_position_a_millimetre_off_the_roadmap_is_a_teleport():
    from lcgp_gtsam.model.roadmap import build_roadmap

    scn, _ = _three_robots()
    rm = build_roadmap(scn)
    start, goal = rm.start_nodes[0], rm.goal_nodes[0]
    import networkx as nx

    path = nx.shortest_path(rm.graph, start, goal, weight="length")
    parked = [[rm.start_nodes[k]] * len(path) for k in (1, 2)]
    traj = np.stack([rm.positions[path], *(rm.positions[p] for p in parked)])
    assert "teleport" not in [v.kind for v in check_trajectories(scn, traj, "roadmap").violations]
    traj[0, len(path) // 2] += [1e-3, 0.0]
    assert "teleport" in [v.kind for v in check_trajectories(scn, traj, "roadmap").violations]


def test_the_world_treats_every_point_inside_an_inflated_disc_as_blocked():
    # points just inside the exact inflated circle, at many angles (polygon vertices and the
    # middles of its edges alike), must be blocked: an inscribed polygon would free some
    from lcgp_gtsam.model.world import World

    radius = 1.0
    scn = anchors_only(
        [{"name": n, "start": [2, y], "goal": [3, y]} for n, y in (("a", 2), ("b", 4), ("c", 6))],
        obstacles=[{"circle": {"center": [10.0, 5.0], "radius": radius}}],
    )
    world = World.from_scenario(scn)
    angles = np.linspace(0.0, 2 * np.pi, 3601)
    reach = (radius + R) * (1.0 - 1e-4)
    pts = np.c_[10.0 + reach * np.cos(angles), 5.0 + reach * np.sin(angles)]
    assert not world.points_free(pts).any()
    far = (radius + R) * 1.05
    pts = np.c_[10.0 + far * np.cos(angles), 5.0 + far * np.sin(angles)]
    assert world.points_free(pts).all()
