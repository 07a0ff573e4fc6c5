"""The scenario's timestep duration ``dt`` and ``lcgp export`` (TUM files for evo, one CSV)."""

from __future__ import annotations

import hashlib
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from lcgp_gtsam.cli.main import main
from lcgp_gtsam.errors import InputError, ScenarioError
from lcgp_gtsam.io.plan_dir import load_plan_dir
from lcgp_gtsam.io.tum import export_positions, safe_file_stems
from lcgp_gtsam.model.fingerprint import fingerprint_of_text
from lcgp_gtsam.model.scenario import load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parent.parent
CASE1 = ROOT / "data" / "scenarios" / "case1-rectangle-6robots.yaml"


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
    """A TUM file parsed the way evo does: '#' lines skipped, single spaces, 8 numbers a row."""
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]
    for ln in lines:
        fields = ln.split(" ")
        assert len(fields) == 8, ln  # no double or trailing spaces, exactly 8 entries
    return np.array([[float(v) for v in ln.split(" ")] for ln in lines]).reshape(-1, 8)


def heading_by_hand(xy: np.ndarray) -> np.ndarray:
    """Row by row: the direction of the robot's next move in x-y, else of its last move, else
    +x (0)."""
    moves = [s for s in range(1, len(xy)) if np.any(xy[s, :2] != xy[s - 1, :2])]
    out = np.zeros(len(xy))
    for t in range(len(xy)):
        later = [s for s in moves if s > t]
        s = later[0] if later else (moves[-1] if moves else None)
        if s is not None:
            dx, dy = xy[s, :2] - xy[s - 1, :2]
            out[t] = np.arctan2(dy, dx)
    return out


def assert_yaw_is_heading(tum: np.ndarray, xy: np.ndarray) -> None:
    """TUM rows' orientations are unit rotations about z by the heading of ``xy``."""
    np.testing.assert_array_equal(tum[:, 4:6], 0.0)
    np.testing.assert_allclose(np.linalg.norm(tum[:, 4:], axis=1), 1.0)
    yaw = 2.0 * np.arctan2(tum[:, 6], tum[:, 7])
    diff = np.angle(np.exp(1j * (yaw - heading_by_hand(xy))))
    np.testing.assert_allclose(diff, 0.0, atol=1e-9)


# -- dt in the scenario -----------------------------------------------------------------------


def test_dt_defaults_to_one_second_and_old_files_keep_their_canonical_yaml():
    scn = load_scenario(CASE1)
    assert scn.dt == 1.0
    assert "dt" not in scn.to_dict()  # so fingerprints of plans made before dt are unchanged
    same = parse_scenario(CASE1.read_text() + "dt: 1.0\n")
    assert same == scn and same.to_yaml() == scn.to_yaml()


def test_dt_round_trips_through_dict_and_yaml():
    scn = parse_scenario(CASE1.read_text() + "dt: 0.25\n")
    assert scn.dt == 0.25 and scn.to_dict()["dt"] == 0.25
    assert parse_scenario(scn.to_yaml()) == scn
    assert scn.with_changes(dt=2).dt == 2.0
    assert load_scenario(CASE1).with_changes(dt=0.5).dt == 0.5


@pytest.mark.parametrize(
    ("value", "problem"),
    [
        ("0", "must be positive"),
        ("-1.5", "must be positive"),
        (".inf", "must be finite"),
        (".nan", "must be finite"),
        ("fast", "expected a number"),
        ("true", "expected a number"),
        ("[1]", "expected a number"),
    ],
)
def test_bad_dt_is_one_error_naming_the_field(value, problem, tmp_path, capsys):
    text = CASE1.read_text() + f"dt: {value}\n"
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text)
    assert info.value.field == "dt" and problem in info.value.problem
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    code, _, err = run(["validate", str(bad)], capsys)
    assert code == 2 and one_error_line(err).startswith(f"error: dt: {problem}")


# -- exporting a plan -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory) -> Path:
    """case 1 with dt = 0.5 s, planned by A* (fast)."""
    base = tmp_path_factory.mktemp("export-plan")
    scenario = base / "case1-dt.yaml"
    scenario.write_text(CASE1.read_text() + "dt: 0.5\n")
    d = base / "plan"
    assert main(["plan", str(scenario), "--planner", "astar", "--out", str(d), "-q"]) == 0
    return d


def test_tum_files_hold_the_plan_trajectories_at_t_times_dt(plan_dir, tmp_path, capsys):
    out = tmp_path / "tum"
    code, stdout, err = run(["export", str(plan_dir), "--format", "tum", "--out", str(out)], capsys)
    assert code == 0, err
    scenario, traj, meta = load_plan_dir(plan_dir)
    n, T, _ = traj.shape
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [f"{r}.tum" for r in scenario.robot_names] + ["summary.json"]
    )
    for i, robot in enumerate(scenario.robot_names):
        data = read_tum(out / f"{robot}.tum")
        assert data.shape == (T, 8)
        np.testing.assert_array_equal(data[:, 0], np.arange(T) * 0.5)  # the scenario's dt
        np.testing.assert_array_equal(data[:, 1:3], traj[i])  # written exactly
        np.testing.assert_array_equal(data[:, 3], 0.0)  # z = 0 in 2-D
        np.testing.assert_array_equal(data[:, 4:6], 0.0)  # a rotation about z only
        np.testing.assert_allclose(np.linalg.norm(data[:, 4:], axis=1), 1.0)
        assert_yaw_is_heading(data, traj[i])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["format"] == "tum" and summary["dt"] == 0.5
    assert summary["source_kind"] == "plan" and summary["rows"] == n * T
    assert summary["source_fingerprints"]["plan"] == meta["fingerprint"]
    csv = (plan_dir / "trajectories.csv").read_bytes()
    assert meta["fingerprint"] == fingerprint_of_text(
        csv, scenario, meta["planner"], {"rules": meta.get("rules"), "options": meta["options"]}
    )
    assert summary["files"] == {r: f"{r}.tum" for r in scenario.robot_names}
    assert str(out) in stdout


def test_csv_export_is_tidy_and_dt_overrides_the_scenario(plan_dir, tmp_path, capsys):
    out = tmp_path / "csv"
    argv = ["export", str(plan_dir), "--format", "csv", "--out", str(out), "--dt", "2"]
    assert run(argv, capsys)[0] == 0
    scenario, traj, _ = load_plan_dir(plan_dir)
    frame = pd.read_csv(out / "positions.csv", dtype={"robot": str})
    assert list(frame.columns) == ["robot", "t", "time", "x", "y", "z"]
    for i, robot in enumerate(scenario.robot_names):
        rows = frame[frame["robot"] == robot]
        np.testing.assert_array_equal(rows["t"], np.arange(traj.shape[1]))
        np.testing.assert_array_equal(rows["time"], 2.0 * rows["t"])
        np.testing.assert_array_equal(rows[["x", "y"]].to_numpy(), traj[i])
        assert (rows["z"] == 0).all()
    assert json.loads((out / "summary.json").read_text())["time_from"] == "--dt"


def test_export_replaces_an_earlier_export_and_nothing_else(plan_dir, tmp_path, capsys):
    out = tmp_path / "out"
    assert run(["export", str(plan_dir), "--format", "tum", "--out", str(out)], capsys)[0] == 0
    assert run(["export", str(plan_dir), "--format", "csv", "--out", str(out)], capsys)[0] == 0
    assert sorted(p.name for p in out.iterdir()) == ["positions.csv", "summary.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary folder left
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    code, _, err = run(["export", str(plan_dir), "--format", "csv", "--out", str(mine)], capsys)
    assert (
        code == 2
        and "--out: " in one_error_line(err)
        and "'notes.txt', which lcgp export did not write" in err
    )
    assert [p.name for p in mine.iterdir()] == ["notes.txt"]
    code, _, err = run(["export", str(plan_dir), "--format", "csv", "--out", str(plan_dir)], capsys)
    assert code == 2 and "is or holds the source folder" in one_error_line(err)
    assert load_plan_dir(plan_dir)[1].shape[1] > 1  # the plan is intact


# -- exporting a localization -----------------------------------------------------------------

NAMES = ["a/b", "CON", "..", "R1", "r1", "never", "anchor 1"]


def estimates_frame(dim: int = 2, T: int = 4) -> pd.DataFrame:
    """estimates.csv in the contract's layout: robot,t,time,x,y[,z],status,std_*,cov_*."""
    rng = np.random.default_rng(7)
    axes = ["x", "y", "z"][:dim]
    rows = []
    for k, robot in enumerate(NAMES):
        for t in range(T):
            row: dict = {"robot": robot, "t": t, "time": 0.1 * t}
            pos = rng.uniform(0, 30, dim)
            lost = robot == "never" or (robot == "R1" and t == 2)
            for a, v in zip(axes, pos, strict=True):
                row[a] = np.nan if lost else v
            row["status"] = "unlocalizable" if lost else "converged"
            for a in axes:
                row[f"std_{a}"] = np.nan if lost else 0.1 + 0.01 * k
            row["cov_xy"] = np.nan if lost else 0.001
            rows.append(row)
    return pd.DataFrame(rows)


def localization_dir(base: Path, frame: pd.DataFrame) -> Path:
    d = base / "localized"
    d.mkdir()
    frame.to_csv(d / "estimates.csv", index=False)
    (d / "summary.json").write_text(json.dumps({"scenario": "case1"}))
    return d


@pytest.mark.parametrize("dim", [2, 3])
def test_tum_of_a_localization_skips_unlocalized_rows_and_maps_unsafe_names(dim, tmp_path, capsys):
    frame = estimates_frame(dim)
    src = localization_dir(tmp_path, frame)
    out = tmp_path / "tum"
    code, _, err = run(["export", str(src), "--format", "tum", "--out", str(out)], capsys)
    assert code == 0, err
    assert "never has no estimated position" in err
    summary = json.loads((out / "summary.json").read_text())
    files = summary["files"]
    assert set(files) == set(NAMES) - {"never"} and summary["robots_without_positions"] == ["never"]
    assert summary["skipped_rows_without_position"] == 4 + 1
    assert summary["dimension"] == dim and summary["time_from"] == "estimates.csv time column"
    written = sorted(p.name for p in out.iterdir())
    assert written == sorted([*files.values(), "summary.json"])
    assert len({f.lower() for f in files.values()}) == len(files)  # distinct on any file system
    for name in files.values():
        assert re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]*\.tum", name), name
        assert name.split(".")[0].lower() not in {"con", "nul", "prn", "aux"}
    assert files["R1"] == "R1.tum" and files["r1"] == "r1-2.tum"  # case collision renamed
    assert files["a/b"] == "a_b.tum" and files[".."] == "robot.tum" and files["CON"] == "CON_.tum"
    assert summary["renamed"] == {r: f for r, f in files.items() if f != f"{r}.tum"}
    for robot, name in files.items():
        data = read_tum(out / name)
        rows = frame[(frame["robot"] == robot) & frame["x"].notna()]
        assert len(data) == len(rows) == (3 if robot == "R1" else 4)
        np.testing.assert_array_equal(data[:, 0], rows["time"])
        axes = ["x", "y", "z"][:dim]
        np.testing.assert_array_equal(data[:, 1 : 1 + dim], rows[axes].to_numpy())
        if dim == 2:
            np.testing.assert_array_equal(data[:, 3], 0.0)
        assert_yaw_is_heading(data, rows[axes].to_numpy())
    estimates = (src / "estimates.csv").read_bytes()
    digest = hashlib.sha256(estimates).hexdigest()
    assert summary["source_fingerprints"] == {"estimates.csv": digest}


def test_csv_of_a_localization_with_dt_and_without_a_time_column(tmp_path):
    frame = estimates_frame().drop(columns=["time"])
    src = localization_dir(tmp_path, frame)
    with pytest.raises(InputError, match=r"has no time column .* give --dt"):
        export_positions(src, tmp_path / "x", "csv")
    summary = export_positions(src, tmp_path / "csv", "csv", dt=0.2)
    out = pd.read_csv(
        tmp_path / "csv" / "positions.csv", dtype={"robot": str}, keep_default_na=False
    )
    kept = frame[frame["x"].notna()]
    assert len(out) == len(kept) == summary["rows"]
    np.testing.assert_array_equal(out["time"], 0.2 * out["t"])
    merged = out.merge(kept, on=["robot", "t"], suffixes=("", "_src"))
    assert len(merged) == len(kept)
    np.testing.assert_array_equal(merged["x"], merged["x_src"])
    (src / "summary.json").write_text(json.dumps({"dt": 0.3}))
    export_positions(src, tmp_path / "csv", "csv")  # replaces the earlier export
    out = pd.read_csv(tmp_path / "csv" / "positions.csv")
    np.testing.assert_allclose(out["time"], 0.3 * out["t"])


@pytest.mark.parametrize(
    ("change", "expect"),
    [
        (lambda f: f.drop(columns=["y"]), "missing column(s) y"),
        (lambda f: f.assign(x=f["x"].astype(object).where(f.index != 3, "far")), "x: not a number"),
        (lambda f: f.assign(t=f["t"].where(f.index != 2, -1)), "t: must hold whole timesteps"),
        (lambda f: f.assign(t=f["t"].astype(float).where(f.index != 2, 1.5)), "whole timesteps"),
        (lambda f: pd.concat([f, f.iloc[[0]]]), "has two rows for timestep 0"),
        (lambda f: f.assign(x=f["x"].where(f.index != 1, np.inf)), "infinite coordinate"),
        (lambda f: f.iloc[0:0], "has no rows"),
    ],
)
def test_bad_estimates_are_one_error_line(change, expect, tmp_path, capsys):
    src = localization_dir(tmp_path, change(estimates_frame()))
    argv = ["export", str(src), "--format", "tum", "--out", str(tmp_path / "out")]
    code, _, err = run(argv, capsys)
    assert code == 2 and expect in one_error_line(err), err
    assert not (tmp_path / "out").exists()


def test_bad_sources_and_options_are_one_error_line(plan_dir, tmp_path, capsys):
    out = str(tmp_path / "out")
    code, _, err = run(
        ["export", str(tmp_path / "missing"), "--format", "tum", "--out", out], capsys
    )
    assert code == 2 and "no such folder" in one_error_line(err)
    code, _, err = run(["export", str(tmp_path), "--format", "tum", "--out", out], capsys)
    line = one_error_line(err)
    assert code == 2 and "is not a result folder of lcgp" in line
    assert line.endswith("(lcgp export takes a plan, evaluation or localization folder)")
    both = tmp_path / "both"
    shutil.copytree(plan_dir, both)
    estimates_frame().to_csv(both / "estimates.csv", index=False)
    code, _, err = run(["export", str(both), "--format", "tum", "--out", out], capsys)
    assert code == 2 and "cannot tell what to export" in one_error_line(err)
    for dt in ("0", "-1", "nan", "inf"):
        argv = ["export", str(plan_dir), "--format", "csv", "--out", out, "--dt", dt]
        code, _, err = run(argv, capsys)
        assert code == 2 and one_error_line(err).startswith("error: --dt: must be a finite"), dt
    for argv in (
        ["export", str(plan_dir), "--format", "kitti", "--out", out],
        ["export", str(plan_dir), "--out", out],
        ["export", str(plan_dir), "--format", "csv", "--out", out, "--dt", "soon"],
    ):
        code, _, err = run(argv, capsys)
        assert code == 2 and one_error_line(err), argv
    assert not Path(out).exists()
    with pytest.raises(InputError, match="unknown format"):
        export_positions(plan_dir, out, "kitti")


# -- file names -------------------------------------------------------------------------------


@settings(max_examples=100, deadline=None)
@given(st.lists(st.text(min_size=1, max_size=150), min_size=1, max_size=8, unique=True))
@example(["ab", "AB", "a/b", "a_b"])
@example(["CON.txt", "con", "..", ".", "-rf", "x" * 150, "x" * 101])
def test_file_stems_are_safe_distinct_and_keep_safe_names(names):
    reserved = {"con", "prn", "aux", "nul", *(f"{p}{k}" for p in ("com", "lpt") for k in range(10))}
    stems = safe_file_stems(names)
    assert list(stems) == names
    lowered = [s.lower() for s in stems.values()]
    assert len(set(lowered)) == len(lowered)
    for stem in stems.values():
        assert re.fullmatch(r"[A-Za-z0-9_]([A-Za-z0-9_.-]{0,98}[A-Za-z0-9_-])?", stem), stem
        assert stem.split(".")[0].lower() not in reserved
    safe = [n for n in names if re.fullmatch(r"[a-z][a-z0-9_]{0,20}", n) and n not in reserved]
    unique = [n for n in safe if sum(m.lower() == n for m in names) == 1]
    assert all(stems[n] == n for n in unique)  # even when an unsafe name maps onto it
