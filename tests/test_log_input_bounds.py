"""Inputs that once hung, raised tracebacks or were refused wrongly, on the range-log surfaces:
timesteps no file mentions cost nothing, devices and FIFOs are never read, huge integers are
one line, robot names are read exactly as written, and an initial guess where two robots meet
is no reason to refuse a log."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from lcgp_gtsam._input_file import check_input_file, read_input_text
from lcgp_gtsam.cli.main import main
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.log_localization import localize_log
from lcgp_gtsam.io.plan_dir import write_trajectories
from lcgp_gtsam.model.scenario import Scenario, parse_scenario
from lcgp_gtsam.montecarlo.range_log_simulation import simulate_odometry_log, simulate_range_log

SCENARIO = {
    "name": "bounds",
    "bounds": {"x": [0, 20], "y": [0, 20]},
    "sensing_radius": 40.0,
    "noise": {"sigma": 0.1},
    "robots": [
        {"name": "a0", "start": [1, 1], "goal": [1, 1], "anchor": True},
        {"name": "a1", "start": [19, 1], "goal": [19, 1], "anchor": True},
        {"name": "a2", "start": [10, 19], "goal": [10, 19], "anchor": True},
        {"name": "r0", "start": [5, 5], "goal": [15, 5]},
    ],
}
HUGE = 10**400


@pytest.fixture(scope="module")
def scn() -> Scenario:
    return Scenario.from_dict(SCENARIO)


def _one_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


def _sparse_log(scn: Scenario, times: np.ndarray, seed: int) -> pd.DataFrame:
    """Ranges of r0 standing at (7, 6) from the three anchors at each of ``times``."""
    traj = np.broadcast_to(scn.starts, (len(times), 4, 2)).copy()
    traj[:, 3] = [7.0, 6.0]
    ranges, _, _ = simulate_range_log(scn, traj, seed)
    ranges = ranges[ranges["robot_b"] == "r0"].reset_index(drop=True)
    return ranges.assign(t=np.asarray(times)[ranges["t"].to_numpy()])


# ---------------------------------------------------------------------------------------------
# Time and memory proportional to the data, not to the span of t


def test_timesteps_no_file_mentions_are_no_timesteps(scn):
    times = np.array([0, 1, 2, 5, 9, *range(999_900, 999_991, 10), 999_981])
    times = np.unique(times)
    sparse = _sparse_log(scn, times, 3)
    assert len(sparse) == 3 * len(times) and sparse["t"].max() == 999_990
    # the same ranges at the consecutive timesteps 0..K-1: what every estimator must find at
    # the timesteps of the sparse log, since nothing happens in between
    dense = sparse.assign(t=np.searchsorted(times, sparse["t"].to_numpy()))
    for estimator in ("snapshot", "smoothing", "isam2"):
        got = localize_log(scn, sparse, estimator=estimator)
        want = localize_log(scn, dense, estimator=estimator)
        assert got.summary["timesteps"] == len(times)
        np.testing.assert_array_equal(got.times, times)
        np.testing.assert_array_equal(got.estimates["t"].unique(), times)
        np.testing.assert_allclose(got.positions, want.positions, atol=1e-9)
        np.testing.assert_allclose(got.positions[:, 3], [[7.0, 6.0]] * len(times), atol=0.5)


def test_odometry_frames_add_only_the_timesteps_they_link(scn):
    times = np.array([0, 1, 2, 500_000, 999_990])
    sparse = _sparse_log(scn, times, 4)
    # r0 stands still: zero odometry from 0 to 1, 1 to 2 and 500,000 to 500,001
    odo = pd.DataFrame({"robot": "r0", "t": [0, 1, 500_000], "dx": 0.0, "dy": 0.0})
    got = localize_log(scn, sparse, estimator="smoothing", odometry=odo, odometry_sigma=0.01)
    np.testing.assert_array_equal(got.times, [0, 1, 2, 500_000, 500_001, 999_990])
    assert got.status[4, 3] != "unlocalizable"  # carried by the odometry from 500,000
    np.testing.assert_allclose(got.positions[4, 3], got.positions[3, 3], atol=0.05)
    np.testing.assert_allclose(got.positions[:, 3], [[7.0, 6.0]] * 6, atol=0.5)


def test_cli_localizes_a_log_whose_last_t_is_near_a_million(tmp_path, scn, capsys):
    times = np.unique(np.r_[np.arange(5), np.linspace(10, 999_990, 3).astype(int)])
    ranges = _sparse_log(scn, times, 5)
    (tmp_path / "scenario.yaml").write_text(scn.to_yaml())
    ranges.to_csv(tmp_path / "ranges.csv", index=False)
    for estimator in ("snapshot", "smoothing"):
        out = tmp_path / estimator
        argv = [
            "localize", "--scenario", str(tmp_path / "scenario.yaml"),
            "--ranges", str(tmp_path / "ranges.csv"), "--estimator", estimator,
            "--out", str(out), "-q",
        ]  # fmt: skip
        assert main(argv) == 0
        assert json.loads((out / "summary.json").read_text())["timesteps"] == len(times)
        est = pd.read_csv(out / "estimates.csv")
        assert sorted(est["t"].unique()) == times.tolist()


# ---------------------------------------------------------------------------------------------
# The coincidence check applies to data, not to an initial guess


def _crossing(scn_dict: dict) -> tuple[Scenario, np.ndarray]:
    """A scenario whose anchor m drives through r0's start (at t = 6) while r0 drives away."""
    spec = json.loads(json.dumps(scn_dict))
    spec["robots"].insert(3, {"name": "m", "start": [4, 5], "goal": [16, 5], "anchor": True})
    spec["robots"][4] = {"name": "r0", "start": [10, 5], "goal": [10, 11]}
    crossing = Scenario.from_dict(spec)
    T = 13
    s = np.linspace(0.0, 1.0, T)[:, None, None]
    traj = crossing.starts[None] * (1 - s) + crossing.goals[None] * s
    assert np.allclose(traj[6, 3], crossing.starts[4])  # m on r0's start
    return crossing, traj


@pytest.mark.parametrize("estimator", ["smoothing", "isam2"])
@pytest.mark.parametrize("form", [None, "unicycle"])
def test_a_guess_where_robots_meet_is_not_refused(estimator, form):
    crossing, traj = _crossing(SCENARIO)
    ranges, anchors, truth = simulate_range_log(crossing, traj, 7)
    odo = None
    if form is not None:
        odo = simulate_odometry_log(crossing, traj, 7, 0.02, form=form, heading_sigma=0.01)
    res = localize_log(
        crossing, ranges, anchors, estimator=estimator, odometry=odo, odometry_sigma=0.02,
        odometry_heading_sigma=0.01, truth=truth, init="starts",
    )  # fmt: skip
    assert res.summary["localized"] == 13
    # four anchors in view of r0 at sigma 0.1: every estimate within 0.5 m of the truth
    assert res.summary["max_error_m"] < 0.5


def test_robots_that_really_coincide_are_still_refused(scn):
    spec = json.loads(json.dumps(SCENARIO))
    spec["robots"][3]["anchor"] = True
    spec["robots"].append({"name": "r1", "start": [7, 7], "goal": [7, 7]})
    both = Scenario.from_dict(spec, source="s")
    anchors = pd.DataFrame(
        {"robot": ["a0", "a1", "a2", "r0"], "t": 0, "x": [1, 19, 10, 1], "y": [1, 1, 19, 1]}
    )  # r0 on a0: two known positions at one point, a range between them has no direction
    ranges = pd.DataFrame(
        {"t": 0, "robot_a": ["a0", "a0", "a1", "a2"], "robot_b": ["r0", "r1", "r1", "r1"],
         "range": [0.0, 6.0, 12.0, 12.0]}
    )  # fmt: skip
    with pytest.raises(InputError, match="coincide"):
        localize_log(both, ranges, anchors, estimator="smoothing")


# ---------------------------------------------------------------------------------------------
# Robot names read exactly as written


def test_a_name_with_spaces_survives_simulate_then_localize(tmp_path, capsys):
    spec = json.loads(json.dumps(SCENARIO))
    spec["robots"][3]["name"] = " sp "
    spaced = Scenario.from_dict(spec)
    assert spaced.robot_names[3] == " sp "
    T = 4
    s = np.linspace(0.0, 1.0, T)[:, None, None]
    traj = spaced.starts[None] * (1 - s) + spaced.goals[None] * s
    plan = tmp_path / "plan"
    plan.mkdir()
    (plan / "scenario.yaml").write_text(spaced.to_yaml())
    write_trajectories(plan / "trajectories.csv", spaced.robot_names, traj.transpose(1, 0, 2))
    log = tmp_path / "log"
    assert main(["simulate-ranges", str(plan), "--out", str(log), "--seed", "1"]) == 0
    out = tmp_path / "loc"
    argv = [
        "localize", "--scenario", str(log / "scenario.yaml"), "--ranges", str(log / "ranges.csv"),
        "--truth", str(log / "truth.csv"), "--out", str(out), "-q",
    ]  # fmt: skip
    assert main(argv) == 0
    est = pd.read_csv(out / "estimates.csv", dtype={"robot": str}, keep_default_na=False)
    assert set(est["robot"]) == {"a0", "a1", "a2", " sp "}
    # the name without its spaces is another robot
    ranges = pd.read_csv(log / "ranges.csv", dtype=str, keep_default_na=False)
    ranges["robot_b"] = ranges["robot_b"].str.strip()
    ranges.to_csv(tmp_path / "stripped.csv", index=False)
    capsys.readouterr()
    argv[4] = str(tmp_path / "stripped.csv")
    assert main([*argv[:-3], "--out", str(tmp_path / "x"), "-q"]) == 2
    assert "'sp'" in _one_error(capsys.readouterr().err)


@pytest.mark.parametrize("name", ["x\ry", "a\tb", "line\nbreak", "nul\x00", "sep\u2028"])
def test_control_characters_in_a_name_are_refused(name):
    spec = json.loads(json.dumps(SCENARIO))
    spec["robots"][3]["name"] = name
    with pytest.raises(InputError, match=r"robots\[3\]\.name: .*control character") as info:
        Scenario.from_dict(spec)
    assert "\n" not in str(info.value) and "\r" not in str(info.value)


# ---------------------------------------------------------------------------------------------
# Huge integers: one line


def test_a_400_digit_integer_in_a_scenario_is_one_line(tmp_path, capsys):
    spec = json.loads(json.dumps(SCENARIO))
    spec["robots"][3]["goal"] = [HUGE, 5]
    with pytest.raises(InputError, match="too large"):
        Scenario.from_dict(spec)
    for path, value in [(("robots", 3, "goal"), [HUGE, 5]), (("noise", "sigma"), HUGE)]:
        spec = json.loads(json.dumps(SCENARIO))
        target = spec
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value
        text = yaml.safe_dump(spec)
        with pytest.raises(InputError, match="401 digits: too large"):
            parse_scenario(text)
        (tmp_path / "huge.yaml").write_text(text)
        capsys.readouterr()
        assert main(["validate", str(tmp_path / "huge.yaml")]) == 2
        assert "401 digits" in _one_error(capsys.readouterr().err)
    spec = json.loads(json.dumps(SCENARIO))
    spec["noise"]["sigma"] = HUGE
    with pytest.raises(InputError, match=r"noise\.sigma: too large"):
        Scenario.from_dict(spec)


@pytest.mark.parametrize("column", ["t", "range", "sigma"])
def test_a_400_digit_integer_in_a_range_log_is_one_line(tmp_path, scn, column, capsys):
    row = {"t": "0", "robot_a": "a0", "robot_b": "r0", "range": "5.0", "sigma": "0.1"}
    row[column] = str(HUGE)
    (tmp_path / "ranges.csv").write_text(",".join(row) + "\n" + ",".join(row.values()) + "\n")
    (tmp_path / "scenario.yaml").write_text(scn.to_yaml())
    argv = [
        "localize", "--scenario", str(tmp_path / "scenario.yaml"),
        "--ranges", str(tmp_path / "ranges.csv"), "--out", str(tmp_path / "out"), "-q",
    ]  # fmt: skip
    assert main(argv) == 2
    assert f"line 2: {column}: too large" in _one_error(capsys.readouterr().err)


# ---------------------------------------------------------------------------------------------
# Files read with a type check and a size limit


@pytest.fixture
def fifo(tmp_path) -> Path:
    path = tmp_path / "pipe"
    os.mkfifo(path)
    return path


def _special(name: str, fifo: Path) -> str:
    return str(fifo) if name == "fifo" else name


@pytest.mark.parametrize("name", ["/dev/zero", "/dev/urandom", "fifo"])
def test_devices_and_fifos_are_refused_unread(tmp_path, scn, fifo, name, capsys):
    path = _special(name, fifo)
    kind = "a FIFO" if name == "fifo" else "a character device"
    (tmp_path / "scenario.yaml").write_text(scn.to_yaml())
    good = pd.DataFrame({"t": [0], "robot_a": ["a0"], "robot_b": ["r0"], "range": [5.0]})
    good.to_csv(tmp_path / "ranges.csv", index=False)
    loc = ["localize", "--scenario", str(tmp_path / "scenario.yaml")]
    ranges = ["--ranges", str(tmp_path / "ranges.csv")]
    l4 = str(tmp_path / "l4")
    grid = tmp_path / "grid.yaml"
    grid.write_text(yaml.safe_dump({"name": "g", "scenarios": [path], "planners": ["astar"]}))
    runs = [
        ["validate", path],
        ["study", path, "--out", str(tmp_path / "s1")],
        ["study", str(grid), "--out", str(tmp_path / "s2")],
        ["localize", "--scenario", path, *ranges, "--out", str(tmp_path / "l0")],
        [*loc, "--ranges", path, "--out", str(tmp_path / "l1")],
        [*loc, *ranges, "--anchors", path, "--out", str(tmp_path / "l2")],
        [*loc, *ranges, "--truth", path, "--out", str(tmp_path / "l3")],
        [*loc, *ranges, "--odometry", path, "--estimator", "smoothing", "--out", l4],
        ["localize", "--pyfg", path, "--out", str(tmp_path / "l5")],
    ]
    for argv in runs:
        capsys.readouterr()
        assert main([*argv, "-q"] if argv[0] == "localize" else argv) == 2, argv
        line = _one_error(capsys.readouterr().err)
        assert f"{path}: is {kind}" in line and "expected a regular file" in line, (argv, line)


def test_input_files_over_the_limit_are_refused(tmp_path, fifo):
    f = tmp_path / "f.txt"
    f.write_text("0123456789a")
    assert read_input_text(f, limit=11) == "0123456789a"
    assert check_input_file(f, limit=11) == f
    with pytest.raises(InputError, match="is 11 bytes, larger than the limit of 10 bytes"):
        read_input_text(f, limit=10)
    with pytest.raises(InputError, match="larger than the limit"):
        check_input_file(f, limit=10)
    with pytest.raises(InputError, match="no such file"):
        check_input_file(tmp_path / "none")
    with pytest.raises(InputError, match="is a directory"):
        read_input_text(tmp_path)
    with pytest.raises(InputError, match="is a FIFO"):
        read_input_text(fifo)
    (tmp_path / "bin").write_bytes(b"\xff\xfe")
    with pytest.raises(InputError, match="not UTF-8"):
        read_input_text(tmp_path / "bin")


# ---------------------------------------------------------------------------------------------
# The Python API: wrong types are InputError, never a raw exception


def test_localize_log_wrong_types_are_input_errors(scn):
    ranges = pd.DataFrame({"t": [0, 0, 0], "robot_a": ["a0", "a1", "a2"], "robot_b": "r0"})
    ranges["range"] = [5.0, 12.0, 14.0]
    cases = [
        ({"anchors": np.zeros((1, 3, 2))}, ranges, "anchors.csv: expected a pandas DataFrame"),
        ({}, ranges.assign(robot_a=None), "ranges.csv line 2: robot_a: no robot name"),
        ({}, pd.concat([ranges, ranges[["range"]]], axis=1), "column 'range' twice"),
        (
            {"estimator": "smoothing", "odometry": np.zeros((3, 3))},
            ranges,
            "odometry: expected shape (0, 4, 2), got (3, 3)",
        ),
        ({"estimator": "smoothing", "odometry_sigma": "x"}, ranges, "odometry_sigma: expected"),
    ]
    for kwargs, frame, text in cases:
        with pytest.raises(InputError, match=re.escape(text)):
            localize_log(scn, frame, **kwargs)
