"""``lcgp reproduce`` end to end on one small case: structure and consistency of the outputs."""

from __future__ import annotations

import json
import os

import pandas as pd
import pytest

from lcgp_gtsam.cli.main import main
from lcgp_gtsam.io.plan_dir import load_plan_dir
from lcgp_gtsam.report.paper_reproduction import paper_table


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One run from a folder without the repository's data/ (the cases are the bundled ones)."""
    out = tmp_path_factory.mktemp("reproduce")
    elsewhere = tmp_path_factory.mktemp("elsewhere")
    here = os.getcwd()
    os.chdir(elsewhere)
    try:
        code = main(
            [
                "reproduce",
                "--out",
                str(out),
                "--cases",
                "1",
                "--trials",
                "4",
                "--planners",
                "lcgp,astar,potential-field",
                "--tradeoff-bounds",
                "0,0.25",
                "--no-figures",
            ]
        )
    finally:
        os.chdir(here)
    assert code == 0
    return out


def test_tables_use_the_documented_column_names(run, undocumented_columns):
    table = pd.read_csv(run / "table1.csv")
    assert undocumented_columns(table.columns, study=True) == []
    tradeoff = pd.read_csv(run / "tradeoff.csv")
    assert undocumented_columns(tradeoff.columns) == []
    assert list(tradeoff["trials"]) == [4, 4]


def test_table_structure(run):
    table = pd.read_csv(run / "table1.csv")
    assert list(table["planner"]) == ["lcgp", "astar", "potential-field"]
    for col in (
        "planning_time_s",
        "orderings",
        "ale_mean",
        "mle_mean",
        "ad_mean",
        "ale_ci95_low",
        "mle_ci95_high",
        "lc_violating_timesteps",
        "unlocalizable_timesteps",
        "crlb_mean",
        "variant_ale_mean",
        "paper_ale_mean",
        "paper_mle_mean",
        "paper_ad_mean",
    ):
        assert col in table.columns, col
    md = (run / "table1.md").read_text()
    assert md.count("\n") == 2 + len(table)
    lcgp = table[table["planner"] == "lcgp"].iloc[0]
    assert lcgp["lc_violating_timesteps"] == 0
    assert (
        lcgp["paper_ale_mean"]
        == paper_table().query("case == 1 and planner == 'lcgp'")["ale_m"].iloc[0]
    )


def test_numbers_trace_to_the_per_case_files(run):
    table = pd.read_csv(run / "table1.csv").set_index("planner")
    for planner in ("lcgp", "astar"):
        d = run / "case1" / planner
        scn, traj, meta = load_plan_dir(d)
        summary = json.loads((d / "evaluation" / "summary.json").read_text())
        row = table.loc[planner]
        assert traj.shape[:2] == (len(scn.robots), row["timesteps"])
        assert row["ale_mean"] == pytest.approx(summary["ale"]["mean"])
        assert row["mle_mean"] == pytest.approx(summary["mle"]["mean"])
        assert row["ale_ci95_low"] == pytest.approx(summary["ale"]["ci95_low"])
        assert row["ad_mean"] == pytest.approx(meta["mean_path_length_m"], abs=1e-4)
        assert row["planning_time_s"] == pytest.approx(meta["timing_s"]["total"], abs=1e-3)
        assert row["orderings"] == meta["orderings_tried"]
        assert summary["trials"] == 4 and row["trials"] == 4
        paper = json.loads((d / "evaluation-paper" / "summary.json").read_text())
        assert row["variant_ale_mean"] == pytest.approx(paper["ale"]["mean"])
        assert "violating timesteps" in (d / "check.txt").read_text()


def test_tradeoff_file(run):
    tradeoff = pd.read_csv(run / "tradeoff.csv")
    assert list(tradeoff["bound"]) == [0.0, 0.25]
    assert tradeoff["success"].all()
    # bound 0 is the unconstrained roadmap plan; a positive bound is met at every timestep
    assert (tradeoff["min_lambda_min"].iloc[1]) >= 0.25 - 1e-9
    meta = json.loads((run / "tradeoff" / "beta-0.25" / "plan.json").read_text())
    assert meta["planner"] == "lcgp" and meta["options"]["order"] == "auto"
    assert not (run / "sweep.csv").exists()


def test_figures_in_the_paper_style_from_a_resumed_run(run, tmp_path, capsys, svg_figure):
    """--resume reuses every plan and evaluation; --style paper draws every figure a column
    (or, with several panels, two columns) wide in serif fonts, with its axis labels and its
    legend (read back from SVG, which keeps text as text); the animation stays a GIF."""
    import shutil

    from PIL import Image

    out = tmp_path / "again"
    shutil.copytree(run, out)
    argv = ["reproduce", "--out", str(out), "--cases", "1", "--trials", "4"]
    argv += ["--planners", "lcgp,astar,potential-field", "--tradeoff-bounds", "0,0.25"]
    argv += ["--resume", "--style", "paper", "--format", "svg", "-q"]
    assert main(argv) == 0, capsys.readouterr().err
    planners = ["LCGP", "A*", "Potential field"]
    ci = "95% CI of the mean, N = 4 trials"
    bound = "E-optimality bound β (1/m²)"
    # file: (width in inches, the axis labels in panel order, legend entries)
    expected = {
        "snapshots_case1.svg": (
            7.16,
            ["x (m)", "y (m)"] + ["x (m)", ""] * 4,
            ["anchors", "path so far", "goal", "range (LC holds)"],
        ),
        "mle_by_case.svg": (3.5, ["", "max localization error (m)"], [*planners, ci]),
        "lambda_min_case1.svg": (
            3.5,
            ["timestep t", "λmin(F) (1/m²)"],
            [*planners, "LC bound β = 0.25"],
        ),
        "tradeoff_case1.svg": (
            7.16,
            [bound, "max localization error (m)", bound, "mean distance travelled (m)"],
            ["LCGP", "A* (no LC)", ci],
        ),
    }
    names = sorted(p.name for p in (out / "figures").iterdir())
    assert names == sorted([*expected, "lcgp_case1.gif"])
    for name, (width, labels, legend) in expected.items():
        fig = svg_figure(out / "figures" / name)
        assert fig.width_in == pytest.approx(width, abs=0.01), name
        assert fig.fonts == {"DejaVu Serif"}, (name, fig.fonts)
        assert fig.axis_labels == labels, name
        for entry in legend:
            assert any(e.startswith(entry) for e in fig.legend), (name, entry, fig.legend)
    with Image.open(out / "figures" / "lcgp_case1.gif") as gif:
        assert gif.size == (960, 720) and gif.n_frames > 1
    pd.testing.assert_frame_equal(
        pd.read_csv(out / "table1.csv").drop(columns="planning_time_s"),
        pd.read_csv(run / "table1.csv").drop(columns="planning_time_s"),
    )


def test_rows_record_the_default_rules(run):
    """Without --order/--anchor-release/--paper-rules every planner ran with its defaults:
    auto order (and auto anchor release for LCGP), as plan() with no options."""
    for planner in ("lcgp", "astar"):
        meta = json.loads((run / "case1" / planner / "plan.json").read_text())
        assert meta["rules"] == "default" and meta["options"]["order"] == "auto"
    lcgp = json.loads((run / "case1" / "lcgp" / "plan.json").read_text())
    assert lcgp["options"]["anchor_release"] == "auto"
    field = json.loads((run / "case1" / "potential-field" / "plan.json").read_text())
    assert "order" not in field["options"]


def test_bad_arguments_exit_2(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--cases", "9"]) == 2
    assert "--cases" in capsys.readouterr().err
    assert main(["reproduce", "--out", str(tmp_path), "--planners", "dijkstra"]) == 2
    assert "--planners: unknown planner 'dijkstra'" in capsys.readouterr().err
    assert main(["reproduce", "--out", str(tmp_path), "--anchor-release", "soon"]) == 2
    assert "--anchor-release" in capsys.readouterr().err


def test_resume_reuses_plans_and_gives_the_same_table(run, tmp_path, capsys):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(run, copy)
    before = pd.read_csv(copy / "table1.csv")
    # simulate an interruption: one evaluation lost its chunks and summary
    shutil.rmtree(copy / "case1" / "astar" / "evaluation")
    code = main(
        [
            "reproduce",
            "--out",
            str(copy),
            "--cases",
            "1",
            "--trials",
            "4",
            "--planners",
            "lcgp,astar,potential-field",
            "--sweep-bounds",  # the old name of --tradeoff-bounds still works, with a warning
            "",
            "--no-figures",
            "--resume",
        ]
    )
    assert code == 0
    assert "--sweep-bounds is deprecated" in capsys.readouterr().err
    after = pd.read_csv(copy / "table1.csv")
    pd.testing.assert_frame_equal(before, after)


def test_table_time_is_the_same_from_a_fresh_and_a_reloaded_plan(tmp_path, case_files):
    """A resumed run reads plan.json (timings at 6 decimals): the table must not change by a
    double rounding (0.12344999 -> 0.1234 directly, 0.12345 -> 0.1235 through the file)."""
    from lcgp_gtsam.io.plan_dir import load_plan_result, write_plan
    from lcgp_gtsam.model.scenario import load_scenario
    from lcgp_gtsam.planning import plan
    from lcgp_gtsam.planning.trajectory_check import check_trajectories
    from lcgp_gtsam.report.paper_reproduction import _row

    scn = load_scenario(case_files[1])
    res = plan(scn, "astar")
    res.timing["total"] = 0.12344999
    write_plan(tmp_path / "p", res, None)
    again = load_plan_result(tmp_path / "p")
    rep = check_trajectories(scn, res.trajectories, "roadmap")
    rows = [_row(1, scn, "astar", r, rep, None, None) for r in (res, again)]
    assert rows[0]["planning_time_s"] == rows[1]["planning_time_s"] == 0.1235


def test_paper_rules_and_explicit_overrides_reach_every_planner(tmp_path):
    """--paper-rules plans with file order and free anchors; --anchor-release still wins."""
    out = tmp_path / "paper"
    argv = ["reproduce", "--out", str(out), "--cases", "1", "--trials", "0", "--no-figures"]
    argv += ["--planners", "lcgp,astar", "--tradeoff-bounds", "", "--paper-rules"]
    assert main([*argv, "--anchor-release", "2"]) == 0
    lcgp = json.loads((out / "case1" / "lcgp" / "plan.json").read_text())
    astar = json.loads((out / "case1" / "astar" / "plan.json").read_text())
    assert lcgp["rules"] == astar["rules"] == "paper"
    assert lcgp["options"]["order"] == astar["options"]["order"] == "file"
    assert lcgp["options"]["anchor_release"] == 2
    assert lcgp["orderings"][0]["order"] == [r["name"] for r in lcgp["robots"]]


def test_dask_gives_the_table_of_a_local_run(tmp_path):
    """Plans, trials and the trade-off on a Dask cluster: the same table1.csv and tradeoff.csv
    as a local run, planning times aside."""
    from collections import Counter

    from dask.distributed import Client, LocalCluster, get_task_stream

    argv = ["reproduce", "--cases", "1", "--trials", "2", "--planners", "lcgp,astar", "-q"]
    argv += ["--paper-trials", "0", "--no-figures", "--tradeoff-bounds", "0.25"]
    assert main([*argv, "--out", str(tmp_path / "local")]) == 0
    with (
        LocalCluster(
            n_workers=1, processes=False, threads_per_worker=1, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
        get_task_stream(client) as stream,
    ):
        address = cluster.scheduler_address
        assert main([*argv, "--out", str(tmp_path / "dask"), "--dask", address]) == 0
    ran = Counter(str(task["key"]).split("-")[0] for task in stream.data)
    # the two plans and the trade-off's plan ran on the cluster, and the trials too
    assert ran["plan_job"] == 3 and ran["_dask_chunk"] >= 3
    for name in ("table1.csv", "tradeoff.csv"):
        local = pd.read_csv(tmp_path / "local" / name)
        dask = pd.read_csv(tmp_path / "dask" / name)
        assert len(local) == (2 if name == "table1.csv" else 1)
        pd.testing.assert_frame_equal(
            local.drop(columns="planning_time_s"), dask.drop(columns="planning_time_s")
        )


def test_an_unreachable_scheduler_is_one_error_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("LCGP_DASK_TIMEOUT", "0.5")
    argv = ["reproduce", "--out", str(tmp_path), "--cases", "1", "--planners", "astar"]
    assert main([*argv, "--no-figures", "--dask", "tcp://127.0.0.1:1"]) == 2
    err = capsys.readouterr().err
    assert (
        err.startswith("error: --dask: cannot connect to tcp://127.0.0.1:1")
        and err.count("\n") == 1
    )
    assert not (tmp_path / "case1").exists()  # nothing planned before the cluster was there
