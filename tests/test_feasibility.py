"""Feasibility analysis, failure causes and partial plans, on small hand-built scenarios.

The LC values are checked against the GTSAM FIM (``fim_gtsam``, the definition); connectivity
against scenarios whose answer is known by construction (a goal walled in by polygons, a
roadmap too sparse to cross an open box).
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from lcgp_gtsam.cli.main import main
from lcgp_gtsam.estimation.fim import fim_gtsam
from lcgp_gtsam.io.plan_dir import write_plan
from lcgp_gtsam.model.scenario import Robot, Scenario
from lcgp_gtsam.planning import check_feasibility, get_planner, plan
from lcgp_gtsam.planning.trajectory_check import check_trajectories

ANCHORS = [
    {"name": "a0", "start": [3, 3], "goal": [3, 3], "anchor": True},
    {"name": "a1", "start": [3, 7], "goal": [3, 7], "anchor": True},
    {"name": "a2", "start": [8, 3], "goal": [8, 3], "anchor": True},
]


def box(x0: float, y0: float, x1: float, y1: float) -> dict:
    return {"polygon": {"points": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]}}


def walled_in(x0: float, y0: float, x1: float, y1: float, t: float = 0.1) -> list[dict]:
    """Four thin polygons around the rectangle (x0, y0)-(x1, y1): nothing gets in or out."""
    return [
        box(x0, y0, x1, y0 + t),
        box(x0, y1 - t, x1, y1),
        box(x0, y0, x0 + t, y1),
        box(x1 - t, y0, x1, y1),
    ]


def scenario(robots: list[dict], **kw) -> Scenario:
    """A 30 x 10 box, rho = 6, beta = 1, a sparse roadmap: fast to plan."""
    data = {
        "name": "feas",
        "bounds": {"x": [0, 30], "y": [0, 10]},
        "robots": robots,
        "sensing_radius": 6.0,
        "constraints": {"e_bound": 1.0},
        "roadmap": {"samples": 300, "max_edge": 2.5, "neighbors": 8},
    }
    data.update(kw)
    return Scenario.from_dict(data)


def lam_min(scn: Scenario, points: np.ndarray) -> float:
    fim = fim_gtsam(points, scn.anchors, scn.sensing_radius, scn.noise)
    return float(np.linalg.eigvalsh(fim)[0])


# -- (a) the start and goal configurations ------------------------------------------------------


def test_feasible_scenario_has_no_reason_and_gtsam_lambda_min():
    scn = scenario([*ANCHORS, {"name": "n0", "start": [6, 2], "goal": [6, 8]}])
    rep = check_feasibility(scn)
    assert rep.feasible and rep.reasons == []
    assert rep.lambda_min_start == pytest.approx(lam_min(scn, scn.starts), rel=1e-9)
    assert rep.lambda_min_goal == pytest.approx(lam_min(scn, scn.goals), rel=1e-9)
    assert plan(scn, "lcgp").success


def test_start_configuration_below_the_bound_fails_lcgp_at_once_not_astar():
    scn = scenario([*ANCHORS, {"name": "n0", "start": [6, 2], "goal": [6, 8]}])
    lam0, lam1 = lam_min(scn, scn.starts), lam_min(scn, scn.goals)
    beta = 1.01 * lam0  # just above the start's lambda_min, below the goal's
    assert lam1 > beta
    scn = scn.with_changes(constraints={"e_bound": beta, "a_bound": None})
    rep = check_feasibility(scn)
    assert [r.kind for r in rep.reasons] == ["start_lc"]
    why = rep.reasons[0]
    assert why.robots == ("n0",)  # the only non-anchor carries the weakest direction
    assert why.scope == "lc" and why.blocks("lcgp") and not why.blocks("astar")
    assert f"{lam0:.4g}" in why.evidence and "start configuration" in why.evidence
    res = plan(scn, "lcgp")
    assert not res.success and res.attempts == [] and res.orderings_tried == 0
    assert "start configuration" in res.reason and "n0" in res.reason
    assert res.info["infeasible"][0]["kind"] == "start_lc"
    assert plan(scn, "astar").success  # the baselines ignore the LC
    # half a percent below the bound instead: nothing proven
    ok = scn.with_changes(constraints={"e_bound": 0.995 * lam0, "a_bound": None})
    assert check_feasibility(ok).feasible


def test_goal_out_of_everyones_range_names_the_robot_and_lemma_1():
    # n0's goal is 20 m from every anchor (rho = 6): lambda_min of the goal configuration is 0
    scn = scenario([*ANCHORS, {"name": "n0", "start": [6, 2], "goal": [28, 8]}])
    rep = check_feasibility(scn)
    assert [r.kind for r in rep.reasons] == ["goal_lc"]
    assert rep.reasons[0].robots == ("n0",)
    assert "out of every robot's range" in rep.reasons[0].evidence
    assert rep.lambda_min_goal == 0.0
    assert lam_min(scn, scn.goals) == pytest.approx(0.0, abs=1e-12)
    res = plan(scn, "lcgp", max_orderings=5)
    assert not res.success and res.orderings_tried == 0
    assert "goal configuration" in res.reason and "n0" in res.reason


def test_goal_with_one_robot_in_range_is_lemma_1():
    # n0's goal (13, 3) is within rho of a2 (8, 3) only: fewer than d = 2 neighbors
    scn = scenario([*ANCHORS, {"name": "n0", "start": [6, 2], "goal": [13, 3]}])
    rep = check_feasibility(scn)
    assert [r.kind for r in rep.reasons] == ["goal_lc"]
    assert "fewer than 2 robots in range (Lemma 1" in rep.reasons[0].evidence


def test_a_bound_is_checked_too():
    scn = scenario([*ANCHORS, {"name": "n0", "start": [6, 2], "goal": [6, 8]}])
    a_opt = {}
    for which, pts in (("start", scn.starts), ("goal", scn.goals)):
        fim = fim_gtsam(pts, scn.anchors, scn.sensing_radius, scn.noise)
        a_opt[which] = -float(np.trace(np.linalg.inv(fim)))  # < 0
    worse, better = sorted(a_opt, key=a_opt.get)
    assert a_opt[worse] < a_opt[better]
    between = (a_opt[worse] + a_opt[better]) / 2
    bad = scn.with_changes(constraints={"e_bound": None, "a_bound": between})
    reasons = check_feasibility(bad).reasons
    assert [r.kind for r in reasons] == [f"{worse}_lc"]
    assert "A-optimality" in reasons[0].evidence
    fine = scn.with_changes(constraints={"e_bound": None, "a_bound": 1.01 * a_opt[worse]})
    assert check_feasibility(fine).feasible


# -- (b) connectivity -----------------------------------------------------------------------------


def test_goal_walled_in_blocks_every_planner_at_once():
    scn = scenario(
        [*ANCHORS, {"name": "n0", "start": [6, 2], "goal": [6, 8]}],
        obstacles=walled_in(5, 7, 7, 9),
    )
    rep = check_feasibility(scn)
    assert [r.kind for r in rep.reasons] == ["free_space"]
    assert rep.reasons[0].robots == ("n0",) and rep.reasons[0].scope == "all"
    for name in ("lcgp", "astar", "rrt", "potential-field"):
        res = plan(scn, name)
        assert not res.success and res.attempts == [], name
        assert "n0" in res.reason and "free space" in res.reason


def test_sparse_roadmap_blocks_only_the_roadmap_planners():
    # an open box, but edges shorter than the spacing of 20 samples: no roadmap path
    scn = scenario(
        [*ANCHORS, {"name": "n0", "start": [6, 2], "goal": [6, 8]}],
        roadmap={"samples": 20, "max_edge": 1.0, "neighbors": 4},
    )
    rep = check_feasibility(scn)
    kinds = {r.kind for r in rep.reasons}
    assert kinds == {"roadmap"}
    assert all("connected in free space" in r.evidence for r in rep.reasons)
    assert rep.blocking("astar") and rep.blocking("lcgp") and not rep.blocking("rrt")
    res = plan(scn, "astar")
    assert not res.success and res.orderings_tried == 0
    assert check_feasibility(scn, planner="rrt").feasible  # no roadmap for a continuous planner


# -- (c) separation, (d) isolation ----------------------------------------------------------------


def test_separation_of_starts_for_scenarios_built_without_the_schema():
    scn = scenario([*ANCHORS, {"name": "n0", "start": [6, 2], "goal": [6, 8]}])
    close = Robot("n1", (6.3, 2.0), (9.0, 8.0))  # 0.3 m from n0's start, 2r = 0.4
    scn = dataclasses.replace(scn, robots=(*scn.robots, close))
    rep = check_feasibility(scn, planner="astar")
    assert [r.kind for r in rep.reasons] == ["separation"]
    assert rep.reasons[0].robots == ("n0", "n1") and "0.300 m apart" in rep.reasons[0].evidence


def test_a_robot_walled_in_far_from_everybody_is_isolated():
    # the anchors walled in at the left, n0 at the right: never within rho = 6 of each other
    scn = scenario(
        [*ANCHORS, {"name": "n0", "start": [25, 3], "goal": [25, 7]}],
        obstacles=walled_in(1, 1, 10, 9) + walled_in(22, 1, 28, 9),
    )
    rep = check_feasibility(scn)
    kinds = [r.kind for r in rep.reasons]
    assert kinds == ["start_lc", "goal_lc", "isolated"]
    assert all(r.robots == ("n0",) for r in rep.reasons)


# -- failure causes of the orderings tried ------------------------------------------------------


def test_cause_localizability_when_the_only_way_leaves_the_anchors_range():
    # a wall from x = 0 to 22 between start and goal: the way round passes x > 22, more than
    # rho from every anchor, so LCGP fails on the LC; A* without it plans the detour
    scn = scenario(
        [*ANCHORS, {"name": "n0", "start": [6, 2], "goal": [6, 8]}],
        obstacles=[box(0, 4.9, 22, 5.1)],
    )
    assert check_feasibility(scn).feasible
    res = plan(scn, "lcgp", max_orderings=2)
    assert not res.success and res.attempts
    assert {a.cause for a in res.attempts} == {"localizability"}
    assert plan(scn, "astar").success


def corridor_scenario() -> Scenario:
    """A 1.6 m wide corridor (x 6..14) too narrow to pass for robots of radius 0.5; the anchor
    A parks in its middle, so the non-anchor B behind it cannot get through."""
    return Scenario.from_dict(
        {
            "name": "narrow",
            "bounds": {"x": [0, 20], "y": [0, 6]},
            "obstacles": [box(6, 0, 14, 2.2), box(6, 3.8, 14, 6)],
            "robots": [
                {"name": "A", "start": [7, 3], "goal": [10, 3], "anchor": True},
                {"name": "C", "start": [2, 5], "goal": [2, 5], "anchor": True},
                {"name": "D", "start": [2, 1], "goal": [2, 1], "anchor": True},
                {"name": "B", "start": [1, 3], "goal": [19, 3]},
            ],
            "robot_radius": 0.5,
            "sensing_radius": 50.0,
            "constraints": {"e_bound": 1e-6},
            "roadmap": {"samples": 800, "max_edge": 1.5, "neighbors": 10},
        }
    )


@pytest.mark.parametrize("planner", ["lcgp", "astar"])
def test_cause_collision_when_a_parked_robot_blocks_the_corridor(planner):
    scn = corridor_scenario()
    assert check_feasibility(scn).feasible
    res = plan(scn, planner, max_orderings=1)
    assert not res.success and len(res.attempts) == 1
    assert res.attempts[0].failed_robot == "B" and res.attempts[0].cause == "collision"


def test_cause_unreachable_and_no_reordering_when_called_past_the_check():
    # the planner's own function (what plan() calls once the feasibility check passed)
    scn = scenario(
        [
            *ANCHORS,
            {"name": "n0", "start": [6, 2], "goal": [6, 8]},
            {"name": "n1", "start": [5, 5], "goal": [9, 6]},
        ],
        obstacles=walled_in(5, 7, 7, 9),
        constraints={"e_bound": None},
    )
    spec = get_planner("astar")
    res = spec.function(
        scn, **spec.resolve({"max_orderings": 5, "order": ["a0", "a1", "a2", "n0", "n1"]})
    )
    assert not res.success and len(res.attempts) == 1  # no other order can help
    assert res.attempts[0].cause == "unreachable" and res.attempts[0].failed_robot == "n0"


# -- the command line ---------------------------------------------------------------------------


def write(tmp_path, scn: Scenario, name: str = "s.yaml") -> str:
    path = tmp_path / name
    path.write_text(scn.to_yaml())
    return str(path)


def test_validate_prints_each_reason_and_exits_1(tmp_path, capsys):
    far = scenario([*ANCHORS, {"name": "n0", "start": [6, 2], "goal": [28, 8]}])
    assert main(["validate", write(tmp_path, far)]) == 1
    out = capsys.readouterr().out
    lines = [ln for ln in out.splitlines() if ln.startswith("INFEASIBLE")]
    assert len(lines) == 1 and "goal_lc" in lines[0] and "n0" in lines[0]
    assert "only LCGP is blocked" in out
    assert "A-optimality off" in out and "E-optimality >= 1" in out
    ok = scenario([*ANCHORS, {"name": "n0", "start": [6, 2], "goal": [6, 8]}])
    assert main(["validate", write(tmp_path, ok, "ok.yaml")]) == 0
    assert "INFEASIBLE" not in capsys.readouterr().out


def test_plan_writes_the_reasons_and_exits_1_without_any_ordering(tmp_path, capsys):
    scn = scenario(
        [*ANCHORS, {"name": "n0", "start": [6, 2], "goal": [6, 8]}],
        obstacles=walled_in(5, 7, 7, 9),
    )
    out = tmp_path / "plan"
    assert main(["plan", write(tmp_path, scn), "--out", str(out)]) == 1
    meta = json.loads((out / "plan.json").read_text())
    assert meta["success"] is False and meta["orderings_tried"] == 0
    assert [r["kind"] for r in meta["infeasible"]] == ["free_space"]
    assert meta["infeasible"][0]["robots"] == ["n0"]
    assert "no ordering tried" in capsys.readouterr().out


# -- partial plans ------------------------------------------------------------------------------


def test_check_of_a_partial_plan_checks_only_the_planned_robots(tmp_path, capsys):
    scn = corridor_scenario()
    res = plan(scn, "astar", max_orderings=1)
    assert not res.success
    assert res.planned.tolist() == [True, True, True, False]  # B waits at its start
    rep = check_trajectories(scn, res.trajectories, "roadmap", res.planned)
    assert rep.partial and rep.unplanned == ("B",) and not rep.ok
    assert rep.violations == []  # B's missing goal is not a violation of the planned part
    full = check_trajectories(scn, res.trajectories, "roadmap")
    assert [v.kind for v in full.violations] == ["goal"]  # unmasked: B never reaches its goal
    out = write_plan(tmp_path / "p", res)
    assert main(["check", str(out)]) == 1
    text = capsys.readouterr().out
    assert text.splitlines()[0].startswith("PARTIAL plan")
    assert "unplanned (not checked): B" in text and "geometry: ok" in text
    assert main(["check", str(out), "--json"]) == 1
    js = json.loads(capsys.readouterr().out)
    assert js["partial"] is True and js["unplanned"] == ["B"] and js["violations"] == []


def test_check_ignores_collisions_with_unplanned_robots_parked_at_their_starts():
    # a0 is planned through n0's start, where unplanned n0 waits: not a collision of the plan
    scn = scenario([*ANCHORS, {"name": "n0", "start": [6, 2], "goal": [6, 8]}])
    T = 6
    traj = np.repeat(scn.starts[:, None, :], T, axis=1)
    traj[0, :5] = np.linspace([3, 3], [6, 2.0], 5)  # a0 moves onto n0's start
    traj[0, 5] = [3, 3]  # and back, to end at its goal
    planned = np.array([True, True, True, False])
    rep = check_trajectories(scn, traj, "continuous", planned)
    assert not any(v.kind == "collision" for v in rep.violations)
    unmasked = check_trajectories(scn, traj, "continuous")
    assert any(v.kind == "collision" for v in unmasked.violations)
    with pytest.raises(Exception, match="planned"):
        check_trajectories(scn, traj, "continuous", np.array([True, False]))


def test_lc_violation_message_names_the_network():
    scn = scenario([*ANCHORS, {"name": "n0", "start": [6, 2], "goal": [6, 8]}])
    traj = np.stack([scn.starts, scn.starts, scn.goals], axis=1)
    traj[3, 1] = [13, 3]  # within rho of a2 only at t=1: Lemma 1
    rep = check_trajectories(scn, traj, "continuous")
    lc = [v for v in rep.violations if v.kind == "lc"]
    assert [v.t for v in lc] == [1]
    assert str(lc[0]).startswith("t=1 lc network: ") and "[]" not in str(lc[0])
    assert math.isclose(rep.lambda_min[1], lam_min(scn, traj[:, 1]), abs_tol=1e-12)
