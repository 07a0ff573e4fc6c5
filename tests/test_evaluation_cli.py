"""``lcgp evaluate``: plan directories, scenario + trajectories, and one-line input errors."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from test_evaluation import make_scenario, straight_trajectories

from lcgp_gtsam import cli
from lcgp_gtsam.io.plan_dir import write_trajectories

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture()
def plan_dir(tmp_path) -> Path:
    """A hand-made plan directory: scenario.yaml + trajectories.csv + plan.json."""
    scn = make_scenario()
    d = tmp_path / "plan"
    d.mkdir()
    (d / "scenario.yaml").write_text(scn.to_yaml())
    write_trajectories(d / "trajectories.csv", scn.robot_names, straight_trajectories(scn, 4))
    (d / "plan.json").write_text(json.dumps({"planner": "hand", "success": True}))
    return d


def run(argv, capsys):
    code = cli.main(["evaluate", *argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_plan_directory_writes_default_evaluation_folder(plan_dir, capsys):
    code, out, err = run([str(plan_dir), "--trials", "3", "--quiet"], capsys)
    assert code == 0, err
    assert "ALE" in out and "MLE" in out
    ev = plan_dir / "evaluation"
    for f in ("errors.csv", "timesteps.csv", "trials.csv", "summary.json", "summary.csv"):
        assert (ev / f).is_file()
    summary = json.loads((ev / "summary.json").read_text())
    assert summary["trials"] == 3 and summary["init"] == "truth"
    assert summary["ale"]["mean"] > 0


def test_scenario_and_trajectories_options_give_the_same_numbers(plan_dir, tmp_path, capsys):
    assert run([str(plan_dir), "--trials", "2", "--seed", "5", "--quiet"], capsys)[0] == 0
    out = tmp_path / "alt"
    code, _, err = run(
        [
            "--scenario",
            str(plan_dir / "scenario.yaml"),
            "--trajectories",
            str(plan_dir / "trajectories.csv"),
            "--trials",
            "2",
            "--seed",
            "5",
            "--workers",
            "2",
            "--out",
            str(out),
            "--quiet",
        ],
        capsys,
    )
    assert code == 0, err
    for f in ("errors.csv", "timesteps.csv", "summary.csv"):
        assert (out / f).read_bytes() == (plan_dir / "evaluation" / f).read_bytes()
    # the same summary; only the recorded input files' paths differ
    given = json.loads((out / "summary.json").read_text())
    planned = json.loads((plan_dir / "evaluation" / "summary.json").read_text())
    assert given.pop("inputs")["trajectories"]["path"] == str(plan_dir / "trajectories.csv")
    assert (
        planned.pop("inputs")["trajectories"]["sha256"]
        == hashlib.sha256((plan_dir / "trajectories.csv").read_bytes()).hexdigest()
    )
    assert given == planned


def test_resume_and_paper_metrics_flags(plan_dir, capsys):
    args = [str(plan_dir), "--trials", "2", "--paper-metrics", "--quiet"]
    assert run(args, capsys)[0] == 0
    code, out, _ = run([*args, "--resume"], capsys)
    assert code == 0
    assert "0 of 2 trials computed now" in out
    assert json.loads((plan_dir / "evaluation" / "summary.json").read_text())["paper_metrics"]


def _edit_csv(path: Path, fn) -> None:
    lines = path.read_text().splitlines()
    path.write_text("\n".join(fn(lines)) + "\n")


def _unknown_robot(lines):
    return [
        lines[0],
        *[ln.replace("r1,", "zz,", 1) if ln.startswith("r1,") else ln for ln in lines[1:]],
    ]


def _gap(lines):
    return [ln for ln in lines if not (ln.startswith("r0,1,"))]


def _nan(lines):
    out = list(lines)
    parts = out[3].split(",")
    parts[2] = "nan"
    out[3] = ",".join(parts)
    return out


@pytest.mark.parametrize(
    ("case", "expect"),
    [
        ("unknown_robot", "not in scenario"),
        ("missing_robot", "no rows for robot"),
        ("gap", "gap"),
        ("nan", "not a finite number"),
        ("no_scenario", "scenario.yaml"),
        ("no_dir", "no such plan directory"),
        ("failed_plan", "failed plan"),
        ("trials_zero", "--trials: must be an integer >= 1"),
        ("trials_text", "--trials"),
        ("unknown_init", "--init: must be one of"),
        ("both_inputs", "not both"),
        ("scenario_only", "--trajectories"),
        ("nothing", "plan directory"),
        ("resume_other_run", "different run"),
        ("bad_dask_address", "--dask"),
    ],
)
def test_bad_inputs_exit_2_with_one_line(plan_dir, tmp_path, capsys, case, expect):
    args = [str(plan_dir), "--trials", "2", "--quiet"]
    traj = plan_dir / "trajectories.csv"
    if case == "unknown_robot":
        _edit_csv(traj, _unknown_robot)
    elif case == "missing_robot":
        _edit_csv(traj, lambda ls: [ln for ln in ls if not ln.startswith("r1,")])
    elif case == "gap":
        _edit_csv(traj, _gap)
    elif case == "nan":
        _edit_csv(traj, _nan)
    elif case == "no_scenario":
        (plan_dir / "scenario.yaml").unlink()
    elif case == "no_dir":
        args[0] = str(tmp_path / "nowhere")
    elif case == "failed_plan":
        (plan_dir / "plan.json").write_text(json.dumps({"success": False, "reason": "stuck"}))
    elif case == "trials_zero":
        args[2] = "0"
    elif case == "trials_text":
        args[2] = "many"
    elif case == "unknown_init":
        args += ["--init", "zero"]
    elif case == "both_inputs":
        args += ["--scenario", str(plan_dir / "scenario.yaml")]
    elif case == "scenario_only":
        args = ["--scenario", str(plan_dir / "scenario.yaml")]
    elif case == "nothing":
        args = []
    elif case == "resume_other_run":
        assert run(args, capsys)[0] == 0
        args += ["--seed", "1", "--resume"]
    elif case == "bad_dask_address":
        args += ["--dask", "not-an-address:://"]
    code, _, err = run(args, capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and expect in lines[0], lines[0]


def test_missing_dask_is_one_clear_line(plan_dir, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)  # import now raises ImportError
    code, _, err = run(
        [str(plan_dir), "--trials", "2", "--quiet", "--dask", "tcp://127.0.0.1:8786"], capsys
    )
    assert code == 2
    assert err.strip().splitlines() == [
        "error: --dask: dask.distributed is not installed (pip install 'lcgp-gtsam[dask]')"
    ]


def test_command_line_process_exit_code(plan_dir):
    """The real entry point, in a subprocess: exit status 2 and one line on stderr."""
    proc = subprocess.run(
        [sys.executable, "-m", "lcgp_gtsam", "evaluate", str(plan_dir), "--trials", "-3"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert proc.returncode == 2
    assert proc.stderr.strip() == "error: --trials: must be an integer >= 1, got -3"
