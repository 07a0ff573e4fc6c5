"""Fuzzing range logs, study grids and output folders.

The contract of every command (as in ``test_fuzz_inputs``): exit code 0, 1 or 2; on 2 exactly
one line ``error: <field>: <problem>``; never a traceback; nothing written outside the output
path it was given. And for output folders: whatever a folder holds already (a user's files
under the names lcgp writes, folders of other kinds, lock files of live, dead or foreign
processes, garbage), a writer without ``--force`` never changes or removes a file it did not
write itself. Every run is seeded (``derandomize``) and bounded.
"""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from test_evaluation import make_scenario, straight_trajectories

from lcgp_gtsam._atomic import LOCK_NAME
from lcgp_gtsam.cli.main import main
from lcgp_gtsam.io.plan_dir import write_trajectories

ERROR_LINE = re.compile(r"^error: \S[^\n]*: [^\n]+$")

FUZZ = settings(
    max_examples=25,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def files_below(root: Path) -> dict[Path, bytes | None]:
    """Every path below ``root``: a file's bytes, None for a folder."""
    return {p: (p.read_bytes() if p.is_file() else None) for p in root.rglob("*")}


def run_cli(capsys, argv: list[str], root: Path, output: Path) -> tuple[int, str]:
    """Run ``lcgp argv`` in ``root``; assert the exit code, stderr and written-files contract
    (nothing new or changed outside ``output``). Returns (exit code, stderr)."""
    before = files_below(root)
    cwd = os.getcwd()
    os.chdir(root)
    try:
        code = main(argv)
    finally:
        os.chdir(cwd)
    _out, err = capsys.readouterr()
    event(f"{argv[0]}: exit {code}")
    assert code in (0, 1, 2), (argv, code, err)
    assert "Traceback" not in err, err
    if code == 2:
        lines = [ln for ln in err.strip().splitlines() if not ln.startswith("lcgp: warning")]
        assert len(lines) == 1, (argv, err)
        assert ERROR_LINE.match(lines[0]), lines[0]
    after = files_below(root)
    for p, content in after.items():
        if p == output or output in p.parents:
            continue
        assert p in before and before[p] == content, (argv, p)
    return code, err


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    """A tiny plan folder (three anchors, two robots, 6 timesteps) and its range log."""
    root = tmp_path_factory.mktemp("fuzz-folders")
    scn = make_scenario()
    plan = root / "plan"
    plan.mkdir()
    (plan / "scenario.yaml").write_text(scn.to_yaml())
    write_trajectories(plan / "trajectories.csv", scn.robot_names, straight_trajectories(scn, 6))
    log = root / "log"
    assert main(["simulate-ranges", str(plan), "--out", str(log), "--seed", "3", "-q"]) == 0
    return {"plan": plan, "log": log, "scenario": plan / "scenario.yaml"}


@pytest.fixture
def workdirs(tmp_path: Path) -> Callable[[], Path]:
    """A fresh folder per call (hypothesis runs many examples in one test call, with one
    value of each function-scoped fixture)."""

    def fresh() -> Path:
        return Path(tempfile.mkdtemp(dir=tmp_path, prefix="example-"))

    return fresh


# -- range logs -------------------------------------------------------------------------------

CELLS = st.one_of(
    st.sampled_from(
        ["", "nan", "inf", "-inf", "-1", "0", "1e308", "-1e-320", "1e12", "x", '"', "a,b"]
    ),
    st.sampled_from([" a0 ", "r0\r", "a0\n", "r 1", "nan", "007", "'r0'", "\x00"]),
    st.integers(min_value=-(10**30), max_value=10**30).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
)
# t stays small: the cost of a log's time span is another concern than its values
TIMES = st.one_of(st.integers(min_value=-3, max_value=40).map(str), st.sampled_from(["1.5", ""]))


@st.composite
def table_mutation(draw: st.DrawFn) -> tuple[str, int, int, str]:
    """(kind, row, column, text): a change of one CSV table."""
    kind = draw(
        st.sampled_from(["cell", "time", "drop_row", "dup_row", "drop_col", "header", "ragged"])
    )
    text = draw(TIMES) if kind == "time" else draw(CELLS)
    return kind, draw(st.integers(0, 60)), draw(st.integers(0, 5)), text


def mutate_csv(text: str, mutations: list[tuple[str, int, int, str]]) -> str:
    lines = text.splitlines()
    header, rows = lines[0].split(","), [ln.split(",") for ln in lines[1:]]
    for kind, r, c, cell in mutations:
        if not rows:
            break
        r %= len(rows)
        if kind == "cell":
            rows[r][c % len(rows[r])] = cell
        elif kind == "time" and "t" in header:
            rows[r][header.index("t") % len(rows[r])] = cell
        elif kind == "drop_row":
            rows.pop(r)
        elif kind == "dup_row":
            rows.insert(r, list(rows[r]))
        elif kind == "drop_col" and len(header) > 1:
            c %= len(header)
            header.pop(c)
            rows = [row[:c] + row[c + 1 :] for row in rows]
        elif kind == "header":
            header[c % len(header)] = cell
        elif kind == "ragged":
            rows[r] = [*rows[r], cell]
    return "\n".join(",".join(x) for x in [header, *rows]) + "\n"


@FUZZ
@given(
    which=st.sampled_from(["ranges.csv", "anchors.csv"]),
    mutations=st.lists(table_mutation(), min_size=1, max_size=3),
    estimator=st.sampled_from(["snapshot", "smoothing"]),
)
def test_fuzz_range_logs(inputs, workdirs, capsys, which, mutations, estimator):
    workdir = workdirs()
    log = inputs["log"]
    for name in ("ranges.csv", "anchors.csv"):
        text = (log / name).read_text()
        (workdir / name).write_text(mutate_csv(text, mutations) if name == which else text)
    out = workdir / "out"
    argv = ["localize", "--scenario", str(inputs["scenario"]), "--ranges", "ranges.csv"]
    argv += ["--anchors", "anchors.csv", "--out", "out", "-q", "--estimator", estimator]
    if estimator == "smoothing":
        argv += ["--odometry-sigma", "0.5"]
    code, _ = run_cli(capsys, argv, workdir, out)
    if code == 0:
        summary = json.loads((out / "summary.json").read_text())
        assert summary["kind"] == "lcgp-localize"
        assert (out / "estimates.csv").is_file()


# -- study grids ------------------------------------------------------------------------------

GRID_KEYS = ["name", "scenarios", "planners", "settings", "seeds", "trials", "init", "rules"]
GRID_VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.sampled_from([0, -1, 2, 10**30, 1.5, float("nan"), "", "x", "astar", "case1"]),
    st.sampled_from([[], [0, 0], [-1], ["astar", "astar"], [None], {"a": 1}, {"e_bound": []}]),
    st.sampled_from([{"e_bound": [0.1, 0.1]}, {"e_bound": "x"}, {"sigma": [-1]}, {"": 1}]),
)


@FUZZ
@given(
    changes=st.dictionaries(
        st.one_of(st.sampled_from(GRID_KEYS), st.sampled_from(["extra", "save_plans"])),
        GRID_VALUES,
        max_size=2,
    ),
    drop=st.lists(st.sampled_from(GRID_KEYS), max_size=2),
)
def test_fuzz_study_grids(inputs, workdirs, capsys, changes, drop):
    workdir = workdirs()
    (workdir / "tiny.yaml").write_text(inputs["scenario"].read_text())
    grid: dict = {
        "name": "fuzz",
        "scenarios": ["tiny.yaml"],
        "planners": ["astar"],
        "seeds": [0],
        "trials": 0,
    }
    for key in drop:
        grid.pop(key, None)
    grid.update(changes)
    if isinstance(grid.get("trials"), int) and not isinstance(grid["trials"], bool):
        grid["trials"] = min(grid["trials"], 2)  # a valid grid stays quick
    if isinstance(grid.get("seeds"), int) and not isinstance(grid["seeds"], bool):
        grid["seeds"] = min(grid["seeds"], 2)
    (workdir / "grid.yaml").write_text(yaml.safe_dump(grid))
    out = workdir / "out"
    code, _ = run_cli(capsys, ["study", "grid.yaml", "--out", "out", "-q"], workdir, out)
    if code == 0:  # a study that ran resumes to the same table
        table = (out / "study.csv").read_text()
        again, _ = run_cli(
            capsys, ["study", "grid.yaml", "--out", "out", "-q", "--resume"], workdir, out
        )
        assert again == 0
        assert (out / "study.csv").read_text() == table


# -- output folders ---------------------------------------------------------------------------

#: Names a user may have given own files, several of them names lcgp writes.
USER_NAMES = [
    "summary.json",
    "errors.csv",
    "trials.csv",
    "estimates.csv",
    "ranges.csv",
    "positions.csv",
    "snapshots.png",
    "study.csv",
    "runs.csv",
    "notes.txt",
]
CONTENTS = st.one_of(
    st.binary(max_size=40),
    st.sampled_from(
        [
            b"{}",
            b"[]",
            b'{"kind": "mine"}',
            b'{"kind": 3}',
            b'{"files": {"a": "notes.txt"}}',
            b"t,robot\n0,a0\n",
        ]
    ),
)
LOCKS = st.sampled_from(["none", "garbage", "dead", "live", "foreign"])
WRITERS = ["plan", "evaluate", "export", "simulate-ranges", "localize", "study", "execute"]


def writer_argv(command: str, inputs: dict[str, Path], out: str) -> list[str]:
    plan, log = str(inputs["plan"]), inputs["log"]
    return {
        "plan": ["plan", str(inputs["scenario"]), "--planner", "astar", "--out", out],
        "evaluate": ["evaluate", plan, "--trials", "1", "-q", "--out", out],
        "export": ["export", plan, "--format", "csv", "--out", out],
        "simulate-ranges": ["simulate-ranges", plan, "--out", out, "-q"],
        "localize": [
            "localize",
            "--scenario",
            str(log / "scenario.yaml"),
            "--ranges",
            str(log / "ranges.csv"),
            "--out",
            out,
            "-q",
        ],
        "study": ["study", "grid.yaml", "--out", out, "-q"],
        "execute": ["execute", plan, "--runs", "1", "--out", out, "-q"],
    }[command]


@pytest.fixture(scope="module")
def live_pid() -> Iterator[int]:
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    yield proc.pid
    proc.kill()
    proc.wait()


@FUZZ
@given(
    command=st.sampled_from(WRITERS),
    user_files=st.dictionaries(st.sampled_from(USER_NAMES), CONTENTS, max_size=3),
    sub=st.sampled_from([None, "evaluation", "figures", "deep/er"]),
    lock=LOCKS,
    lock_beside=st.booleans(),
)
def test_fuzz_output_folders_never_lose_a_users_file(
    inputs, workdirs, live_pid, capsys, command, user_files, sub, lock, lock_beside
):
    workdir = workdirs()
    grid = {"name": "f", "scenarios": [str(inputs["scenario"])], "planners": ["astar"]}
    (workdir / "grid.yaml").write_text(yaml.safe_dump({**grid, "trials": 0}))
    out = workdir / "out"
    out.mkdir()
    theirs = out / sub if sub else out
    theirs.mkdir(parents=True, exist_ok=True)
    for name, content in user_files.items():
        (theirs / name).write_bytes(content)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    line = {
        "garbage": "not a lock",
        "dead": f"{dead.pid} {socket.gethostname()} 0\n",
        "live": f"{live_pid} {socket.gethostname()} 0\n",
        "foreign": f"{live_pid} another-host.example 0\n",
    }.get(lock)
    lock_path = workdir / f".out{LOCK_NAME}" if lock_beside else out / LOCK_NAME
    if line is not None:
        lock_path.write_text(line)
        os.utime(lock_path, (0, 0))  # an old lock file: garbage in it is stale
    mine = {p: p.read_bytes() for p in out.rglob("*") if p.is_file() and p != lock_path}
    code, err = run_cli(capsys, writer_argv(command, inputs, "out"), workdir, out)
    for p, content in mine.items():  # a user's files: never changed, never removed
        assert p.is_file() and p.read_bytes() == content, (command, p, code, err)
    if lock in ("live", "foreign"):  # a lock of a live or a foreign process is never taken
        assert code == 2, (command, err)
        assert lock_path.read_text() == line
    if mine and code == 0:  # only a folder with nothing of the user's is written
        pytest.fail(f"{command} wrote into {out} beside {sorted(map(str, mine))}")
