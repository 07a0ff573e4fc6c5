"""Study grids (``lcgp study``): validation, expansion, numbers against the public API, and the
same table serially, on processes, on Dask and after a resume or an interruption."""

from __future__ import annotations

import dataclasses
import json
import math

import pandas as pd
import pytest
import yaml

from lcgp_gtsam import InputError, evaluate, load_scenario, plan
from lcgp_gtsam.cli.main import main
from lcgp_gtsam.planning.trajectory_check import check_trajectories
from lcgp_gtsam.study import TIME_COLUMNS, load_grid, parse_grid, run_study

#: Two plans (LCGP and A* on case 1 at beta = 0.5), two seeds each.
TINY = """
name: tiny
scenarios: [case1]
planners: [lcgp, astar]
settings:
  e_bound: 0.5
seeds: [0, 3]
trials: 2
"""


def _without_times(table: pd.DataFrame) -> pd.DataFrame:
    return table.drop(columns=list(TIME_COLUMNS)).reset_index(drop=True)


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "study"
    result = run_study(parse_grid(TINY), out)
    return out, result


# -- the grid file ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "field", "words"),
    [
        ("name: x\nscenarios: [case1]\nplanners: [lcgp]\ntrails: 3\n", "trails", "'trials'"),
        ("name: x\nscenarios: [case1]\nplanners: [lcpg]\n", "planners[0]", "'lcgp'"),
        ("name: x\nscenarios: [cas1]\nplanners: [lcgp]\n", "scenarios[0]", "'case1'"),
        ("scenarios: [case1]\nplanners: [lcgp]\n", "name", "missing"),
        (
            "name: x\nscenarios: [case1]\nplanners: [lcgp]\nsettings: {e_bund: [1]}\n",
            "settings.e_bund",
            "'e_bound'",
        ),
        (
            "name: x\nscenarios: [case1]\nplanners: [astar]\nsettings: {anchor_release: [1]}\n",
            "settings.anchor_release",
            "not a scenario setting",
        ),
        (
            "name: x\nscenarios: [case1]\nplanners: [lcgp]\nsettings: {e_bound: [0.1, -1]}\n",
            "settings.e_bound[1]",
            "at least 0",
        ),
        (
            "name: x\nscenarios: [case1]\nplanners: [lcgp]\nsettings: {search: [sweep, sipq]}\n",
            "settings.search[1]",
            "'sipp'",
        ),
        (
            "name: x\nscenarios: [case1]\nplanners: [lcgp]\nsettings: {seed: [1]}\n",
            "settings.seed",
            "plan_seed",
        ),
        ("name: x\nscenarios: [case1]\nplanners: [lcgp]\nseeds: [1, 1]\n", "seeds[1]", "twice"),
        ("name: x\nscenarios: [case1]\nplanners: [lcgp]\ninit: truht\n", "init", "'truth'"),
        ("name: x\nscenarios: [case1]\nplanners: [lcgp]\nseeds: 1000000\n", "seeds", "count"),
    ],
)
def test_grid_mistakes_name_the_field(text, field, words):
    with pytest.raises(InputError) as info:
        parse_grid(text)
    assert info.value.field == field
    assert words in info.value.problem


def test_a_scenario_error_names_the_grid_entry_and_the_scenario_field(tmp_path):
    anchors = "".join(f"  - {{start: [{k}, 1], goal: [{k}, 2], anchor: true}}\n" for k in (1, 2, 3))
    (tmp_path / "bad.yaml").write_text(
        "name: b\nbounds: {x: [0, 10], y: [0, 10]}\nrobots:\n"
        + anchors
        + "  - {start: [40, 4], goal: [3, 3]}\n"
    )
    grid = tmp_path / "grid.yaml"
    grid.write_text("name: x\nscenarios: [case1, bad.yaml]\nplanners: [lcgp]\n")
    with pytest.raises(InputError) as info:
        load_grid(grid)  # the path is relative to the grid's folder
    assert info.value.field == "scenarios[1]"
    assert "robots[3].start" in info.value.problem


def test_settings_are_axes_only_of_the_planners_that_take_them():
    grid = parse_grid(
        "name: x\nscenarios: [case1, case2]\nplanners: [lcgp, astar]\n"
        "settings: {e_bound: [0.1, 0.2, 0.3], anchor_release: [0, auto]}\nseeds: 2\n"
    )
    # lcgp: 2 scenarios x 3 bounds x 2 releases; astar (no anchor_release): 2 x 3
    assert len(grid.plans) == 12 + 6
    assert len(grid.points) == 2 * len(grid.plans)
    assert grid.seeds == (0, 1)
    astar = [p for p in grid.points if p.plan.planner == "astar"]
    assert all(dict(p.plan.settings).keys() == {"e_bound"} for p in astar)
    first = grid.points[0]
    assert first.plan.scenario.constraints.e_bound == 0.1
    assert dict(first.plan.options) == {"anchor_release": 0}
    assert len({p.fingerprint for p in grid.points}) == len(grid.points)
    assert len({p.id for p in grid.points}) == len(grid.points)


def test_fingerprints_follow_what_the_numbers_depend_on():
    base = parse_grid(TINY)
    more_trials = parse_grid(TINY.replace("trials: 2", "trials: 3"))
    renamed = parse_grid(TINY.replace("name: tiny", "name: other"))
    assert [p.fingerprint for p in base.points] == [p.fingerprint for p in renamed.points]
    assert not {p.fingerprint for p in base.points} & {p.fingerprint for p in more_trials.points}


def test_the_bundled_beta_sweep_loads_by_name():
    grid = load_grid("beta-sweep")
    assert grid.name == "beta-sweep"
    assert len(grid.points) == 3 * 2 * 3 * len(grid.seeds)


# -- the numbers ------------------------------------------------------------------------------


def test_rows_equal_the_public_api_run_by_hand(serial):
    out, _ = serial
    table = pd.read_csv(out / "study.csv")
    assert len(table) == 4 and list(table["planner"]) == ["lcgp", "lcgp", "astar", "astar"]
    assert list(table["seed"]) == [0, 3, 0, 3]
    scn = load_scenario("case1").with_changes(constraints={"e_bound": 0.5, "a_bound": None})
    for planner, motion in (("lcgp", "roadmap"), ("astar", "roadmap")):
        res = plan(scn, planner)
        rep = check_trajectories(scn, res.trajectories, motion)
        for seed in (0, 3):
            row = table[(table["planner"] == planner) & (table["seed"] == seed)].iloc[0]
            ev = evaluate(scn, res.trajectories, trials=2, seed=seed)
            assert row["success"] and row["e_bound"] == 0.5 and row["trials"] == 2
            assert row["ale_mean"] == pytest.approx(ev.summary["ale"]["mean"], rel=1e-8)
            assert row["mle_ci95_high"] == pytest.approx(ev.summary["mle"]["ci95_high"], rel=1e-8)
            assert row["availability_mean"] == pytest.approx(ev.summary["availability"]["mean"])
            assert row["lc_violating_timesteps"] == rep.lc_violating_timesteps
            assert row["ad_mean"] == pytest.approx(res.path_lengths().mean(), abs=1e-4)
            assert row["timesteps"] == res.num_timesteps
    # the unconstrained baseline is counted against the grid's bound, LCGP meets it
    lcgp, astar = table[table["planner"] == "lcgp"], table[table["planner"] == "astar"]
    assert (lcgp["lc_violating_timesteps"] == 0).all()
    assert (astar["lc_violating_timesteps"] > 0).all()
    assert (lcgp["min_lambda_min"] >= 0.5 - 1e-9).all()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["points"] == 4 and summary["plans"] == 2 and summary["computed_points"] == 4
    assert summary["grid_fingerprint"] == parse_grid(TINY).fingerprint
    assert summary["versions"]["lcgp_gtsam"] and summary["versions"]["gtsam"]
    assert sorted(p.name for p in (out / "points").iterdir()) == sorted(
        f"{p.id}.json" for p in parse_grid(TINY).points
    )


def test_processes_and_dask_give_the_same_table(serial, tmp_path):
    from dask.distributed import Client, LocalCluster

    out, _ = serial
    expected = _without_times(pd.read_csv(out / "study.csv"))
    grid = parse_grid(TINY)
    run_study(grid, tmp_path / "processes", workers=2)
    assert _without_times(pd.read_csv(tmp_path / "processes" / "study.csv")).equals(expected)
    with (
        LocalCluster(
            n_workers=1, processes=False, threads_per_worker=1, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        result = run_study(grid, tmp_path / "dask", dask=client)
    assert _without_times(result.table).equals(expected)
    assert _without_times(pd.read_csv(tmp_path / "dask" / "study.csv")).equals(expected)


# -- resuming, interrupting -------------------------------------------------------------------


def test_resume_reads_finished_points_back_and_recomputes_changed_ones(serial, tmp_path):
    import shutil

    out, _ = serial
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    before = pd.read_csv(copy / "study.csv")
    lost = parse_grid(TINY).points[1]
    (copy / "points" / f"{lost.id}.json").unlink()
    again = run_study(parse_grid(TINY), copy, resume=True)
    assert (again.computed_points, again.reused_points) == (1, 3)
    after = pd.read_csv(copy / "study.csv")
    # read-back rows are the stored ones, times included; the recomputed one differs at most
    # in its planning time
    keep = [k for k in range(4) if k != lost.index]
    pd.testing.assert_frame_equal(after.iloc[keep], before.iloc[keep])
    assert _without_times(after).equals(_without_times(before))

    # another number of trials: no point is reused, the old rows are not mixed in
    changed = parse_grid(TINY.replace("trials: 2", "trials: 3").replace("[0, 3]", "[0]"))
    result = run_study(changed, copy, resume=True)
    assert (result.computed_points, result.reused_points) == (2, 0)
    table = pd.read_csv(copy / "study.csv")
    assert list(table["trials"]) == [3, 3] and list(table["seed"]) == [0, 0]
    assert len(list((copy / "points").iterdir())) == 2


def test_points_stored_under_the_old_column_names_are_read_back_under_the_new(serial, tmp_path):
    import shutil

    from lcgp_gtsam.io.columns import RENAMED, RENAMED_IN_STUDY

    out, _ = serial
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    before = pd.read_csv(copy / "study.csv")
    back = {new: old for old, new in {**RENAMED, **RENAMED_IN_STUDY}.items()}
    for path in (copy / "points").iterdir():  # as an older version stored them
        data = json.loads(path.read_text())
        data["row"] = {back.get(k, k): v for k, v in data["row"].items()}
        assert "mle_m" in data["row"] and "availability" in data["row"]
        path.write_text(json.dumps(data))
    again = run_study(parse_grid(TINY), copy, resume=True)
    assert (again.computed_points, again.reused_points) == (0, 4)
    pd.testing.assert_frame_equal(pd.read_csv(copy / "study.csv"), before)


def test_an_interrupted_study_leaves_finished_points_and_resumes(tmp_path, monkeypatch):
    import lcgp_gtsam.study.runner as runner

    real = runner.run_plan_task
    calls = []

    def interrupted_second(task):
        calls.append(task)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(task)

    monkeypatch.setattr(runner, "run_plan_task", interrupted_second)
    out = tmp_path / "study"
    with pytest.raises(KeyboardInterrupt):
        run_study(parse_grid(TINY), out)
    monkeypatch.setattr(runner, "run_plan_task", real)
    # the first plan's two points are stored whole; no table, no lock, no temporary file
    assert sorted(p.name for p in out.iterdir()) == ["points"]
    stored = sorted(p.name for p in (out / "points").iterdir())
    assert stored == sorted(f"{p.id}.json" for p in parse_grid(TINY).points[:2])
    result = run_study(parse_grid(TINY), out, resume=True)
    assert (result.computed_points, result.reused_points) == (2, 2)
    assert len(result.table) == 4 and result.table["success"].all()


def test_a_folder_that_is_not_a_study_is_refused(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match=r"notes\.txt"):
        run_study(parse_grid(TINY), tmp_path)
    assert (tmp_path / "notes.txt").read_text() == "mine"


# -- the command line -------------------------------------------------------------------------


def test_cli_runs_a_grid_file_and_reports_mistakes_in_one_line(tmp_path, capsys):
    grid = tmp_path / "g.yaml"
    grid.write_text(TINY.replace("planners: [lcgp, astar]", "planners: [astar]"))
    assert main(["study", str(grid), "--out", str(tmp_path / "o"), "-q"]) == 0
    out, err = capsys.readouterr()
    assert "2 points (2 planned, 2 computed, 0 reused)" in out and err == ""
    table = pd.read_csv(tmp_path / "o" / "study.csv")
    assert list(table["planner"]) == ["astar", "astar"]
    assert (tmp_path / "o" / "grid.yaml").read_text() == grid.read_text()
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["command"][:2] == ["lcgp", "study"] or summary["command"][0] == "lcgp"

    grid.write_text("name: x\nscenarios: [case1]\nplanners: [lcgp]\nsettings: {beta: [1]}\n")
    assert main(["study", str(grid), "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: settings.beta: not a scenario setting") and err.count("\n") == 1
    assert main(["study", "nothing.yaml", "--out", str(tmp_path / "bad")]) == 2
    assert "no such grid file" in capsys.readouterr().err
    assert main(["study", str(grid), "--out", str(tmp_path / "bad"), "--workers", "0"]) == 2
    assert "--workers" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_failed_plans_are_rows_without_metrics(tmp_path):
    # 1 ordering and a bound nobody meets: LCGP fails, its row says why
    grid = parse_grid(
        "name: f\nscenarios: [case1]\nplanners: [lcgp]\n"
        "settings: {e_bound: 50.0, max_orderings: 1}\ntrials: 2\n"
    )
    table = run_study(grid, tmp_path / "f").table
    row = table.iloc[0]
    assert not row["success"] and row["reason"]
    assert math.isnan(row["ale_mean"]) and row["trials"] == 0 and row["max_orderings"] == 1


def test_a_noise_sigma_setting_keeps_the_scenarios_other_noise_fields(tmp_path):
    data = load_scenario("case1").to_dict()
    data["noise"] = {"model": "gaussian", "sigma": 0.25, "bias": 0.3, "outliers": {"rate": 0.05}}
    (tmp_path / "noisy.yaml").write_text(yaml.safe_dump(data))
    grid = tmp_path / "grid.yaml"
    grid.write_text(
        "name: x\nscenarios: [noisy.yaml]\nplanners: [lcgp]\nsettings: {noise_sigma: [0.1, 0.4]}\n"
    )
    noises = [p.scenario.noise for p in load_grid(grid).plans]
    original = load_scenario(tmp_path / "noisy.yaml").noise
    assert noises == [dataclasses.replace(original, sigma=s) for s in (0.1, 0.4)]
    assert [(n.bias, n.outlier_rate) for n in noises] == [(0.3, 0.05), (0.3, 0.05)]
