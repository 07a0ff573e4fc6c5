"""An execution of a risk-bounded plan is, by default, the team the plan's certificate assumes;
set otherwise, it is told that the certificate does not cover it."""

from __future__ import annotations

import json
import warnings

import pytest

from lcgp_gtsam import execute, load_scenario, plan
from lcgp_gtsam.cli.main import main
from lcgp_gtsam.execution.planned_team import planned_team, team_departures


def test_the_planned_team_is_read_from_a_risk_block_by_hand():
    risk = {
        "delta": 0.01,
        "estimator": "snapshot",
        "odometry_sigma": None,
        "controller": "tracking",
        "gain": 0.25,
        "motion_noise": 0.05,
    }
    assert planned_team(risk) == {
        "estimator": "snapshot",
        "controller": "tracking",
        "gain": 0.25,
        "motion_noise": 0.05,
    }
    # an iSAM2 team's odometry counts; a waypoint team has no gain
    isam = {**risk, "estimator": "isam2", "odometry_sigma": 0.1, "controller": "waypoint"}
    assert planned_team(isam) == {
        "estimator": "isam2",
        "odometry_sigma": 0.1,
        "controller": "waypoint",
        "motion_noise": 0.05,
    }
    assert planned_team(None) == {} and planned_team({"delta": True}) == {}
    team = planned_team(risk)
    assert team_departures(team, {"controller": "tracking", "gain": 0.25}) == []
    assert team_departures(team, {"estimator": None, "motion_noise": 0.05}) == []
    assert team_departures(team, {"controller": "waypoint", "motion_noise": 0.1}) == [
        "controller 'tracking' -> 'waypoint'",
        "motion_noise 0.05 -> 0.1",
    ]


@pytest.fixture(scope="module")
def risk_plan():
    scn = load_scenario("case1")
    res = plan(scn, "lcgp", risk=0.01, controller="tracking")
    assert res.success, res.reason
    return scn, res


def test_execute_of_a_risk_plan_defaults_to_its_team_and_warns_when_told_otherwise(risk_plan):
    scn, res = risk_plan
    assumed = res.info["risk"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the team the plan assumes: no warning
        ex = execute(scn, res, runs=2, seed=3)
    cfg = ex.summary["settings"]
    assert cfg["controller"] == assumed["controller"] == "tracking"
    assert cfg["estimator"] == assumed["estimator"]
    assert cfg["gain"] == pytest.approx(assumed["gain"])
    assert cfg["motion_noise"] == pytest.approx(assumed["motion_noise"])
    with pytest.warns(UserWarning, match=r"certificate .*controller 'tracking' -> 'waypoint'"):
        other = execute(scn, res, runs=2, seed=3, controller="waypoint")
    assert other.summary["settings"]["controller"] == "waypoint"
    # a plan without a risk bound: the plain defaults, no warning
    plain = plan(scn, "lcgp")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        base = execute(scn, plain, runs=1)
    assert base.summary["settings"]["controller"] == "waypoint"
    assert base.summary["settings"]["estimator"] == "snapshot"


def test_lcgp_execute_of_a_risk_plan_folder_uses_the_team_in_its_plan_json(
    risk_plan, tmp_path, capsys
):
    plan_dir = tmp_path / "plan"
    cmd = ["plan", "case1", "--risk", "0.01", "-O", "controller=tracking", "--out", str(plan_dir)]
    assert main(["-q", *cmd]) == 0
    assumed = json.loads((plan_dir / "plan.json").read_text())["risk"]
    out = tmp_path / "run"
    assert main(["-q", "execute", str(plan_dir), "--runs", "2", "--out", str(out)]) == 0
    cfg = json.loads((out / "summary.json").read_text())["settings"]
    assert (cfg["controller"], cfg["estimator"]) == ("tracking", assumed["estimator"])
    assert cfg["gain"] == pytest.approx(assumed["gain"])
    capsys.readouterr()
    other = tmp_path / "other"
    args = ["execute", str(plan_dir), "--runs", "2", "--motion-noise", "0.1", "--out", str(other)]
    assert main(args) == 0
    assert "motion_noise 0.05 -> 0.1" in capsys.readouterr().err
