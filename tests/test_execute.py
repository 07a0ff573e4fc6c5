"""Closed-loop execution: ``execute``, the execution folder, ``lcgp execute`` and its figures.

A small hand-made scenario (three corner anchors, two robots on straight-line plans) keeps
every test at a fraction of a second per run; GTSAM is the oracle for the LC and for the
compiled snapshot solver.
"""

from __future__ import annotations

import dataclasses
import json
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from lcgp_gtsam import ExecutionResult, execute, fim_gtsam, plan
from lcgp_gtsam.cli.main import main
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.execution.closed_loop import ExecutionSetup, run_chunk
from lcgp_gtsam.io.execution_dir import (
    CHUNK_DIR,
    SUMMARY,
    TABLES,
    execute_into,
    read_execution,
)
from lcgp_gtsam.io.plan_dir import write_trajectories
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.report.execution_figure import execution_figure

T = 7


def tiny_scenario(sigma: float = 0.25, obstacle: tuple[float, float, float] = (5, 8, 0.5)):
    return Scenario.from_dict(
        {
            "name": "tiny",
            "dimension": 2,
            "bounds": {"x": [0, 10], "y": [0, 10]},
            "obstacles": [{"circle": {"center": list(obstacle[:2]), "radius": obstacle[2]}}],
            "robots": [
                {"name": "a0", "start": [1, 1], "goal": [1, 1], "anchor": True},
                {"name": "a1", "start": [9, 1], "goal": [9, 1], "anchor": True},
                {"name": "a2", "start": [1, 9], "goal": [1, 9], "anchor": True},
                {"name": "r3", "start": [2, 5], "goal": [8, 5]},
                {"name": "r4", "start": [8, 3], "goal": [2, 3]},
            ],
            "sensing_radius": 20.0,
            "noise": {"model": "gaussian", "sigma": sigma},
            "constraints": {"e_optimality": 0.25},
            "robot_radius": 0.2,
            "roadmap": {"samples": 300, "max_edge": 2.0, "neighbors": 9},
        }
    )


def safe_plan() -> np.ndarray:
    """r3 along y = 5 to the right, r4 along y = 3 to the left, 1 m per step; anchors wait."""
    t = np.arange(T, dtype=float)
    traj = np.zeros((5, T, 2))
    for i, p in enumerate([(1, 1), (9, 1), (1, 9)]):
        traj[i] = p
    traj[3, :, 0], traj[3, :, 1] = 2 + t, 5
    traj[4, :, 0], traj[4, :, 1] = 8 - t, 3
    return traj


def crossing_plan() -> np.ndarray:
    """r4 goes up x = 5 and meets r3 at (5, 5) at t = 3."""
    traj = safe_plan()
    traj[4, :, 0], traj[4, :, 1] = 5, 2 + np.arange(T)
    return traj


def crossing_scenario() -> Scenario:
    """The tiny scenario with r4's goal at the end of the crossing plan and a disc of radius
    0.3 at (7, 5) on r3's line."""
    sc = tiny_scenario(sigma=1e-4, obstacle=(7, 5, 0.3))
    robots = list(sc.robots)
    robots[4] = dataclasses.replace(robots[4], start=(5.0, 2.0), goal=(5.0, 8.0))
    return dataclasses.replace(sc, robots=tuple(robots))


def test_noise_free_execution_follows_the_plan_without_events():
    sc = tiny_scenario(sigma=1e-4)
    plan = safe_plan()
    for estimator in ("snapshot", "isam2"):
        res = execute(sc, plan, runs=2, motion_noise=0.0, estimator=estimator, odometry_sigma=1e-4)
        assert isinstance(res, ExecutionResult)
        for rec in res.records:
            np.testing.assert_allclose(rec.true, np.transpose(plan, (1, 0, 2)), atol=1e-3)
        assert res.events.empty
        assert res.runs["safe"].all()
        assert (res.runs["goal_error_max"] < 1e-3).all()
        assert (res.runs["ale"] < 1e-3).all()
        assert res.summary["safe_runs"] == 1.0


def test_lc_is_measured_at_the_true_positions_against_gtsam():
    sc = tiny_scenario()
    res = execute(sc, safe_plan(), runs=2, seed=3, motion_noise=0.2)
    for rec in res.records:
        rows = res.timesteps[res.timesteps["run"] == rec.run]
        for t in range(rec.timesteps):
            fim = fim_gtsam(rec.true[t], sc.anchors, sc.sensing_radius, sc.noise)
            expected = np.linalg.eigvalsh(fim)[0]
            assert rows["lambda_min"].iloc[t] == pytest.approx(expected, rel=1e-9)
            assert bool(rows["lc_ok"].iloc[t]) == (expected >= sc.constraints.e_bound)
        # the executed tracks are the true ones, not the plan
        assert np.abs(rec.true - rec.planned).max() > 0.05


def test_crossing_and_obstacle_give_the_expected_events():
    sc = crossing_scenario()
    res = execute(sc, crossing_plan(), runs=1, motion_noise=0.0)
    ev = res.events
    got = sorted(zip(ev["t"], ev["kind"], ev["robots"], strict=True))
    # r3 and r4 meet at (5, 5) at t = 3: the steps 2 -> 3 and 3 -> 4 pass closer than 2r;
    # r3's steps 4 -> 5 and 5 -> 6 pass within r of the disc at (7, 5) (x in [6.5, 7.5]
    # along its line); the LC holds throughout (sigma 1e-4: a very stiff network)
    assert got == [
        (2, "collision", "r3 r4"),
        (3, "collision", "r3 r4"),
        (4, "intrusion", "r3"),
        (5, "intrusion", "r3"),
    ]
    depth = dict(zip(zip(ev["t"], ev["kind"], strict=True), ev["depth"], strict=True))
    assert depth[(2, "collision")] == pytest.approx(0.4, abs=1e-3)
    assert depth[(4, "intrusion")] == pytest.approx(0.2 + 0.3, abs=1e-3)  # through the centre
    row = res.runs.iloc[0]
    assert (row["collisions"], row["intrusions"], row["safe"]) == (2, 2, False)
    assert row["lc_violating_fraction"] == 0.0
    assert row["min_clearance"] == pytest.approx(-0.3, abs=1e-3)


def test_lc_violations_are_events():
    sc = tiny_scenario(sigma=3.0)  # a weak network: lambda_min below 0.25 somewhere
    res = execute(sc, safe_plan(), runs=1, motion_noise=0.0)
    ts = res.timesteps
    bad = ts[~ts["lc_ok"]]
    assert len(bad)
    lc = res.events[res.events["kind"] == "lc"]
    assert list(lc["t"]) == list(bad["t"])
    np.testing.assert_allclose(lc["depth"], 0.25 - bad["lambda_min"].to_numpy())


def test_compiled_snapshot_solver_matches_gtsam():
    sc = tiny_scenario()
    setup = ExecutionSetup(
        scenario=sc,
        plan=safe_plan(),
        estimator="snapshot",
        odometry_sigma=0.1,
        motion_noise=0.05,
        controller="waypoint",
        range_model=None,
        batched=True,
        obstacles=None,
        max_step=2.0,
    )
    seeds = np.random.SeedSequence(5).spawn(3)
    fast = run_chunk(setup, [0, 1, 2], seeds)
    ref = run_chunk(dataclasses.replace(setup, batched=False), [0, 1, 2], seeds)
    for a, b in zip(fast, ref, strict=True):
        np.testing.assert_array_equal(a.localized, b.localized)
        np.testing.assert_allclose(a.belief, b.belief, atol=1e-6)
        np.testing.assert_allclose(a.true, b.true, atol=1e-6)


def test_tables_do_not_depend_on_workers_and_seeds_differ_per_run():
    sc = tiny_scenario()
    one = execute(sc, safe_plan(), runs=4, seed=1, chunk_runs=1)
    two = execute(sc, safe_plan(), runs=4, seed=1, chunk_runs=1, workers=2)
    for name in ("runs", "timesteps", "events", "executed"):
        pd.testing.assert_frame_equal(getattr(one, name), getattr(two, name))
    x = one.executed
    r0 = x[x["run"] == 0]["x"].to_numpy()
    r1 = x[x["run"] == 1]["x"].to_numpy()
    assert not np.allclose(r0, r1)
    # run k depends on (seed, k) alone, not on how many runs there are
    fewer = execute(sc, safe_plan(), runs=2, seed=1)
    pd.testing.assert_frame_equal(fewer.runs, one.runs.iloc[:2])


def test_resume_after_part_of_the_runs_gives_identical_files(tmp_path):
    sc = tiny_scenario()
    out = tmp_path / "ex"
    first = execute_into(out, sc, safe_plan(), runs=4, seed=2, chunk_runs=1)
    assert first.computed_runs == 4
    files = {name: (out / name).read_bytes() for name in (*TABLES, SUMMARY)}
    for name in (*TABLES, SUMMARY):
        (out / name).unlink()
    for chunk in sorted((out / CHUNK_DIR).glob("runs-00000[23]-*.npz")):
        chunk.unlink()
    again = execute_into(out, sc, safe_plan(), runs=4, seed=2, chunk_runs=1, resume=True)
    assert again.computed_runs == 2
    for name, data in files.items():
        assert (out / name).read_bytes() == data, name
    summary = json.loads((out / SUMMARY).read_text())
    assert summary["kind"] == "lcgp-execution" and summary["schema_version"] == 1
    assert summary["settings"]["seed"] == 2 and summary["plan_fingerprint"]
    # other settings are refused, not mixed
    with pytest.raises(InputError, match="different execution"):
        execute_into(out, sc, safe_plan(), runs=4, seed=3, chunk_runs=1, resume=True)


def test_replanning_every_k_and_a_failing_replan_keeps_the_plan():
    sc = tiny_scenario(sigma=1e-4)
    res = execute(sc, safe_plan(), runs=1, motion_noise=0.0, replan_every=3, planner="lcgp")
    rp = res.replans
    assert list(zip(rp["t"], rp["trigger"], rp["success"], strict=True)) == [(3, "every", True)]
    assert res.runs["goal_error_max"].iloc[0] < 1e-3
    failed = execute(
        sc,
        safe_plan(),
        runs=1,
        motion_noise=0.0,
        replan_every=3,
        planner="lcgp",
        planner_options={"e_bound": 1e12},  # lambda_min is about 1e8 here
    )
    assert list(failed.replans["success"]) == [False]
    assert failed.replans["reason"].iloc[0]
    np.testing.assert_allclose(
        failed.records[0].true, np.transpose(safe_plan(), (1, 0, 2)), atol=1e-3
    )
    calm = execute(sc, safe_plan(), runs=1, motion_noise=0.0, replan_on_deviation=0.5)
    assert calm.replans.empty


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"runs": 0}, "runs"),
        ({"motion_noise": -0.1}, "motion_noise"),
        ({"motion_noise": float("nan")}, "motion_noise"),
        ({"odometry_sigma": 0.0}, "odometry_sigma"),
        ({"estimator": "kalman"}, "estimator"),
        ({"replan_on_deviation": float("inf")}, "replan_on_deviation"),
        ({"replan_every": 0}, "replan_every"),
        ({"controller": "pid"}, "controller"),
        ({"controller": "tracking", "gain": 0.0}, "gain"),
        ({"controller": "tracking", "gain": 1.2}, "gain"),
        ({"controller": "waypoint", "gain": 0.5}, "gain"),
        ({"estimator": "isam2", "isam2_window": 0}, "isam2_window"),
        ({"estimator": "isam2", "isam2_window": 2.5}, "isam2_window"),
    ],
)
def test_bad_arguments_are_input_errors(kwargs, field):
    with pytest.raises(InputError) as err:
        execute(tiny_scenario(), safe_plan(), **kwargs)
    assert err.value.field == field


def _plan_dir(path: Path) -> Path:
    sc = tiny_scenario()
    path.mkdir()
    (path / "scenario.yaml").write_text(sc.to_yaml())
    write_trajectories(path / "trajectories.csv", sc.robot_names, safe_plan())
    return path


@pytest.mark.parametrize(
    "extra",
    [
        ["--runs", "0"],
        ["--runs", "x"],
        ["--motion-noise", "-1"],
        ["--motion-noise", "nan"],
        ["--odometry-sigma", "inf"],
        ["--replan-every", "0"],
        ["--estimator", "kalman"],
        ["--controller", "pid"],
        ["--controller", "tracking", "--gain", "1.5"],
        ["--controller", "tracking", "--gain", "x"],
        ["--gain", "0.5"],
        ["--estimator", "isam2", "--isam2-window", "0"],
        ["--estimator", "isam2", "--isam2-window", "full"],
    ],
)
def test_cli_bad_values_get_one_error_line(tmp_path, capsys, extra):
    plan = _plan_dir(tmp_path / "plan")
    code = main(["execute", str(plan), "--out", str(tmp_path / "ex"), *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("error: ")


def test_cli_folders_of_other_kinds(tmp_path, capsys):
    plan = _plan_dir(tmp_path / "plan")
    assert main(["execute", str(tmp_path / "missing"), "--out", str(tmp_path / "o")]) == 2
    assert "no such folder" in capsys.readouterr().err
    # a plan folder as the output would be overwritten: refused
    assert main(["execute", str(plan), "--out", str(plan)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds 'trajectories.csv', which lcgp execute did not write" in err[0]
    out = tmp_path / "ex"
    assert main(["execute", str(plan), "--runs", "2", "--out", str(out), "-q"]) == 0
    capsys.readouterr()
    # an execution folder is not a plan
    assert main(["execute", str(out), "--out", str(tmp_path / "ex2")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "execution folder" in err[0]
    folder = read_execution(out)
    assert folder.run_ids() == [0, 1]
    assert list(folder.runs.columns[:3]) == ["run", "timesteps", "lc_violating_fraction"]


def test_plot_of_an_execution_folder(tmp_path, capsys):
    sc = crossing_scenario()
    out = tmp_path / "ex"
    res = execute_into(out, sc, crossing_plan(), runs=2, motion_noise=0.0)
    fig = execution_figure(sc, res.executed, res.events, run=1)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert {"planned", "executed (true)", "collision", "obstacle intrusion"} <= set(labels)
    assert main(["plot", str(out), "--run", "1"]) == 0
    png = out / "figures" / "execution_run1.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["plot", str(out), "--run", "5"]) == 2
    assert "no run 5" in capsys.readouterr().err
    gif = tmp_path / "run.gif"
    assert main(["animate", str(out), "-o", str(gif), "--run", "0", "--hold", "0"]) == 0
    assert gif.read_bytes()[:6] in (b"GIF89a", b"GIF87a")


def test_dask_cluster_gives_the_serial_tables():
    distributed = pytest.importorskip("dask.distributed")
    sc = tiny_scenario()
    serial = execute(sc, safe_plan(), runs=3, seed=4, chunk_runs=1)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        on_dask = execute(
            sc, safe_plan(), runs=3, seed=4, chunk_runs=1, dask=cluster.scheduler_address
        )
    for name in ("runs", "timesteps", "events", "executed"):
        pd.testing.assert_frame_equal(getattr(serial, name), getattr(on_dask, name))


def test_resume_keeps_the_replans_of_finished_runs(tmp_path):
    sc = tiny_scenario()
    out = tmp_path / "ex"
    kw = {"runs": 2, "seed": 1, "chunk_runs": 1, "replan_every": 3, "planner": "lcgp"}
    first = execute_into(out, sc, safe_plan(), **kw)
    runs_csv = (out / "runs.csv").read_bytes()
    (out / SUMMARY).unlink()
    next((out / CHUNK_DIR).glob("runs-000001-*.npz")).unlink()
    again = execute_into(out, sc, safe_plan(), resume=True, **kw)
    assert again.computed_runs == 1
    assert (out / "runs.csv").read_bytes() == runs_csv
    cols = ["run", "t", "trigger", "success", "reason"]
    pd.testing.assert_frame_equal(first.replans[cols], again.replans[cols])
    assert len(again.replans) == 2


@pytest.mark.parametrize(
    ("trajectories", "problem"),
    [
        (np.zeros((4, T, 2)), "expected shape"),
        (np.full((5, T, 2), np.nan), "NaN"),
        ("plan.csv", "expected"),
    ],
)
def test_bad_trajectories_are_input_errors(trajectories, problem):
    with pytest.raises(InputError, match=problem) as err:
        execute(tiny_scenario(), trajectories)
    assert err.value.field == "trajectories"


def test_replans_hold_the_anchors_only_for_what_is_left_of_the_plans_hold():
    """Anchors that travel 6 m, held 4 timesteps at the start: a replan at t = 4 from the
    planned positions arrives when the plan does, while a fresh plan from there, holding the
    anchors 4 timesteps again, arrives later."""
    sc = tiny_scenario(sigma=1e-4)
    robots = list(sc.robots)
    robots[0] = dataclasses.replace(robots[0], goal=(1.0, 7.0))
    robots[1] = dataclasses.replace(robots[1], goal=(9.0, 7.0))
    sc = dataclasses.replace(sc, robots=tuple(robots))
    planned = plan(sc, "lcgp", anchor_release=4)
    T = planned.trajectories.shape[1]
    res = execute(
        sc,
        planned,
        runs=1,
        motion_noise=0.0,
        replan_every=4,
        planner="lcgp",
        planner_options={"anchor_release": "auto"},
    )
    assert res.summary["settings"]["anchor_release"] == 4  # the plan's, from its info
    rp = res.replans
    assert list(rp["success"]) == [True, True]
    assert (rp["t"] + rp["timesteps"]).max() <= T  # no replan ends after the plan
    assert res.records[0].timesteps <= T
    start = planned.trajectories[:, 4]
    restarted = dataclasses.replace(
        sc,
        robots=tuple(
            dataclasses.replace(r, start=tuple(float(v) for v in start[i]))
            for i, r in enumerate(sc.robots)
        ),
    )
    fresh = plan(restarted, "lcgp", anchor_release=4)
    assert 4 + fresh.trajectories.shape[1] > T
    # without a planner or options, replans use the plan's own
    own = execute(sc, planned, runs=1, motion_noise=0.0, replan_every=4)
    cfg = own.summary["settings"]
    assert cfg["planner"] == "lcgp" and cfg["planner_options"] == planned.info["options"]
    assert cfg["planner_options"]["anchor_release"] == 4 and cfg["anchor_release"] == 4
    pd.testing.assert_frame_equal(own.runs, res.runs)


def _team_spy(seen: list[dict]):
    """A planner declaring the risk options that describe the executing team; it records
    what each call asked for and plans with LCGP's defaults."""
    from lcgp_gtsam.planning import PlannerSpec
    from lcgp_gtsam.planning.registry import OptionSpec

    def spy(scenario, **options):
        seen.append(options)
        return plan(scenario, "lcgp")

    options = (
        OptionSpec("risk", float, None, nullable=True),
        OptionSpec("pair_margin", str, "rss", ("rss", "sum")),
        OptionSpec("risk_estimator", str, "snapshot", ("snapshot", "isam2")),
        OptionSpec("odometry_sigma", float, 0.1),
        OptionSpec("controller", str, "waypoint", ("waypoint", "tracking")),
        OptionSpec("gain", float, None, nullable=True),
        OptionSpec("motion_noise", float, 0.05),
    )
    return PlannerSpec("team-spy", spy, "roadmap", prioritized=False, options=options)


@pytest.mark.parametrize("risk", [0.05, None])
def test_replans_of_a_risk_plan_describe_the_team_that_executes_it(risk):
    """A plan made with a risk bound for a waypoint team on snapshot estimates, executed by a
    tracking team on iSAM2 (0.2 m odometry, gain 0.5, motion noise 0.02 m): every replan keeps
    the bound and the margin option and plans for the executing team; without a risk bound
    the options stay as they were given."""
    from lcgp_gtsam.planning import register_planner, unregister_planner

    seen: list[dict] = []
    register_planner(_team_spy(seen))
    given = {
        "risk": risk,
        "pair_margin": "sum",
        "controller": "waypoint",
        "gain": None,
        "motion_noise": 0.05,
    }
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = execute(
                tiny_scenario(sigma=1e-4),
                safe_plan(),
                runs=1,
                motion_noise=0.02,
                estimator="isam2",
                odometry_sigma=0.2,
                controller="tracking",
                gain=0.5,
                replan_every=2,
                planner="team-spy",
                planner_options=given,
            )
    finally:
        unregister_planner("team-spy")
    assert len(seen) == len(res.replans) == 2  # t = 2, 4: replans while t < T - 1
    defaults = {"risk_estimator": "snapshot", "odometry_sigma": 0.1, "gain": None}
    if risk is None:
        recorded = given
    else:
        team = {"risk_estimator": "isam2", "odometry_sigma": 0.2, "controller": "tracking"}
        recorded = {**given, **team, "gain": 0.5, "motion_noise": 0.02}
    assert all(call == {**defaults, **recorded} for call in seen)
    assert res.summary["settings"]["planner_options"] == recorded
    messages = [str(w.message) for w in caught if "risk margins" in str(w.message)]
    if risk is None:
        assert messages == []
    else:  # the options the plan gave that the execution changes, named once
        assert len(messages) == 1
        assert "controller 'waypoint' -> 'tracking'" in messages[0]
        assert "motion_noise 0.05 -> 0.02" in messages[0]
        assert "gain" not in messages[0]  # left to the planner (None): nothing assumed


def test_risk_replans_take_the_start_sigma_of_the_estimates_from_the_planning_layer(
    monkeypatch,
):
    """A risk replan asks the planning layer's ``replan_options`` for its options from the
    scenario restarted at the estimates (the start's own error, ``start_sigma``) and plans
    with what it gives; a replan without a risk bound does not ask."""
    from lcgp_gtsam.planning import register_planner, risk, unregister_planner
    from lcgp_gtsam.planning.registry import OptionSpec

    asked: list[tuple[np.ndarray, np.ndarray]] = []

    def replan_options(options, scenario, belief):
        asked.append((scenario.starts.copy(), np.array(belief, dtype=float)))
        return {**options, "start_sigma": 0.1 * len(asked)}

    monkeypatch.setattr(risk, "replan_options", replan_options, raising=False)
    seen: list[dict] = []
    spec = _team_spy(seen)
    spec = dataclasses.replace(spec, options=(*spec.options, OptionSpec("start_sigma", float, 0.0)))
    register_planner(spec)
    try:
        runs = {}
        for bound in (0.05, None):
            runs[bound] = execute(
                tiny_scenario(sigma=1e-4),
                safe_plan(),
                runs=1,
                replan_every=2,
                planner="team-spy",
                planner_options={"risk": bound},
            )
    finally:
        unregister_planner("team-spy")
    assert [call["start_sigma"] for call in seen] == pytest.approx([0.1, 0.2, 0.0, 0.0])
    assert len(asked) == 2  # the two replans of the risk run, none of the other
    belief = runs[0.05].records[0].belief
    for (starts, at), t in zip(asked, (2, 4), strict=True):
        np.testing.assert_array_equal(starts, at)  # restarted at the estimates
        np.testing.assert_allclose(at, belief[t])  # the team's estimates at the replan
