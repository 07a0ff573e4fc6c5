"""Result folders: every kind is told apart, read back as written, self-contained, and
``lcgp plot`` / ``lcgp export`` work on each kind they take and refuse the others in one line.

The folders are made the way a user makes them: ``lcgp plan`` of case 1, ``lcgp evaluate``,
``lcgp simulate-ranges`` of the plan, ``lcgp localize`` of that log (in a scenario file of the
user's own, deleted afterwards), ``lcgp localize --dataset plaza2`` and ``lcgp export``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from lcgp_gtsam.cli import main
from lcgp_gtsam.io import folders
from lcgp_gtsam.io.evaluation_dir import evaluate_into, read_evaluation
from lcgp_gtsam.io.localization_dir import read_localization
from lcgp_gtsam.io.plan_dir import load_plan_dir, load_plan_result, write_plan
from lcgp_gtsam.io.study_dir import read_study, write_study
from lcgp_gtsam.model.fingerprint import plan_fingerprint
from lcgp_gtsam.model.scenario import load_scenario
from lcgp_gtsam.planning.result import PlanResult, guarantee_profiles

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and "Traceback" not in err
    return lines[0]


def read_tum(path: Path) -> np.ndarray:
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]
    return np.array([[float(v) for v in ln.split(" ")] for ln in lines]).reshape(-1, 8)


@pytest.fixture(scope="module")
def kinds(tmp_path_factory) -> dict[str, Path]:
    """One folder of every kind (the localization one in a scenario file that is then gone)."""
    root = tmp_path_factory.mktemp("kinds")
    plan = root / "plan"
    assert main(["plan", "case1", "--planner", "astar", "--out", str(plan)]) == 0
    evaluated = root / "evaluated"
    shutil.copytree(plan, evaluated)
    assert main(["evaluate", str(evaluated), "--trials", "2", "-q"]) == 0
    log = root / "log"
    assert main(["simulate-ranges", str(plan), "--out", str(log), "--seed", "3"]) == 0
    own = root / "my-scenario.yaml"  # the user's own scenario, under another name
    own.write_text((log / "scenario.yaml").read_text().replace("case1-rectangle", "my-team", 1))
    loc = root / "loc"
    argv = ["localize", "--scenario", str(own), "--ranges", str(log / "ranges.csv")]
    assert main([*argv, "--truth", str(log / "truth.csv"), "--out", str(loc), "-q"]) == 0
    own.unlink()
    dataset = root / "plaza2"
    assert main(["localize", "--dataset", "plaza2", "--out", str(dataset), "-q"]) == 0
    export = root / "export"
    assert main(["export", str(plan), "--format", "csv", "--out", str(export)]) == 0
    study = root / "study"
    study.mkdir()
    write_study(study, csv="a,b\n1,2\n", grid_text="name: g\n", summary={}, settings={})
    return {
        "plan": plan,
        "evaluation": evaluated / "evaluation",
        "localization": loc,
        "dataset": dataset,
        "range-log": log,
        "export": export,
        "study": study,
    }


def test_every_folder_names_its_kind(kinds):
    expected = {"dataset": "localization"}
    for name, d in kinds.items():
        assert folders.folder_kind(d) == expected.get(name, name), name
        summary = d / ("plan.json" if name == "plan" else "summary.json")
        data = json.loads(summary.read_text())
        assert data["schema_version"] == 1 and data["kind"].startswith("lcgp-")
        # provenance, the same three keys everywhere
        assert {"inputs", "settings", "versions"} <= set(data), name
        assert data["versions"]["numpy"] == np.__version__
    assert folders.folder_kind(kinds["plan"] / "plan.json") is None  # a file


def test_provenance_hashes_are_the_inputs_bytes(kinds):
    log = kinds["range-log"]
    summary = json.loads((log / "summary.json").read_text())
    traj = kinds["plan"] / "trajectories.csv"
    assert (
        summary["inputs"]["trajectories"]["sha256"] == hashlib.sha256(traj.read_bytes()).hexdigest()
    )
    loc = json.loads((kinds["localization"] / "summary.json").read_text())
    ranges = log / "ranges.csv"
    assert loc["inputs"]["ranges"] == {
        "path": str(ranges),
        "sha256": hashlib.sha256(ranges.read_bytes()).hexdigest(),
    }


def test_a_localize_folder_keeps_its_scenario(kinds, tmp_path, capsys):
    loc = kinds["localization"]
    scenario = load_scenario(loc / "scenario.yaml")
    assert scenario.name == "my-team-6robots"  # the user's file, which no longer exists
    read = read_localization(loc)
    assert read.scenario == scenario and read.source == "range-log"
    code, _, err = run(["plot", str(loc), "-o", str(tmp_path / "f")], capsys)
    assert code == 0, err
    assert (tmp_path / "f" / "localization.png").read_bytes()[:8] == PNG_MAGIC


def test_plot_works_on_every_kind_it_takes(kinds, tmp_path, capsys):
    figures = {
        "plan": {"snapshots.png", "lambda_min.png"},
        "evaluation": {"snapshots.png", "lambda_min.png", "errors.png", "robot_errors.png"},
        "localization": {"localization.png"},
        "dataset": {"localization.png"},
    }
    for name, expected in figures.items():
        out = tmp_path / name
        code, _, err = run(["plot", str(kinds[name]), "-o", str(out)], capsys)
        assert code == 0, (name, err)
        # the figures, and the manifest naming them (what lcgp plot wrote there)
        assert {p.name for p in out.iterdir()} == {*expected, "figures.json"}, name
        manifest = json.loads((out / "figures.json").read_text())
        assert set(manifest["files"]) == expected, name
        for figure in expected:
            assert (out / figure).read_bytes()[:8] == PNG_MAGIC


def test_export_works_on_every_kind_it_takes(kinds, tmp_path, capsys):
    scenario, traj, _ = load_plan_dir(kinds["plan"])
    for name in ("plan", "evaluation"):
        out = tmp_path / name
        code, _, err = run(
            ["export", str(kinds[name]), "--format", "tum", "--out", str(out)], capsys
        )
        assert code == 0, (name, err)
        for i, robot in enumerate(scenario.robot_names):
            data = read_tum(out / f"{robot}.tum")
            np.testing.assert_array_equal(data[:, 1:3], traj[i])
    # a localization exports its estimates
    est = pd.read_csv(kinds["localization"] / "estimates.csv", dtype={"robot": str})
    out = tmp_path / "loc"
    code, _, err = run(
        ["export", str(kinds["localization"]), "--format", "csv", "--out", str(out)], capsys
    )
    assert code == 0, err
    positions = pd.read_csv(out / "positions.csv", dtype={"robot": str})
    located = est.dropna(subset=["x", "y"])
    assert len(positions) == len(located)
    np.testing.assert_array_equal(positions[["x", "y"]], located[["x", "y"]])
    # the dataset's vehicle, at the ground-truth time stamps
    est = pd.read_csv(kinds["dataset"] / "estimates.csv")
    out = tmp_path / "dataset"
    code, _, err = run(
        ["export", str(kinds["dataset"]), "--format", "tum", "--out", str(out)], capsys
    )
    assert code == 0, err
    data = read_tum(out / "vehicle.tum")
    np.testing.assert_array_equal(data[:, 0], est["time"])
    np.testing.assert_array_equal(data[:, 1:3], est[["x", "y"]])


@pytest.mark.parametrize("command", ["plot", "export"])
def test_other_kinds_are_refused_in_one_line(kinds, tmp_path, command, capsys):
    for name, called in (
        ("study", "a study"),
        ("range-log", "a range-log"),
        ("export", "an export"),
    ):
        argv = [command, str(kinds[name])]
        if command == "export":
            argv += ["--format", "csv", "--out", str(tmp_path / "x")]
        code, _, err = run(argv, capsys)
        assert code == 2
        takes = {
            "plot": "a plan, evaluation, localization or execution folder",
            "export": "a plan, evaluation or localization folder",
        }[command]
        assert one_error_line(err).endswith(f"is {called} folder; lcgp {command} takes {takes}")
    assert not (tmp_path / "x").exists()


def test_readers_read_what_the_writers_wrote(kinds):
    ev = read_evaluation(kinds["evaluation"])
    assert ev.summary["kind"] == "lcgp-evaluation" and ev.summary["trials"] == 2
    assert ev.timesteps is not None and ev.errors is not None and ev.trials is not None
    assert len(ev.trials) == 2
    study = read_study(kinds["study"])
    assert study.table.to_dict("list") == {"a": [1], "b": [2]}
    assert study.summary["kind"] == "lcgp-study"
    dataset = read_localization(kinds["dataset"])
    assert dataset.source == "dataset" and dataset.scenario.robot_names[-1] == "vehicle"
    assert sum(r.anchor for r in dataset.scenario.robots) == len(dataset.scenario.robots) - 1


def test_plan_result_round_trips_every_field_with_its_crlb(tmp_path):
    scenario = load_scenario("case1")
    T = 6
    steps = np.linspace(0.0, 1.0, T)[None, :, None]
    traj = scenario.starts[:, None, :] + steps * (scenario.goals - scenario.starts)[:, None, :]
    lam, crlb = guarantee_profiles(scenario, traj)
    lam[0] = np.inf  # a non-finite value is written as null and read back
    result = PlanResult(
        planner="hand",
        scenario=scenario,
        success=True,
        trajectories=traj,
        planned=np.ones(len(scenario.robots), dtype=bool),
        attempts=[],
        timing={"total": 0.5},
        lambda_min=lam,
        crlb=crlb,
        info={"rules": "default", "options": {"seed": 1}},
    )
    back = load_plan_result(write_plan(tmp_path / "p", result))
    assert back.crlb is not None
    np.testing.assert_array_equal(back.crlb, crlb)
    for f in dataclasses.fields(PlanResult):
        a, b = getattr(result, f.name), getattr(back, f.name)
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=f.name)
        elif f.name == "scenario":
            assert a.to_yaml() == b.to_yaml()
        else:
            assert a == b, f.name
    # written again, the folder is the same plan (its fingerprint unchanged)
    first = json.loads((tmp_path / "p" / "plan.json").read_text())
    again = json.loads((write_plan(tmp_path / "q", back) / "plan.json").read_text())
    assert again == first


def test_the_fingerprint_of_arrays_is_the_one_of_their_file(kinds, tmp_path):
    """Computed from the arrays, the fingerprint is the sha256 of the trajectories file's bytes
    and the scenario's canonical YAML (the value stored in earlier folders)."""
    d = kinds["plan"]
    scenario, traj, _ = load_plan_dir(d)
    h = hashlib.sha256(b"lcgp-plan-fingerprint-1\0")
    h.update((d / "trajectories.csv").read_bytes())
    h.update(b"\0" + scenario.to_yaml().encode() + b"\0")
    h.update(json.dumps({"planner": None, "settings": None}, sort_keys=True).encode())
    assert plan_fingerprint(scenario, traj) == h.hexdigest()
    result = evaluate_into(tmp_path / "ev", scenario, traj, trials=1, seed=0)
    assert result.summary["plan_fingerprint"] == h.hexdigest()
    summary = json.loads((tmp_path / "ev" / "summary.json").read_text())
    assert summary["inputs"]["plan"]["fingerprint"] == h.hexdigest()


def test_an_old_dataset_folder_says_how_to_renew_it(kinds, tmp_path, capsys):
    old = tmp_path / "old"
    shutil.copytree(kinds["dataset"], old)
    (old / "scenario.yaml").unlink()
    (old / "estimates.csv").write_text("t,x,y\n3152.0,1.0,2.0\n")
    summary = json.loads((old / "summary.json").read_text())
    del summary["kind"]
    (old / "summary.json").write_text(json.dumps(summary))
    code, _, err = run(["plot", str(old), "-o", str(tmp_path / "f")], capsys)
    assert code == 2 and "lcgp localize --dataset plaza2" in one_error_line(err)


def test_every_kind_is_named_in_messages_as_folder_kind_names_it():
    """The writers name a folder's recorded kind (output_check.kind_name) as folder_kind does."""
    from lcgp_gtsam.io.folders import KINDS
    from lcgp_gtsam.io.output_check import kind_name

    assert {kind: kind_name(kind) for kind in KINDS} == KINDS
