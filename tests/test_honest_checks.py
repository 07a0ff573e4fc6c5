"""Checks that cannot be talked round: ``lcgp check`` takes the motion model from the
trajectories unless the folder's fingerprint verifies plan.json's planner, bounds every step by
the planner's own step, and the roadmap checker covers every move, the last one included."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.spatial import cKDTree

from lcgp_gtsam import cli
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.io.plan_dir import fingerprint_verified, load_plan_dir, write_plan
from lcgp_gtsam.model.roadmap import build_roadmap
from lcgp_gtsam.model.scenario import load_scenario
from lcgp_gtsam.planning import plan
from lcgp_gtsam.planning.trajectory_check import (
    check_trajectories,
    motion_to_check,
    planner_step_bound,
)


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = cli.main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def plans(tmp_path_factory) -> dict[str, Path]:
    """Plan folders of case 1 by A* (roadmap motion) and RRT (continuous, 1 m steps)."""
    root = tmp_path_factory.mktemp("plans")
    scn = load_scenario("case1")
    return {name: write_plan(root / name, plan(scn, name)) for name in ("astar", "rrt")}


def edited_copy(src: Path, dst: Path, robot: str, t: int, dx: float) -> Path:
    """A copy of plan folder ``src`` with one position of ``robot`` moved by ``dx`` in x."""
    shutil.copytree(src, dst)
    frame = pd.read_csv(dst / "trajectories.csv", dtype={"robot": str})
    row = frame.index[(frame["robot"] == robot) & (frame["t"] == t)][0]
    frame.loc[row, "x"] += dx
    frame.to_csv(dst / "trajectories.csv", index=False)
    return dst


def test_the_last_move_of_a_roadmap_plan_is_checked(plans):
    """A robot that waits at a node with no edge to its goal and jumps there on the last step."""
    scn, traj, _ = load_plan_dir(plans["astar"])
    rm = build_roadmap(scn)
    tree = cKDTree(rm.positions)
    T = traj.shape[1]
    goal = int(tree.query(traj[0, -1])[1])
    # the last node of robot 0's path that shares no edge with its goal
    nodes = tree.query(traj[0])[1]
    k = max(t for t in range(T) if nodes[t] != goal and not rm.graph.has_edge(nodes[t], goal))
    forged = traj.copy()
    forged[0, k:-1] = traj[0, k]  # wait there until the last step
    jump = float(np.linalg.norm(traj[0, -1] - traj[0, k]))
    assert jump > scn.roadmap.max_edge  # no edge can be that long
    rep = check_trajectories(scn, forged, "roadmap")
    teleports = [v for v in rep.violations if v.kind == "teleport"]
    assert [(v.t, v.robots) for v in teleports] == [(T - 2, ("r0",))]
    assert f"step {T - 2}->{T - 1} jumps {jump:.2f} m" in teleports[0].detail
    # two timesteps: the one move is the last one
    two = np.stack([traj[:, 0], traj[:, -1]], axis=1)
    rep = check_trajectories(scn, two, "roadmap")
    robots = {v.robots[0] for v in rep.violations if v.kind == "teleport"}
    far = np.linalg.norm(traj[:, -1] - traj[:, 0], axis=1) > scn.roadmap.max_edge
    assert robots == {scn.robot_names[i] for i in np.flatnonzero(far)} and robots


def test_the_planners_own_step_bounds_a_check(plans):
    scn = load_scenario("case1")
    assert planner_step_bound(scn, "rrt", {"step": 0.7}) == 0.7
    assert planner_step_bound(scn, "potential-field", {}) == 1.0  # the declared default
    assert planner_step_bound(scn, "astar", {}) == scn.roadmap.max_edge
    assert planner_step_bound(scn, "no-such-planner", {"step": 5}) is None
    _, traj, meta = load_plan_dir(plans["rrt"])
    steps = np.linalg.norm(np.diff(traj, axis=1), axis=2)
    assert check_trajectories(scn, traj, "continuous", max_step=meta["options"]["step"]).ok
    # just below the longest step taken: exactly the steps longer than it are flagged
    bound = float(steps.max()) - 0.01
    rep = check_trajectories(scn, traj, "continuous", max_step=bound)
    flagged = sorted((v.robots[0], v.t) for v in rep.violations if v.kind == "step")
    names = scn.robot_names
    expected = sorted((names[i], int(t)) for i, t in zip(*np.nonzero(steps > bound), strict=True))
    assert flagged == expected and flagged
    with pytest.raises(InputError, match="max_step"):
        check_trajectories(scn, traj, "continuous", max_step=0.0)


def test_an_rrt_plan_with_a_4m_jump_in_one_step_fails_the_check(plans, tmp_path, capsys):
    code, out, _ = run(["check", str(plans["rrt"])], capsys)
    assert code == 0 and "motion model continuous (steps <= 1 m)" in out
    forged = edited_copy(plans["rrt"], tmp_path / "jump", "r0", 10, 4.0)
    code, out, _ = run(["check", str(forged)], capsys)
    assert code == 1 and "geometry: VIOLATED" in out
    assert "t=9 step [r0]" in out and "t=10 step [r0]" in out
    # even with the fingerprint recomputed (plan.json then vouches for the forged file)
    meta = json.loads((forged / "plan.json").read_text())
    from lcgp_gtsam.io.plan_dir import folder_fingerprint

    scn, _, _ = load_plan_dir(forged)
    meta["fingerprint"] = folder_fingerprint(forged, scn, meta)
    (forged / "plan.json").write_text(json.dumps(meta))
    assert fingerprint_verified(forged, scn, meta)
    code, out, _ = run(["check", str(forged)], capsys)
    assert code == 1 and "t=9 step [r0]" in out


def test_a_relabelled_roadmap_plan_is_checked_by_its_trajectories(plans, tmp_path, capsys):
    """A* plan with a 3 m out-and-back jump, plan.json's planner edited to 'rrt'."""
    forged = edited_copy(plans["astar"], tmp_path / "relabel", "r0", 10, 3.0)
    meta = json.loads((forged / "plan.json").read_text())
    meta["planner"] = "rrt"
    (forged / "plan.json").write_text(json.dumps(meta))
    code, out, _ = run(["check", str(forged)], capsys)
    assert code == 1 and "geometry: VIOLATED" in out
    assert "planner 'rrt' is not trusted" in out
    scn, traj, _ = load_plan_dir(forged)
    motion, bound = motion_to_check(scn, traj, "rrt", meta["options"], verified=False)
    assert (motion, bound) == ("continuous", 1.0)  # the claim only tightens the bound
    # relabelled without the jump: every position a roadmap node, so checked as roadmap
    clean = tmp_path / "clean"
    shutil.copytree(plans["astar"], clean)
    (clean / "plan.json").write_text(json.dumps(meta))
    code, out, _ = run(["check", str(clean), "--json"], capsys)
    report = json.loads(out)
    assert report["motion"] == "roadmap" and report["planner_verified"] is False
    assert report["geometry_ok"] is True
