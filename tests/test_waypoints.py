"""Timed waypoints (``lcgp export --format waypoints``) and ROS 2 paths in a rosbag2
(``--format nav-path``), checked against the plan's positions and hand-worked headings; the
bags are read back with ``rosbags`` itself."""

from __future__ import annotations

import importlib.metadata
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from lcgp_gtsam.cli.main import main
from lcgp_gtsam.io.nav_path import read_nav_path_bag
from lcgp_gtsam.io.plan_dir import load_plan_dir
from lcgp_gtsam.io.waypoints import headings, waypoint_table
from tests.test_export import heading_by_hand

ROOT = Path(__file__).resolve().parent.parent
CASE1 = ROOT / "data" / "scenarios" / "case1-rectangle-6robots.yaml"
HALF_PI = np.pi / 2


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def same_angle(a, b) -> bool:
    return bool(np.all(np.abs(np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b))))) < 1e-9))


# -- the table, by hand -----------------------------------------------------------------------


def test_waypoints_of_a_hand_worked_path():
    # east 1 m, wait, north 2 m
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    table = waypoint_table(np.array([0.0, 1.0, 2.0, 3.0]), pos)
    assert list(table.columns) == ["time", "x", "y", "heading", "speed"]
    np.testing.assert_array_equal(table[["x", "y"]].to_numpy(), pos)
    # a waiting robot already faces where it will go; the last row keeps the last heading
    np.testing.assert_allclose(table["heading"], [0.0, HALF_PI, HALF_PI, HALF_PI])
    np.testing.assert_allclose(table["speed"], [1.0, 0.0, 2.0, 0.0])
    # unicycle: it arrives facing east, turns in place, then waits and goes north
    turned = waypoint_table(np.array([0.0, 1.0, 2.0, 3.0]), pos, turn_in_place=True)
    np.testing.assert_array_equal(turned["time"], [0.0, 1.0, 1.0, 2.0, 3.0])
    np.testing.assert_array_equal(turned["x"], [0.0, 1.0, 1.0, 1.0, 1.0])
    np.testing.assert_array_equal(turned["y"], [0.0, 0.0, 0.0, 0.0, 2.0])
    np.testing.assert_allclose(turned["heading"], [0.0, 0.0, HALF_PI, HALF_PI, HALF_PI])
    np.testing.assert_allclose(turned["speed"], [1.0, 0.0, 0.0, 2.0, 0.0])


def test_headings_of_still_3d_and_backwards_paths():
    assert np.all(headings(np.array([[2.0, 3.0], [2.0, 3.0]])) == 0.0)  # never moves: +x
    # a z-only move has no heading; west is pi (or -pi)
    path = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 1.0]])
    assert same_angle(headings(path), [np.pi, np.pi, np.pi])
    table = waypoint_table(np.array([0.0, 0.5, 1.0]), path)
    assert list(table.columns) == ["time", "x", "y", "z", "heading", "speed"]
    np.testing.assert_allclose(table["speed"], [2.0, 2.0, 0.0])
    with pytest.raises(ValueError, match="increase"):
        waypoint_table(np.array([0.0, 0.0]), path[:2])


# -- exported from a speed-limited plan -------------------------------------------------------


@pytest.fixture(scope="module")
def limited_plan(tmp_path_factory) -> Path:
    """case 1 with max_speed 1.0 m/s and dt 0.5 s, planned by A*."""
    base = tmp_path_factory.mktemp("waypoints")
    scenario = base / "case1-limited.yaml"
    scenario.write_text(CASE1.read_text() + "max_speed: 1.0\ndt: 0.5\n")
    d = base / "plan"
    assert main(["plan", str(scenario), "--planner", "astar", "--out", str(d), "-q"]) == 0
    return d


def test_waypoints_follow_the_plan_and_never_exceed_max_speed(limited_plan, tmp_path, capsys):
    out = tmp_path / "wp"
    code, stdout, err = run(
        ["export", str(limited_plan), "--format", "waypoints", "--out", str(out)], capsys
    )
    assert code == 0, err
    scenario, traj, meta = load_plan_dir(limited_plan)
    names = scenario.robot_names
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [f"{r}.csv" for r in names] + ["summary.json"]
    )
    fastest = 0.0
    for i, robot in enumerate(names):
        table = pd.read_csv(out / f"{robot}.csv")
        assert list(table.columns) == ["time", "x", "y", "heading", "speed"]
        T = traj.shape[1]
        np.testing.assert_allclose(table["time"], np.arange(T) * 0.5)
        np.testing.assert_allclose(table[["x", "y"]].to_numpy(), traj[i], atol=1e-12)
        steps = [np.hypot(*(traj[i, t + 1] - traj[i, t])) / 0.5 for t in range(T - 1)]
        np.testing.assert_allclose(table["speed"], [*steps, 0.0], atol=1e-9)
        assert same_angle(table["heading"], heading_by_hand(traj[i]))
        fastest = max(fastest, float(table["speed"].max()))
    assert 0.9 < fastest <= 1.0 + 1e-6  # at about, never above, the limit
    summary = json.loads((out / "summary.json").read_text())
    assert summary["format"] == "waypoints" and summary["turn_in_place"] is False
    assert summary["source_fingerprints"]["plan"] == meta["fingerprint"]
    assert summary["files"] == {r: f"{r}.csv" for r in names}
    assert "6 file(s)" in stdout


def test_turn_in_place_never_moves_sideways(limited_plan, tmp_path, capsys):
    out = tmp_path / "wpt"
    argv = ["export", str(limited_plan), "--format", "waypoints", "--turn-in-place"]
    assert run([*argv, "--out", str(out)], capsys)[0] == 0
    scenario, traj, _ = load_plan_dir(limited_plan)
    turns = 0
    for i, robot in enumerate(scenario.robot_names):
        table = pd.read_csv(out / f"{robot}.csv")
        xy, head = table[["x", "y"]].to_numpy(), table["heading"].to_numpy()
        time, speed = table["time"].to_numpy(), table["speed"].to_numpy()
        assert np.all(np.diff(time) >= 0) and speed.max() <= 1.0 + 1e-6
        # the plan's rows, in order, are all there; the others are turns
        plan_rows = np.r_[True, np.diff(time) > 0]
        np.testing.assert_allclose(xy[plan_rows], traj[i], atol=1e-12)
        for k in np.flatnonzero(~plan_rows):
            turns += 1
            assert speed[k - 1] == 0.0 and np.array_equal(xy[k - 1], xy[k])
        for k in range(len(table) - 1):  # every motion along the heading it leaves and ends with
            d = xy[k + 1] - xy[k]
            if np.hypot(*d) > 0:
                direction = np.arctan2(d[1], d[0])
                assert same_angle(head[k], direction) and same_angle(head[k + 1], direction)
                assert speed[k] == pytest.approx(np.hypot(*d) / (time[k + 1] - time[k]))
    assert turns > 0


# -- nav_msgs/Path in a rosbag2 ---------------------------------------------------------------


@pytest.mark.parametrize(("storage", "suffix"), [("mcap", ".mcap"), ("sqlite3", ".db3")])
def test_nav_path_bag_reads_back_with_rosbags(storage, suffix, limited_plan, tmp_path, capsys):
    out = tmp_path / storage
    argv = ["export", str(limited_plan), "--format", "nav-path", "--storage", storage]
    code, stdout, err = run([*argv, "--out", str(out)], capsys)
    assert code == 0, err
    assert f"{storage} rosbag2" in stdout
    scenario, traj, _ = load_plan_dir(limited_plan)
    names = scenario.robot_names
    assert sorted(p.name for p in out.iterdir()) == ["paths", "summary.json"]
    assert any(p.suffix == suffix for p in (out / "paths").iterdir())
    store = get_typestore(Stores.ROS2_HUMBLE)
    seen = {}
    with Reader(out / "paths") as reader:
        assert reader.message_count == len(names)
        for conn, stamp, raw in reader.messages():
            assert conn.msgtype == "nav_msgs/msg/Path"
            seen[conn.topic] = (stamp, store.deserialize_cdr(raw, conn.msgtype))
    assert set(seen) == {f"/{r}/path" for r in names}
    T = traj.shape[1]
    for i, robot in enumerate(names):
        stamp, msg = seen[f"/{robot}/path"]
        assert stamp == 0 and msg.header.frame_id == "map" and len(msg.poses) == T
        times = [p.header.stamp.sec + 1e-9 * p.header.stamp.nanosec for p in msg.poses]
        np.testing.assert_allclose(times, np.arange(T) * 0.5, atol=1e-9)
        xyz = np.array(
            [[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in msg.poses]
        )
        np.testing.assert_allclose(xyz[:, :2], traj[i], atol=1e-12)
        np.testing.assert_array_equal(xyz[:, 2], 0.0)
        q = np.array(
            [
                [
                    p.pose.orientation.x,
                    p.pose.orientation.y,
                    p.pose.orientation.z,
                    p.pose.orientation.w,
                ]
                for p in msg.poses
            ]
        )
        np.testing.assert_array_equal(q[:, :2], 0.0)
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0)
        assert same_angle(2 * np.arctan2(q[:, 2], q[:, 3]), heading_by_hand(traj[i]))
        assert {p.header.frame_id for p in msg.poses} == {"map"}
    # the package's own reader gives the same poses
    frames = read_nav_path_bag(out / "paths")
    np.testing.assert_allclose(frames["/r0/path"][["x", "y"]].to_numpy(), traj[0], atol=1e-12)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["storage"] == storage and summary["msgtype"] == "nav_msgs/msg/Path"
    assert summary["versions"]["rosbags"] == importlib.metadata.version("rosbags")
    assert summary["files"] == {r: f"/{r}/path" for r in names}


def test_an_export_replaces_an_earlier_nav_path_export_and_nothing_else(
    limited_plan, tmp_path, capsys
):
    out = tmp_path / "again"
    argv = ["export", str(limited_plan), "--format", "nav-path", "--out", str(out)]
    assert run(argv, capsys)[0] == 0
    assert run([*argv[:3], "nav-path", "--storage", "sqlite3", *argv[4:]], capsys)[0] == 0
    assert sorted(p.suffix for p in (out / "paths").iterdir()) == [".db3", ".yaml"]
    wp = [*argv[:3], "waypoints", *argv[4:]]
    assert run(wp, capsys)[0] == 0  # a nav-path export is replaced by another format too
    assert not (out / "paths").exists() and (out / "r0.csv").exists()
    # a bag folder that no export wrote is not replaced
    other = tmp_path / "other"
    (other / "paths").mkdir(parents=True)
    code, _, err = run([*argv[:5], str(other)], capsys)
    assert code == 2 and "'paths'" in err and (other / "paths").is_dir()


def test_nav_path_without_rosbags_is_one_error_line(limited_plan, tmp_path, capsys, monkeypatch):
    for name in [m for m in sys.modules if m == "rosbags" or m.startswith("rosbags.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "rosbags", None)  # import rosbags raises ImportError
    out = tmp_path / "np"
    code, _, err = run(
        ["export", str(limited_plan), "--format", "nav-path", "--out", str(out)], capsys
    )
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "Traceback" not in err
    assert lines[0].startswith("error: format nav-path: needs the rosbags library")
    assert "lcgp-gtsam[ros]" in lines[0] and not out.exists()


@pytest.mark.parametrize(
    ("fmt", "flag", "field"),
    [
        ("tum", ["--turn-in-place"], "--turn-in-place"),
        ("csv", ["--turn-in-place"], "--turn-in-place"),
        ("waypoints", ["--storage", "mcap"], "--storage"),
    ],
)
def test_options_of_another_format_are_one_error_line(
    fmt, flag, field, limited_plan, tmp_path, capsys
):
    out = tmp_path / "x"
    code, _, err = run(
        ["export", str(limited_plan), "--format", fmt, *flag, "--out", str(out)], capsys
    )
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith(f"error: {field}: ")
    assert not out.exists()
