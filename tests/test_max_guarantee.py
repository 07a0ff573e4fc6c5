"""Maximal-guarantee planning (``e_bound="max"`` / ``a_bound="max"``), bound overrides and the
predicted CRLB per timestep in plan.json."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lcgp_gtsam import check_trajectories, fim_gtsam, load_scenario, plan
from lcgp_gtsam.cli.main import main
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.model.measures import crlb


@pytest.fixture(scope="module")
def case1():
    return load_scenario("case1")


@pytest.fixture(scope="module")
def case1_max(case1):
    return plan(case1, "lcgp", e_bound="max", distance_budget=1.10)


def _min_lambda(scenario, trajectories) -> float:
    """min over t of lambda_min(F_t), F_t from GTSAM (the oracle)."""
    anchors = scenario.anchors
    values = []
    for t in range(trajectories.shape[1]):
        F = fim_gtsam(trajectories[:, t], anchors, scenario.sensing_radius, scenario.noise)
        values.append(float(np.linalg.eigvalsh(F)[0]))
    return min(values)


def test_the_reached_bound_is_met_and_checked(case1, case1_max):
    r = case1_max
    info = r.info["max_guarantee"]
    reached = info["bound_reached"]["e"]
    assert r.success and r.planner == "lcgp"
    assert r.scenario.constraints.e_bound == reached
    assert reached > case1.constraints.e_bound  # stronger than the paper's bound
    # the independent checker at the reached bound: no LC violation
    report = check_trajectories(r.scenario, r.trajectories, "roadmap")
    assert report.lc_violating_timesteps == 0 and report.ok
    assert _min_lambda(case1, r.trajectories) >= reached


def test_nothing_above_the_start_goal_limit_can_be_planned(case1, case1_max):
    info = case1_max.info["max_guarantee"]
    limit = info["bounds"]["e"]["start_goal_limit"]
    # the limit is lambda_min of the start / goal configurations, here computed with GTSAM
    ends = np.stack([case1.starts, case1.goals], axis=1)
    assert limit == pytest.approx(_min_lambda(case1, ends), rel=1e-9)
    assert info["bound_reached"]["e"] <= limit
    assert info["stop_reason"] == "resolution reached"
    above = plan(case1, "lcgp", e_bound=limit * 1.05)
    assert not above.success


def test_the_budget_is_respected_against_astar_on_the_same_roadmap(case1, case1_max):
    astar = plan(case1, "astar", search="sweep")
    ref = float(astar.path_lengths().mean())
    info = case1_max.info["max_guarantee"]
    assert info["reference"]["mean_path_length_m"] == pytest.approx(ref, abs=1e-6)
    assert float(case1_max.path_lengths().mean()) <= 1.10 * ref + 1e-9


def test_every_bound_tried_is_recorded(case1_max):
    info = case1_max.info["max_guarantee"]
    attempts = info["attempts"]
    assert len(attempts) >= 2
    keys = {"bound", "success", "planning_time_s", "mean_path_length_m", "min_lambda_min"}
    assert all(keys <= set(a) for a in attempts)
    best = [a for a in attempts if a["success"] and a["within_budget"]]
    # the plan returned achieves the largest min lambda_min of the attempts within budget
    top = max(a["min_lambda_min"] for a in best)
    assert info["bound_reached"]["e"] == pytest.approx(top, abs=1e-6)
    assert info["bound_reached"]["e"] <= top
    # each successful attempt achieves at least the bound it was planned at
    assert all(a["min_lambda_min"] >= a["bound"] - 1e-9 for a in best)


def test_a_tight_budget_stops_the_search_as_budget_exceeded(case1):
    astar = plan(case1, "astar", search="sweep")
    ref = float(astar.path_lengths().mean())
    r = plan(case1, "lcgp", e_bound="max", distance_budget=1.001)
    info = r.info["max_guarantee"]
    assert info["stop_reason"] == "budget exceeded"
    assert r.success and float(r.path_lengths().mean()) <= 1.001 * ref + 1e-9
    over = [a for a in info["attempts"] if a["success"] and not a["within_budget"]]
    assert over and all(a["mean_path_length_m"] > 1.001 * ref for a in over)
    # the bound found is below the one LCGP would reach without a tight budget
    assert info["bound_reached"]["e"] < 2.0


@pytest.mark.slow
def test_an_infeasible_bound_stops_the_search_as_infeasible_above():
    scenario = load_scenario("case2")
    r = plan(scenario, "lcgp", e_bound="max", bound_tolerance=0.2, max_orderings=3)
    info = r.info["max_guarantee"]
    assert r.success and info["stop_reason"] == "infeasible above"
    upper = info["bounds"]["e"]["upper_end"]
    assert upper < info["bounds"]["e"]["start_goal_limit"]
    failed = [a for a in info["attempts"] if not a["success"]]
    assert failed and min(a["bound"] for a in failed) == pytest.approx(upper)
    # planning at that bound directly fails too
    assert not plan(scenario, "lcgp", e_bound=upper, max_orderings=3).success
    assert check_trajectories(r.scenario, r.trajectories).lc_violating_timesteps == 0


def test_the_a_bound_is_maximized_and_met(case1):
    r = plan(case1, "lcgp", a_bound="max")
    info = r.info["max_guarantee"]
    alpha = info["bound_reached"]["a"]
    assert r.success and alpha < 0 and r.scenario.constraints.a_bound == alpha
    assert r.scenario.constraints.e_bound == case1.constraints.e_bound  # E kept
    worst = max(
        np.trace(np.linalg.inv(fim_gtsam(x, case1.anchors, case1.sensing_radius, case1.noise)))
        for x in np.transpose(r.trajectories, (1, 0, 2))
    )
    assert -worst >= alpha
    assert check_trajectories(r.scenario, r.trajectories).lc_violating_timesteps == 0


def test_both_bounds_maximize_e_first_then_a(case1, case1_max):
    r = plan(case1, "lcgp", e_bound="max", a_bound="max")
    info = r.info["max_guarantee"]
    assert info["searched"] == ["e", "a"]
    assert info["bound_reached"]["e"] == case1_max.info["max_guarantee"]["bound_reached"]["e"]
    c = r.scenario.constraints
    assert c.e_bound == info["bound_reached"]["e"] and c.a_bound == info["bound_reached"]["a"]
    assert check_trajectories(r.scenario, r.trajectories).lc_violating_timesteps == 0


def test_the_time_limit_covers_the_whole_search(case1):
    r = plan(case1, "lcgp", e_bound="max", time_limit=0.0)
    assert not r.success
    assert r.info["max_guarantee"]["stop_reason"] == "time limit"


def test_a_numeric_e_bound_overrides_the_scenarios(case1):
    default = plan(case1, "lcgp")
    assert float(default.lambda_min.min()) < 1.0
    r = plan(case1, "lcgp", e_bound=1.0)
    assert r.success and r.scenario.constraints.e_bound == 1.0
    assert _min_lambda(case1, r.trajectories) >= 1.0
    assert r.info["options"]["e_bound"] == 1.0


def test_bound_options_are_checked_and_listed(case1):
    with pytest.raises(InputError, match="e_bound: must be a number or 'max'"):
        plan(case1, "lcgp", e_bound="maximal")
    with pytest.raises(InputError, match="distance_budget: must be a number >= 1"):
        plan(case1, "lcgp", e_bound="max", distance_budget=0.9)
    with pytest.raises(InputError, match="e_bound: not an option of planner astar"):
        plan(case1, "astar", e_bound=1.0)
    doc = plan.__doc__
    assert all(name in doc for name in ("e_bound", "a_bound", "distance_budget", "bound_tolerance"))


def test_cli_beta_max_writes_the_reached_bound_and_the_crlb(tmp_path, capsys, case1):
    out = tmp_path / "plan"
    assert (
        main(["plan", "case1", "--beta", "max", "--distance-budget", "1.05", "--out", str(out)])
        == 0
    )
    assert "max guarantee: beta" in capsys.readouterr().out
    meta = json.loads((out / "plan.json").read_text())
    reached = meta["max_guarantee"]["bound_reached"]["e"]
    assert meta["options"]["e_bound"] == "max" and meta["options"]["distance_budget"] == 1.05
    assert meta["max_guarantee"]["stop_reason"] in (
        "infeasible above",
        "budget exceeded",
        "resolution reached",
    )
    # the folder's scenario carries the bound planned for, so `lcgp check` checks that one
    assert load_scenario(str(out / "scenario.yaml")).constraints.e_bound == reached
    assert main(["check", str(out)]) == 0
    # the predicted CRLB per timestep, against GTSAM's FIM
    from lcgp_gtsam.io.plan_dir import load_plan_dir

    scenario, traj, _ = load_plan_dir(out)
    assert len(meta["crlb"]) == traj.shape[1]
    for t in (0, traj.shape[1] // 2, traj.shape[1] - 1):
        F = fim_gtsam(traj[:, t], scenario.anchors, scenario.sensing_radius, scenario.noise)
        assert meta["crlb"][t] == pytest.approx(crlb(F, scenario.dimension), rel=1e-9)


def test_cli_bound_errors_name_the_flag(tmp_path, capsys):
    assert main(["plan", "case1", "--beta", "maxi", "--out", str(tmp_path / "p")]) == 2
    assert "--beta" in capsys.readouterr().err
    args = ["plan", "case1", "--planner", "astar", "--alpha", "-1", "--out", str(tmp_path / "q")]
    assert main(args) == 2
    assert "--alpha: not an option of planner astar" in capsys.readouterr().err


def test_crlb_is_null_in_json_where_the_fim_is_singular(case1):
    r = plan(case1, "astar")
    from lcgp_gtsam.io.plan_dir import plan_json

    d = plan_json(r)
    assert len(d["crlb"]) == r.num_timesteps
    for t, value in enumerate(d["crlb"]):
        x = r.trajectories[:, t]
        F = fim_gtsam(x, case1.anchors, case1.sensing_radius, case1.noise)
        singular = np.linalg.eigvalsh(F)[0] <= 0 or not math.isfinite(crlb(F, 2))
        assert (value is None) == singular or value == pytest.approx(crlb(F, 2), rel=1e-6)
    json.dumps(d)  # no inf or nan reaches the JSON
