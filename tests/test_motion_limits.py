"""Speed limits (``max_speed`` with ``dt``): the schema, the split roadmap, the planners that
keep to them and the checker that verifies them, each step measured independently."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from lcgp_gtsam import execute
from lcgp_gtsam.cli.main import main
from lcgp_gtsam.errors import ScenarioError
from lcgp_gtsam.io.plan_dir import load_plan_dir
from lcgp_gtsam.model.motion_limits import speed_limits, step_limits, subdivide_edges
from lcgp_gtsam.model.roadmap import build_roadmap
from lcgp_gtsam.model.scenario import Scenario, load_scenario, parse_scenario
from lcgp_gtsam.planning.api import plan
from lcgp_gtsam.planning.trajectory_check import check_trajectories

ROOT = Path(__file__).resolve().parent.parent
CASE1 = ROOT / "data" / "scenarios" / "case1-rectangle-6robots.yaml"


def with_lines(*lines: str) -> str:
    return CASE1.read_text() + "".join(f"{ln}\n" for ln in lines)


def small(**kw) -> Scenario:
    data = {
        "name": "small",
        "bounds": {"x": [0, 10], "y": [0, 10]},
        "obstacles": [{"circle": {"center": [5, 5], "radius": 1.0}}],
        "robots": [
            {"name": "a0", "start": [1, 1], "goal": [9, 9], "anchor": True},
            {"name": "a1", "start": [1, 3], "goal": [9, 7], "anchor": True},
            {"name": "a2", "start": [3, 1], "goal": [7, 9], "anchor": True},
            {"name": "m", "start": [2, 2], "goal": [8, 8]},
        ],
        "roadmap": {"samples": 200, "max_edge": 2.0, "neighbors": 6},
        "constraints": {"e_bound": None},
    }
    data.update(kw)
    return Scenario.from_dict(data)


# -- the scenario -----------------------------------------------------------------------------


def test_max_speed_round_trips_and_is_omitted_when_unset():
    plain = load_scenario(CASE1)
    assert plain.max_speed is None and "max_speed" not in plain.to_dict()
    assert all("max_speed" not in r for r in plain.to_dict()["robots"])
    text = with_lines("max_speed: 1.5", "dt: 0.5").replace(
        "- name: r1\n", "- name: r1\n  max_speed: 0.75\n"
    )
    scn = parse_scenario(text)
    assert scn.max_speed == 1.5 and scn.robots[1].max_speed == 0.75
    assert parse_scenario(scn.to_yaml()) == scn
    limits = speed_limits(scn)
    assert limits[1] == 0.75 and np.all(np.delete(limits, 1) == 1.5)
    assert np.all(np.isinf(speed_limits(plain)))


@pytest.mark.parametrize(
    ("line", "field", "problem"),
    [
        ("max_speed: 0", "max_speed", "must be positive"),
        ("max_speed: -1", "max_speed", "must be positive"),
        ("max_speed: fast", "max_speed", "expected a number"),
        ("max_speed: .inf", "max_speed", "must be finite"),
        ("max_speed: 0.001", "max_speed", "more than 1000 steps"),
        ("max_accel: 0", "max_accel", "must be positive"),
        ("max_accel: [1]", "max_accel", "expected a number"),
        ("max_accel: 0.00001", "max_accel", "more than 1000 steps"),
    ],
)
def test_bad_motion_limits_are_one_error_line(line, field, problem, tmp_path, capsys):
    text = with_lines(line)
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text)
    assert info.value.field == field and problem in info.value.problem
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    assert main(["validate", str(bad)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {field}: ")


def test_a_robots_bad_max_speed_names_the_robot():
    text = with_lines().replace("- name: r1\n", "- name: r1\n  max_speed: -2\n")
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text)
    assert info.value.field == "robots[1].max_speed"
    text = with_lines().replace("- name: r1\n", "- name: r1\n  max_accel: 0.000001\n")
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text)
    assert info.value.field == "robots[1].max_accel"
    assert "1e-06 m/s^2 x (dt 1 s)^2 / 2" in info.value.problem


def test_max_accel_round_trips_and_bounds_the_step_by_hand():
    plain = load_scenario(CASE1)
    assert plain.max_accel is None and "max_accel" not in plain.to_dict()
    text = with_lines("max_speed: 1.5", "max_accel: 2.0", "dt: 0.5").replace(
        "- name: r1\n", "- name: r1\n  max_accel: 20\n"
    )
    scn = parse_scenario(text)
    assert scn.max_accel == 2.0 and scn.robots[1].max_accel == 20.0
    assert parse_scenario(scn.to_yaml()) == scn
    # r1: min(1.5 * 0.5, 20 * 0.25 / 2) = 0.75 m; the others min(0.75, 2 * 0.25 / 2) = 0.25 m
    steps = step_limits(scn)
    assert steps[1] == pytest.approx(0.75) and np.allclose(np.delete(steps, 1), 0.25)
    only_accel = parse_scenario(with_lines("max_accel: 0.5", "dt: 2"))
    assert np.allclose(step_limits(only_accel), 1.0) and only_accel.max_speed is None
    assert np.all(np.isinf(step_limits(plain)))


# -- the split roadmap ------------------------------------------------------------------------


def test_subdivide_edges_by_hand():
    positions = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 1.0]])
    pairs = np.array([[0, 1], [1, 2]])
    pos, out = subdivide_edges(positions, pairs, 1.0)
    # 0-1 (3 m) becomes 3 pieces through (1, 0) and (2, 0); 1-2 (1 m) stays
    np.testing.assert_allclose(pos, [[0, 0], [3, 0], [3, 1], [1, 0], [2, 0]])
    assert out.tolist() == [[0, 3], [3, 4], [1, 4], [1, 2]]
    # a step a hair under the length does not split (round-off), a clear one does
    assert len(subdivide_edges(positions, pairs, 3.0 * (1 - 1e-12))[0]) == 3
    assert len(subdivide_edges(positions, pairs, 2.9)[0]) == 4


def test_crossing_edges_meet_at_their_shared_midpoint():
    # the diagonals of a unit square cross at (0.5, 0.5): one node, four sub-edges
    positions = np.array([[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]])
    pos, out = subdivide_edges(positions, np.array([[0, 1], [2, 3]]), 0.8)
    np.testing.assert_allclose(pos, [[0, 0], [1, 1], [1, 0], [0, 1], [0.5, 0.5]])
    assert sorted(map(tuple, out.tolist())) == [(0, 4), (1, 4), (2, 4), (3, 4)]


def test_split_roadmap_covers_the_plain_one_with_short_edges():
    plain_scn = small()
    plain = build_roadmap(plain_scn)
    limited = build_roadmap(small(max_speed=0.4, dt=1.5))  # 0.6 m per timestep
    step = 0.6
    lengths = np.array([w for _, _, w in limited.graph.edges(data="length")])
    assert lengths.max() <= step * (1 + 1e-9) + 1e-6
    n0 = plain.num_nodes
    np.testing.assert_array_equal(limited.positions[:n0], plain.positions)
    assert limited.start_nodes == plain.start_nodes and limited.goal_nodes == plain.goal_nodes
    # every plain edge is a chain of sub-edges of the same total length (shortest path)
    for u, v, w in list(plain.graph.edges(data="length"))[::7]:
        assert limited.distances_to(v)[u] == pytest.approx(w, abs=1e-6)
    # the intermediate nodes lie on plain edges: roadmap distance between plain nodes unchanged
    np.testing.assert_allclose(
        limited.distances_to(plain.goal_nodes[0])[:n0], plain.distances_to(plain.goal_nodes[0])
    )
    # a limit slower than any edge needs changes nothing
    same = build_roadmap(small(max_speed=5.0))
    np.testing.assert_array_equal(same.positions, plain.positions)
    assert sorted(same.graph.edges) == sorted(plain.graph.edges)


# -- planning and checking --------------------------------------------------------------------


def step_speeds(traj: np.ndarray, dt: float) -> np.ndarray:
    return np.linalg.norm(np.diff(traj, axis=1), axis=2) / dt


@pytest.fixture(scope="module")
def limited_plans(tmp_path_factory) -> dict[str, Path]:
    """case 1 with max_speed 1.0 m/s and dt 1.0 s, planned by LCGP and A* (``lcgp plan``)."""
    base = tmp_path_factory.mktemp("limited")
    scenario = base / "case1-limited.yaml"
    scenario.write_text(with_lines("max_speed: 1.0", "dt: 1.0"))
    out = {}
    for planner in ("lcgp", "astar"):
        d = base / planner
        assert main(["plan", str(scenario), "--planner", planner, "--out", str(d), "-q"]) == 0
        out[planner] = d
    return out


@pytest.mark.parametrize("planner", ["lcgp", "astar"])
def test_graph_planners_keep_to_max_speed_and_check_verifies_it(planner, limited_plans, capsys):
    d = limited_plans[planner]
    scenario, traj, _ = load_plan_dir(d)
    speeds = step_speeds(traj, scenario.dt)
    assert speeds.max() <= 1.0 + 1e-6
    assert speeds.max() > 0.9  # the robots do move at about their limit
    plain = build_roadmap(load_scenario(CASE1))
    plain_lengths = np.array([w for _, _, w in plain.graph.edges(data="length")])
    assert plain_lengths.max() > 1.5  # so the plain roadmap would have been too fast
    rep = check_trajectories(scenario, traj, motion="roadmap")
    assert rep.geometry_ok and "speed" not in rep.counts
    assert rep.speed_use == pytest.approx(speeds.max() / 1.0)
    capsys.readouterr()
    main(["check", str(d)])
    assert "speed: ok" in capsys.readouterr().out
    main(["check", str(d), "--json"])  # A* may violate the LC: exit 1
    report = json.loads(capsys.readouterr().out)
    assert report["geometry_ok"] and "speed" not in report["counts"]
    assert report["speed_use"] == pytest.approx(speeds.max()) and report["accel_use"] is None


@pytest.mark.parametrize("planner", ["lcgp", "astar"])
def test_exported_waypoints_and_paths_never_exceed_max_speed(planner, limited_plans, tmp_path):
    d = limited_plans[planner]
    scenario, traj, _ = load_plan_dir(d)
    T = traj.shape[1]
    for turn in ([], ["--turn-in-place"]):
        out = tmp_path / f"waypoints{len(turn)}"
        assert main(["export", str(d), "--format", "waypoints", *turn, "--out", str(out)]) == 0
        for i, robot in enumerate(scenario.robot_names):
            table = pd.read_csv(out / f"{robot}.csv")
            assert table["time"].iloc[-1] == pytest.approx((T - 1) * 1.0)  # dt 1.0
            assert table["speed"].max() <= 1.0 + 1e-6
            # the speed column is the motion between rows: recomputed from the positions
            moves = np.linalg.norm(np.diff(table[["x", "y"]].to_numpy(), axis=0), axis=1)
            gaps = np.diff(table["time"].to_numpy())
            assert np.all(moves[gaps == 0] == 0)  # a turn in place does not move
            assert np.all(moves[gaps > 0] / gaps[gaps > 0] <= 1.0 + 1e-6)
            np.testing.assert_allclose(table[["x", "y"]].to_numpy()[[0, -1]], traj[i, [0, -1]])
    bag = tmp_path / "nav"
    assert main(["export", str(d), "--format", "nav-path", "--out", str(bag)]) == 0
    with Reader(bag / "paths") as reader:
        store = get_typestore(Stores.ROS2_HUMBLE)
        paths = {
            conn.topic: store.deserialize_cdr(raw, conn.msgtype)
            for conn, _, raw in reader.messages()
        }
    assert set(paths) == {f"/{r}/path" for r in scenario.robot_names}
    fastest = 0.0
    for msg in paths.values():
        xy = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses])
        stamps = np.array([p.header.stamp.sec + 1e-9 * p.header.stamp.nanosec for p in msg.poses])
        speeds = np.linalg.norm(np.diff(xy, axis=0), axis=1) / np.diff(stamps)
        fastest = max(fastest, float(speeds.max()))
    assert 0.9 < fastest <= 1.0 + 1e-6


def test_a_step_within_the_read_back_tolerance_is_no_violation():
    # the anchors stay; m moves 1 m per 1 s step, one step 5e-7 m longer (a CSV round-off)
    scn = small(max_speed=1.0, dt=1.0)
    traj = np.repeat(scn.starts[:, None, :], 4, axis=1)
    m = scn.robot_names.index("m")
    traj[m] = scn.starts[m] + np.array([[0, 0], [1, 0], [2 + 5e-7, 0], [3, 0]])
    rep = check_trajectories(scn, traj, motion="continuous")
    assert "speed" not in rep.counts and rep.speed_use == pytest.approx(1 + 5e-7)
    assert "speed: ok" in rep.text()
    traj[m, 2, 0] += 1e-5  # 1.00001 m in one second: flagged, and the line says so
    rep = check_trajectories(scn, traj, motion="continuous")
    assert rep.counts.get("speed") == 1 and "speed: VIOLATED" in rep.text()


@pytest.mark.parametrize("planner", ["rrt", "potential-field"])
def test_continuous_planners_keep_to_each_robots_limit(planner):
    lanes = [  # open space, parallel lanes: the field has no local minimum
        {"name": n, "start": [1, y], "goal": [9, y], "anchor": n != "m"}
        for n, y in (("a0", 2), ("a1", 4), ("a2", 6), ("m", 8))
    ]
    lanes[3]["max_speed"] = 0.3
    scn = small(obstacles=[], robots=lanes, max_speed=0.6, dt=1.0)
    options = {"lc_gain": 0.0} if planner == "potential-field" else {}  # no LC barrier here
    result = plan(scn, planner=planner, time_limit=60, **options)
    assert result.success, result.reason
    speeds = step_speeds(result.trajectories, scn.dt)
    assert speeds[3].max() <= 0.3 + 1e-9
    assert np.delete(speeds, 3, axis=0).max() <= 0.6 + 1e-9
    rep = check_trajectories(scn, result.trajectories, motion="continuous")
    assert "speed" not in rep.counts and rep.speed_use is not None and rep.speed_use <= 1 + 1e-9


def test_a_speed_limit_is_kept_right_after_planning_the_same_geometry_without_it():
    # the planners reuse the last scenario's roadmap when the geometry is the same: the limit
    # (and dt) must give the limited scenario its own, split roadmap
    plain = small()
    limited = small(max_speed=0.4, dt=1.5)
    faster_dt = small(max_speed=0.4, dt=3.0)
    # (scenario, the longest step allowed, a step longer than the 0.6 m roadmap's the plan takes)
    for scn, bound, beyond in (
        (plain, np.inf, True),
        (limited, 0.6, False),
        (plain, np.inf, True),
        (faster_dt, 1.2, True),
    ):
        result = plan(scn, planner="astar", time_limit=60)
        assert result.success, result.reason
        steps = np.linalg.norm(np.diff(result.trajectories, axis=1), axis=2)
        assert steps.max() <= bound * (1 + 1e-9) + 1e-9
        assert (steps.max() > 0.7) == beyond


# -- acceleration -----------------------------------------------------------------------------


def accelerations(traj: np.ndarray, dt: float) -> np.ndarray:
    """(n, T) change of velocity at every timestep over dt, from rest and back to rest."""
    n, T, d = traj.shape
    out = np.zeros((n, T))
    for i in range(n):
        for t in range(T):
            before = (traj[i, t] - traj[i, t - 1]) / dt if t > 0 else np.zeros(d)
            after = (traj[i, t + 1] - traj[i, t]) / dt if t + 1 < T else np.zeros(d)
            out[i, t] = np.linalg.norm(after - before) / dt
    return out


def test_check_flags_exactly_the_timesteps_of_too_hard_acceleration(limited_plans, capsys):
    scenario, traj, _ = load_plan_dir(limited_plans["astar"])
    acc = accelerations(traj, scenario.dt)
    limit = 0.6 * acc.max()
    rep = check_trajectories(scenario.with_changes(max_accel=limit), traj, motion="roadmap")
    expected = {
        (scenario.robot_names[i], t) for i, t in zip(*np.nonzero(acc > limit + 1e-6), strict=True)
    }
    found = {(v.robots[0], v.t) for v in rep.violations if v.kind == "accel"}
    assert found == expected and expected
    assert rep.accel_use == pytest.approx(acc.max() / limit)
    loose = check_trajectories(scenario.with_changes(max_accel=acc.max() * 1.01), traj)
    assert "accel" not in loose.counts and loose.accel_use == pytest.approx(1 / 1.01)
    assert "acceleration: ok" in loose.text()


@pytest.mark.parametrize("planner", ["astar", "lcgp", "rrt"])
def test_planners_keep_to_max_accel(planner):
    lanes = [
        {"name": n, "start": [1, y], "goal": [9, y], "anchor": n != "m"}
        for n, y in (("a0", 2), ("a1", 4), ("a2", 6), ("m", 8))
    ]
    # 0.25 m/s^2 with dt 2 s: steps of at most 0.5 m, so at most 0.25 m/s^2 even on a reversal
    scn = small(obstacles=[], robots=lanes, max_accel=0.25, dt=2.0)
    result = plan(scn, planner=planner, time_limit=60)
    assert result.success, result.reason
    acc = accelerations(result.trajectories, scn.dt)
    assert acc.max() <= 0.25 * (1 + 1e-9)
    assert acc.max() > 0.1  # it does accelerate
    motion = "continuous" if planner == "rrt" else "roadmap"
    rep = check_trajectories(scn, result.trajectories, motion=motion)
    assert rep.geometry_ok and rep.accel_use is not None and rep.accel_use <= 1 + 1e-9


# -- closed-loop execution --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("limits", "step"), [({"max_speed": 0.5}, 0.5), ({"max_accel": 0.5}, 0.25)]
)
def test_the_controller_never_commands_more_than_the_step_limit(limits, step):
    # three anchors and one robot told to move 1 m per timestep, faster than its limit allows
    T = 8
    robots = [
        {"name": "a0", "start": [1, 1], "goal": [1, 1], "anchor": True},
        {"name": "a1", "start": [9, 1], "goal": [9, 1], "anchor": True},
        {"name": "a2", "start": [1, 9], "goal": [1, 9], "anchor": True},
        {"name": "m", "start": [2, 5], "goal": [2 + T - 1, 5]},
    ]
    precise = {"obstacles": [], "robots": robots, "sensing_radius": 20.0}
    precise["noise"] = {"model": "gaussian", "sigma": 1e-4}  # estimates at the true positions
    scn = small(**precise, **limits)
    traj = np.zeros((4, T, 2))
    traj[:3] = np.array([[1, 1], [9, 1], [1, 9]])[:, None, :]
    traj[3, :, 0], traj[3, :, 1] = 2 + np.arange(T), 5
    res = execute(scn, traj, runs=1, motion_noise=0.0, estimator="snapshot")
    assert res.summary["settings"]["max_step"] == pytest.approx(step)
    true = res.records[0].true  # (T, n, d); without motion noise a move is the command
    moves = np.linalg.norm(np.diff(true[:, 3], axis=0), axis=1)
    assert moves.max() <= step * (1 + 1e-12)
    assert moves.min() > 0.99 * step  # always behind its plan: it moves at the limit
    plain = execute(small(**precise), traj, runs=1, motion_noise=0.0)
    plain_moves = np.linalg.norm(np.diff(plain.records[0].true[:, 3], axis=0), axis=1)
    np.testing.assert_allclose(plain_moves, 1.0, atol=1e-3)  # without limits: the plan's pace


def test_the_monte_carlo_runs_on_the_limited_plans_timing(limited_plans, tmp_path):
    # one row per plan timestep, and the plan's own predicted CRLB and lambda_min per timestep
    d = limited_plans["lcgp"]
    out = tmp_path / "evaluation"
    assert main(["evaluate", str(d), "--trials", "3", "--out", str(out), "-q"]) == 0
    _, traj, meta = load_plan_dir(d)
    steps = pd.read_csv(out / "timesteps.csv")
    assert steps["t"].tolist() == list(range(traj.shape[1]))
    np.testing.assert_allclose(steps["lambda_min"], meta["lambda_min"], rtol=1e-6)
    assert steps["lc_ok"].all()  # LCGP kept the LC at every (split) timestep
