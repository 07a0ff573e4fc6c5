"""Output folders are verified before they are written, read or shown: a folder holding what a
command did not write is refused in one line (``--force`` overrides), figures and exports are
of the plan the folder holds now, and a study reuses a stored point only when it is whole and
of the grid as it is now."""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from lcgp_gtsam._atomic import LOCK_NAME, FolderLock
from lcgp_gtsam.cli import main
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.io.evaluation_dir import evaluate_into
from lcgp_gtsam.io.plan_dir import load_plan_dir
from lcgp_gtsam.model.fingerprint import fingerprint_of_text
from lcgp_gtsam.model.scenario import load_scenario
from lcgp_gtsam.study import parse_grid, run_study
from lcgp_gtsam.study.tasks import METRIC_COLUMNS


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def one_error_line(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("lcgp: warning")]
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and "Traceback" not in err
    return lines[0]


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory) -> Path:
    """An A* plan of case 1 with its evaluation (2 trials) in ``evaluation/``."""
    plan = tmp_path_factory.mktemp("verified") / "plan"
    assert main(["plan", "case1", "--planner", "astar", "--out", str(plan)]) == 0
    assert main(["evaluate", str(plan), "--trials", "2", "-q"]) == 0
    return plan


def edited(src: Path, dst: Path) -> Path:
    """A copy of plan folder ``src`` whose trajectories were edited by hand afterwards."""
    shutil.copytree(src, dst)
    frame = pd.read_csv(dst / "trajectories.csv", dtype={"robot": str})
    frame.loc[5, "x"] += 0.5
    frame.to_csv(dst / "trajectories.csv", index=False)
    return dst


# -- writers refuse what they did not write ---------------------------------------------------


def test_evaluate_keeps_a_users_summary_and_errors(evaluated, tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "summary.json").write_text('{"mine": 1}\n')
    (out / "errors.csv").write_text("a,b\n1,2\n")
    before = snapshot(out)
    code, _, err = run(
        ["evaluate", str(evaluated), "--trials", "2", "-q", "--out", str(out)], capsys
    )
    line = one_error_line(err)
    assert code == 2 and line.startswith("error: --out:") and "--force" in line
    assert "errors.csv" in line and "summary.json" in line
    assert snapshot(out) == before
    # --force writes there (the files of the same names are replaced)
    argv = ["evaluate", str(evaluated), "--trials", "2", "-q", "--out", str(out), "--force"]
    code, _, err = run(argv, capsys)
    assert code == 0, err
    assert json.loads((out / "summary.json").read_text())["kind"] == "lcgp-evaluation"
    # and its own folder it writes again without --force
    code, _, err = run(argv[:-1], capsys)
    assert code == 0, err


@pytest.mark.parametrize(("kind", "recorded"), [("localization", "localize"), ("study", "study")])
def test_evaluate_does_not_replace_the_summary_of_another_kind(
    evaluated, tmp_path, kind, recorded, capsys
):
    out = tmp_path / kind
    out.mkdir()
    summary = {"kind": f"lcgp-{recorded}", "schema_version": 1}
    (out / "summary.json").write_text(json.dumps(summary) + "\n")
    before = snapshot(out)
    code, _, err = run(
        ["evaluate", str(evaluated), "--trials", "2", "-q", "--out", str(out)], capsys
    )
    line = one_error_line(err)
    assert code == 2 and f"is a {kind} folder, not lcgp evaluate's" in line
    assert snapshot(out) == before


def test_the_python_api_refuses_a_users_files_too(tmp_path):
    scn, traj, _ = load_plan_dir(_plan(tmp_path))
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    with pytest.raises(InputError, match=r"'notes\.txt', which lcgp evaluate did not write"):
        evaluate_into(out, scn, traj, trials=1)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    evaluate_into(out, scn, traj, trials=1, force=True)
    assert (out / "notes.txt").read_text() == "mine\n" and (out / "summary.json").is_file()


def _plan(tmp_path: Path) -> Path:
    out = tmp_path / "plan"
    assert main(["plan", "case1", "--planner", "astar", "--out", str(out)]) == 0
    return out


def test_plot_keeps_a_users_snapshots(evaluated, tmp_path, capsys):
    out = tmp_path / "figs"
    out.mkdir()
    (out / "snapshots.png").write_bytes(b"my own figure")
    code, _, err = run(["plot", str(evaluated), "-o", str(out)], capsys)
    line = one_error_line(err)
    assert code == 2 and line.startswith("error: --output:") and "'snapshots.png'" in line
    assert (out / "snapshots.png").read_bytes() == b"my own figure"
    # a figures folder of its own is written again
    own = tmp_path / "own"
    assert run(["plot", str(evaluated), "-o", str(own)], capsys)[0] == 0
    (own / "snapshots.png").write_bytes(b"drawn over")  # still listed in the manifest
    code, _, err = run(["plot", str(evaluated), "-o", str(own)], capsys)
    assert code == 0, err
    assert (own / "snapshots.png").read_bytes()[:4] == b"\x89PNG"
    code, _, err = run(["plot", str(evaluated), "-o", str(out), "--force"], capsys)
    assert code == 0, err
    assert (out / "snapshots.png").read_bytes()[:4] == b"\x89PNG"


# -- readers verify what they read ------------------------------------------------------------


def test_plot_never_draws_an_evaluation_of_another_plan(evaluated, tmp_path, capsys):
    plan = edited(evaluated, tmp_path / "edited")
    out = tmp_path / "figs"
    code, _, err = run(["plot", str(plan), "-o", str(out)], capsys)
    assert code == 0, err
    assert "left out" in err and "plan_fingerprint" in err
    assert sorted(json.loads((out / "figures.json").read_text())["files"]) == [
        "lambda_min.png",
        "snapshots.png",
    ]
    assert not (out / "errors.png").exists()
    # the evaluation named itself: refused
    code, _, err = run(["plot", str(plan / "evaluation"), "-o", str(tmp_path / "f2")], capsys)
    line = one_error_line(err)
    assert code == 2 and "is not an evaluation of this plan" in line
    # the unedited plan: the error figures are drawn
    code, _, err = run(["plot", str(evaluated), "-o", str(tmp_path / "f3")], capsys)
    assert code == 0 and (tmp_path / "f3" / "errors.png").is_file(), err


def test_a_figures_folder_loses_the_error_figures_of_an_old_evaluation(evaluated, tmp_path, capsys):
    plan = tmp_path / "plan"
    shutil.copytree(evaluated, plan)
    out = tmp_path / "figs"
    assert run(["plot", str(plan), "-o", str(out)], capsys)[0] == 0
    assert (out / "errors.png").is_file()
    edited(plan, tmp_path / "tmp")
    shutil.copy(tmp_path / "tmp" / "trajectories.csv", plan / "trajectories.csv")
    code, stdout, err = run(["plot", str(plan), "-o", str(out)], capsys)
    assert code == 0, err
    assert not (out / "errors.png").exists() and not (out / "robot_errors.png").exists()
    assert f"removed {out / 'errors.png'}" in stdout


def test_export_records_the_fingerprint_of_the_files(evaluated, tmp_path, capsys):
    _, _, meta = load_plan_dir(evaluated)
    code, _, err = run(
        ["export", str(evaluated), "--format", "csv", "--out", str(tmp_path / "a")], capsys
    )
    assert code == 0, err
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["source_fingerprints"]["plan"] == meta["fingerprint"]
    assert summary["plan_fingerprint_verified"] is True
    plan = edited(evaluated, tmp_path / "edited")
    scenario, _, meta = load_plan_dir(plan)
    code, _, err = run(
        ["export", str(plan), "--format", "csv", "--out", str(tmp_path / "b")], capsys
    )
    assert code == 0 and "does not match the files" in err
    summary = json.loads((tmp_path / "b" / "summary.json").read_text())
    recorded = summary["source_fingerprints"]["plan"]
    assert recorded != meta["fingerprint"] and summary["plan_fingerprint_verified"] is False
    # the fingerprint of the edited file as it is, with no planner (its label is unverified)
    csv = (plan / "trajectories.csv").read_bytes()
    assert recorded == fingerprint_of_text(csv, scenario, None, None)


@pytest.mark.parametrize("fmt", ["tum", "csv", "waypoints", "nav-path"])
def test_an_export_is_written_again_into_its_own_folder(evaluated, tmp_path, fmt, capsys):
    """Every format's files (for nav-path: the bag folder) are its own on a second run."""
    out = tmp_path / fmt
    argv = ["export", str(evaluated), "--format", fmt, "--out", str(out)]
    code, _, err = run(argv, capsys)
    assert code == 0, err
    first = sorted(p.name for p in out.iterdir())
    code, _, err = run(argv, capsys)
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == first
    (out / "notes.txt").write_text("mine\n")
    code, _, err = run(argv, capsys)
    assert code == 2 and "'notes.txt'" in one_error_line(err)


def test_export_refuses_timestamps_that_overflow(evaluated, tmp_path, capsys):
    out = tmp_path / "x"
    argv = ["export", str(evaluated), "--format", "tum", "--out", str(out), "--dt", "1e308"]
    code, _, err = run(argv, capsys)
    line = one_error_line(err)
    assert code == 2 and line.startswith("error: --dt:") and not out.exists()


# -- a study reuses a stored point only when it is whole and of this grid ---------------------

SMALL = "name: small\nscenarios: [case1]\nplanners: [astar]\nseeds: [0]\ntrials: 1\n"


def test_a_point_file_that_lost_its_columns_is_computed_again(tmp_path):
    out = tmp_path / "study"
    first = run_study(parse_grid(SMALL), out)
    before = pd.read_csv(out / "study.csv")
    point = parse_grid(SMALL).points[0]
    path = out / "points" / f"{point.id}.json"
    data = json.loads(path.read_text())
    # the row a point file holds: the identity columns and every metric column, no other
    identity = {"scenario", "scenario_name", "planner", "seed", "point_id"}
    assert set(data["row"]) == identity | set(METRIC_COLUMNS)
    data["row"] = {"scenario": data["row"]["scenario"]}  # every other column lost
    path.write_text(json.dumps(data))
    again = run_study(parse_grid(SMALL), out, resume=True)
    assert (again.computed_points, again.reused_points) == (1, 0)
    after = pd.read_csv(out / "study.csv")
    assert list(after.columns) == list(before.columns)
    assert after["ad_mean"].tolist() == before["ad_mean"].tolist() and after["success"].all()
    assert first.summary["points"] == again.summary["points"]


def test_save_plans_turned_on_writes_the_plans_on_resume(tmp_path):
    out = tmp_path / "study"
    run_study(parse_grid(SMALL), out)
    assert not (out / "plans").exists()
    grid = parse_grid(SMALL + "save_plans: true\n")
    again = run_study(grid, out, resume=True)
    assert again.computed_points == 1
    plans = list((out / "plans").iterdir())
    assert len(plans) == 1 and (plans[0] / "plan.json").is_file()
    scenario, traj, meta = load_plan_dir(plans[0])
    assert meta["planner"] == "astar" and traj.shape[0] == len(scenario.robot_names)
    # now they are there: reused
    assert run_study(grid, out, resume=True).reused_points == 1


def test_two_scenario_files_of_the_same_content_are_two_points(tmp_path):
    text = load_scenario("case1").to_yaml()
    for sub in ("a", "b"):
        (tmp_path / sub).mkdir()
        (tmp_path / sub / "case.yaml").write_text(text)
    grid_text = SMALL.replace("[case1]", "[a/case.yaml, b/case.yaml]")
    grid = parse_grid(grid_text, base=tmp_path)
    assert len({p.id for p in grid.points}) == 2
    out = tmp_path / "study"
    run_study(grid, out)
    again = run_study(parse_grid(grid_text, base=tmp_path), out, resume=True)
    assert again.reused_points == 2
    table = pd.read_csv(out / "study.csv")
    assert sorted(table["scenario"]) == ["a/case.yaml", "b/case.yaml"]


def test_a_replanned_folder_loses_the_check_of_the_old_plan(evaluated, tmp_path, capsys):
    """``lcgp reproduce`` and a study write check.txt beside a plan: a result of that plan,
    replaced with it like evaluation/, never refused as a user's file."""
    out = tmp_path / "plan"
    shutil.copytree(evaluated, out)
    (out / "check.txt").write_text("geometry: ok\n")
    code, _, err = run(["plan", "case1", "--planner", "astar", "--out", str(out)], capsys)
    assert code == 0, err
    assert "removed check.txt, evaluation/ from" in err
    assert sorted(p.name for p in out.iterdir()) == [
        "plan.json",
        "scenario.yaml",
        "trajectories.csv",
    ]


# -- every writer: the same check, the same override, the same lock ---------------------------


@pytest.fixture(scope="module")
def inputs(evaluated, tmp_path_factory) -> dict[str, Path]:
    """A range log of the plan and a one-point study grid."""
    root = tmp_path_factory.mktemp("inputs")
    log = root / "log"
    assert main(["simulate-ranges", str(evaluated), "--out", str(log), "--seed", "1"]) == 0
    grid = root / "grid.yaml"
    grid.write_text(SMALL)
    return {"log": log, "grid": grid}


def commands(plan: Path, inputs: dict[str, Path], out: Path) -> dict[str, list[str]]:
    log = inputs["log"]
    return {
        "plan": ["plan", "case1", "--planner", "astar", "--out", str(out)],
        "simulate-ranges": ["simulate-ranges", str(plan), "--out", str(out)],
        "localize": [
            "localize",
            "--scenario",
            str(log / "scenario.yaml"),
            "--ranges",
            str(log / "ranges.csv"),
            "--out",
            str(out),
            "-q",
        ],
        "export": ["export", str(plan), "--format", "tum", "--out", str(out)],
        "evaluate": ["evaluate", str(plan), "--trials", "1", "-q", "--out", str(out)],
        "study": ["study", str(inputs["grid"]), "--out", str(out)],
        "execute": ["execute", str(plan), "--runs", "1", "--out", str(out), "-q"],
    }


WRITERS = ["plan", "simulate-ranges", "localize", "export", "evaluate", "study", "execute"]


@pytest.mark.parametrize("command", WRITERS)
def test_every_writer_refuses_a_folder_holding_a_users_file(
    evaluated, inputs, tmp_path, command, capsys
):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    code, _, err = run(commands(evaluated, inputs, out)[command], capsys)
    line = one_error_line(err)
    assert code == 2, err
    assert f"'notes.txt', which lcgp {command} did not write" in line and "--force" in line
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no lock, no temporary


@pytest.mark.parametrize("command", ["plan", "simulate-ranges", "localize", "export"])
def test_force_writes_beside_a_users_file_and_a_rerun_needs_it_again(
    evaluated, inputs, tmp_path, command, capsys
):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    argv = commands(evaluated, inputs, out)[command]
    code, _, err = run([*argv, "--force"], capsys)
    assert code == 0, err
    assert (out / "notes.txt").read_text() == "mine\n"
    assert len(list(out.iterdir())) > 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    code, _, err = run(argv, capsys)  # the user's file is still there: refused again
    assert code == 2 and "'notes.txt'" in one_error_line(err)
    (out / "notes.txt").unlink()
    code, _, err = run(argv, capsys)  # its own folder: written again
    assert code == 0, err


@pytest.mark.parametrize(("command", "kind"), [("localize", "plan"), ("export", "range-log")])
def test_a_folder_of_another_kind_is_never_replaced(
    evaluated, inputs, tmp_path, command, kind, capsys
):
    out = tmp_path / "copy"
    shutil.copytree(evaluated if kind == "plan" else inputs["log"], out)
    before = snapshot(out)
    code, _, err = run(commands(evaluated, inputs, out)[command], capsys)
    line = one_error_line(err)
    assert code == 2 and f"is a {kind} folder, not lcgp {command}'s" in line
    assert snapshot(out) == before


@pytest.mark.parametrize("where", ["inside", "beside"])
@pytest.mark.parametrize("command", [*WRITERS, "plot"])
def test_every_writer_honours_both_locks_of_its_folder(
    evaluated, inputs, tmp_path, command, where, capsys
):
    """A live process holds the lock inside the folder (a writer into it) or the one beside it
    (a writer replacing it): every writer is refused in one line naming that process, and
    writes nothing."""
    out = tmp_path / "out"
    argv = {**commands(evaluated, inputs, out), "plot": ["plot", str(evaluated), "-o", str(out)]}
    if where == "inside":
        out.mkdir()
        lock = FolderLock(out).path
    else:
        lock = FolderLock.beside(out).path
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    try:
        lock.write_text(f"{other.pid} {socket.gethostname()} 0\n")
        code, _, err = run(argv[command], capsys)
    finally:
        other.kill()
        other.wait()
    line = one_error_line(err)
    assert code == 2 and f"pid {other.pid}" in line, err
    # nothing written: no folder, no temporary, the lock as it was
    expected = {"out"} if where == "inside" else {lock.name}
    assert {p.name for p in tmp_path.iterdir()} == expected
    if where == "inside":
        assert [p.name for p in out.iterdir()] == [LOCK_NAME]
    assert lock.read_text() == f"{other.pid} {socket.gethostname()} 0\n"
    lock.unlink()
