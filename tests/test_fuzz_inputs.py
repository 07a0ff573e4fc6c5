"""Fuzzing the command line with hostile scenarios, trajectories, plan.json files and arguments.

Whatever the input, ``lcgp`` must end with exit code 0, 1 or 2; on 2 it prints exactly one
line ``error: <field>: <problem>`` on stderr; it never prints a traceback, and it writes only
below the output path it was given. The strategies mutate real files (case1, a plan of it) in
the ways a systematic attack did: wrong types, huge, tiny, NaN and negative numbers, unknown
and duplicate keys, deep nesting, aliases, ragged CSV rows, JSON that is not an object, and
argument values of every wrong kind. Every run is seeded (``derandomize``), and bounded.
"""

from __future__ import annotations

import copy
import json
import os
import re
import tempfile
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lcgp_gtsam.cli.main import main
from lcgp_gtsam.model.bundled import find_bundled

CASE1_TEXT = find_bundled("case1").read_text(encoding="utf-8")
CASE1 = yaml.safe_load(CASE1_TEXT)
ERROR_LINE = re.compile(r"^error: \S[^\n]*: [^\n]+$")

FUZZ = settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def files_below(root: Path) -> set[Path]:
    return {p for p in root.rglob("*")}


def run_cli(capsys, argv: list[str], root: Path, outputs: tuple[Path, ...] = ()) -> int:
    """Run ``lcgp argv`` in ``root``; assert the exit code, stderr and written-files contract."""
    before = files_below(root)
    cwd = os.getcwd()
    os.chdir(root)
    try:
        code = main(argv)
    finally:
        os.chdir(cwd)
    _out, err = capsys.readouterr()
    assert code in (0, 1, 2), (argv, code, err)
    assert "Traceback" not in err, err
    if code == 2:
        lines = err.strip().splitlines()
        assert len(lines) == 1, (argv, err)
        assert ERROR_LINE.match(lines[0]), lines[0]
        assert len(lines[0]) < 600, lines[0][:200]
    new = files_below(root) - before
    for p in new:
        assert any(p == o or o in p.parents for o in outputs), (argv, p)
    return code


# -- hostile values ---------------------------------------------------------------------------

HOSTILE_NUMBERS = st.one_of(
    st.sampled_from(
        [0, -1, 1, 10**9, 10**18, 2**64, -(10**9), 1e-200, 1e-160, 1e308, -1e308, 1e-320]
    ),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**12), max_value=10**12),
)
LEAVES = st.one_of(
    st.none(),
    st.booleans(),
    HOSTILE_NUMBERS,
    st.text(max_size=12),
    st.sampled_from(["NA", "nan", "None", "007", "1.0", "", " ", "x" * 300]),
)
HOSTILE = st.recursive(
    LEAVES,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=10,
)


def paths_of(data: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path (keys and indices) into nested plain data."""
    out = [prefix] if prefix else []
    if isinstance(data, dict):
        for k, v in data.items():
            out.extend(paths_of(v, (*prefix, k)))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            out.extend(paths_of(v, (*prefix, i)))
    return out


CASE1_PATHS = paths_of(CASE1)


def set_path(data: Any, path: tuple, value: Any) -> None:
    for key in path[:-1]:
        data = data[key]
    data[path[-1]] = value


def del_path(data: Any, path: tuple) -> None:
    for key in path[:-1]:
        data = data[key]
    del data[path[-1]]


def deep(depth: int, kind: str) -> str:
    if kind == "list":
        return "[" * depth + "]" * depth
    return "{a: " * depth + "1" + "}" * depth


#: Text-level attacks of the families found so far (each a function of case1's text).
TEXT_ATTACKS = [
    lambda t: t + "sensing_radius: 2.0\n",  # duplicate key
    lambda t: t.replace("  anchor: false\n", "  anchor: false\n  anchor: true\n", 1),
    lambda t: t.replace("name: case1-rectangle-6robots", "name: " + deep(10**5, "list")),
    lambda t: t.replace("name: case1-rectangle-6robots", "name: " + deep(5000, "map")),
    lambda t: t.replace(
        "name: case1-rectangle-6robots",
        "name: [&a [x,x,x,x,x,x,x,x,x,x], &b [*a,*a,*a,*a,*a,*a,*a,*a,*a,*a], "
        "&c [*b,*b,*b,*b,*b,*b,*b,*b,*b,*b], &d [*c,*c,*c,*c,*c,*c,*c,*c,*c,*c], "
        "&e [*d,*d,*d,*d,*d,*d,*d,*d,*d,*d], &f [*e,*e,*e,*e,*e,*e,*e,*e,*e,*e], "
        "&g [*f,*f,*f,*f,*f,*f,*f,*f,*f,*f]]",
    ),
    lambda t: t.replace("name: case1-rectangle-6robots", "name: &n [1, *n]"),
    lambda t: t.replace("seed: 0", "seed: 2020-13-45"),
    lambda t: t.replace("seed: 0", "seed: !!python/object:os.system 1"),
    lambda t: t.replace("seed: 0", "seed: 1" + "0" * 5000),
    lambda t: t[: len(t) // 2],
    lambda t: "\t" + t,
    lambda t: t.replace("samples: 850", "samples: 1000000000"),
    lambda t: t.replace("samples: 850", "samples: 1000000"),
    lambda t: t.replace("count: 70", "count: 100000000", 1),
    lambda t: t.replace("sigma: 0.25", "sigma: 1.0e-200"),
    lambda t: t.replace("margin: 0.1", "margin: 100"),
    lambda t: t.replace("x: [0.0, 35.0]", "x: [-1.0e+308, 1.0e+308]"),
]

STRUCTURED = st.one_of(
    st.tuples(st.just("set"), st.sampled_from(CASE1_PATHS), HOSTILE),
    st.tuples(st.just("del"), st.sampled_from(CASE1_PATHS), st.none()),
    st.tuples(st.just("add"), st.text(min_size=1, max_size=8), HOSTILE),
)


@FUZZ
@given(
    mutations=st.lists(STRUCTURED, min_size=1, max_size=3),
    attack=st.none() | st.sampled_from(range(len(TEXT_ATTACKS))),
)
def test_fuzz_scenarios(tmp_path, capsys, mutations, attack):
    data = copy.deepcopy(CASE1)
    for op, path, value in mutations:
        try:
            if op == "set":
                set_path(data, path, value)
            elif op == "del":
                del_path(data, path)
            else:
                data[path] = value
        except (KeyError, IndexError, TypeError):
            pass  # an earlier mutation removed the path
    text = yaml.safe_dump(data, sort_keys=False)
    if attack is not None:
        text = TEXT_ATTACKS[attack](text)
    with tempfile.TemporaryDirectory(dir=tmp_path) as d:
        root = Path(d)
        (root / "s.yaml").write_text(text, encoding="utf-8")
        code = run_cli(capsys, ["validate", "s.yaml"], root)
        assert code in (0, 2)


@pytest.mark.parametrize("attack", range(len(TEXT_ATTACKS)))
def test_every_text_attack_is_one_line(tmp_path, capsys, attack):
    (tmp_path / "s.yaml").write_text(TEXT_ATTACKS[attack](CASE1_TEXT), encoding="utf-8")
    assert run_cli(capsys, ["validate", "s.yaml"], tmp_path) == 2


# -- plan directories: trajectories.csv and plan.json ----------------------------------------


class PlanFiles(dict):
    """The files of a plan directory by name (a short repr for failure reports)."""

    def __repr__(self) -> str:
        return f"<plan files {sorted(self)}>"


@pytest.fixture(scope="module")
def plan_files(tmp_path_factory) -> PlanFiles:
    out = tmp_path_factory.mktemp("fuzzplan") / "p"
    assert main(["plan", "case1", "--out", str(out), "--max-orderings", "1"]) == 0
    return PlanFiles({p.name: p.read_bytes() for p in out.iterdir()})


CELLS = st.sampled_from(
    [
        "",
        "nan",
        "NA",
        "None",
        "inf",
        "-inf",
        "-1",
        "1e9",
        "1000000000",
        "two",
        "1.5",
        "007",
        '"',
        ",",
        "r0",
        "r9",
        "0",
        "1e400",
        "\x00",
        "é",
    ]
) | st.text(max_size=6)


@st.composite
def csv_mutation(draw) -> tuple[str, Any, Any, Any]:
    kind = draw(st.sampled_from(["cell", "drop", "dup", "extra", "truncate", "append", "header"]))
    return kind, draw(st.integers(0, 10**6)), draw(st.integers(0, 4)), draw(CELLS)


def mutate_csv(text: str, mutations) -> str:
    lines = text.splitlines()
    for kind, row, col, cell in mutations:
        k = row % len(lines) if lines else 0
        if not lines:
            lines = [cell]
        elif kind == "cell":
            cells = lines[k].split(",")
            cells[col % len(cells)] = cell
            lines[k] = ",".join(cells)
        elif kind == "drop":
            del lines[k]
        elif kind == "dup":
            lines.insert(k, lines[k])
        elif kind == "extra":
            lines[k] += "," + cell
        elif kind == "truncate":
            lines = lines[:k]
        elif kind == "append":
            lines.append(f"{cell},{row},1.0,1.0")
        else:
            lines[0] = lines[0].replace(["robot", "t", "x", "y", "y"][col], cell or "q", 1)
    return "\n".join(lines) + "\n"


def write_plan_dir(root: Path, files: dict[str, bytes]) -> Path:
    d = root / "plan"
    d.mkdir()
    for name, content in files.items():
        (d / name).write_bytes(content)
    return d


@settings(FUZZ, max_examples=25)
@given(mutations=st.lists(csv_mutation(), min_size=1, max_size=3))
def test_fuzz_trajectories_csv(tmp_path, capsys, plan_files, mutations):
    text = mutate_csv(plan_files["trajectories.csv"].decode(), mutations)
    with tempfile.TemporaryDirectory(dir=tmp_path) as d:
        root = Path(d)
        write_plan_dir(root, {**plan_files, "trajectories.csv": text.encode()})
        run_cli(capsys, ["check", "plan"], root)


JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner),
    max_leaves=8,
)
PLAN_KEYS = ["planner", "success", "orderings", "robots", "timing_s", "lambda_min", "reason"]


@st.composite
def plan_json(draw, base: dict) -> bytes:
    kind = draw(st.sampled_from(["value", "key", "raw", "whole"]))
    if kind == "raw":
        return draw(
            st.sampled_from([b"[1, 2]", b"null", b"\xff\xfe", b"[" * 10**5, b"{", b"", b"1e999"])
            | st.binary(max_size=20)
        )
    if kind == "whole":
        return json.dumps(draw(JSON_VALUES)).encode()
    meta = copy.deepcopy(base)
    if kind == "key":
        meta.pop(draw(st.sampled_from(PLAN_KEYS)), None)
    else:
        meta[draw(st.sampled_from(PLAN_KEYS))] = draw(JSON_VALUES | st.just("false"))
    return json.dumps(meta).encode()


@settings(FUZZ, max_examples=25)
@given(data=st.data())
def test_fuzz_plan_json(tmp_path, capsys, plan_files, data):
    base = json.loads(plan_files["plan.json"])
    content = data.draw(plan_json(base))
    command = data.draw(st.sampled_from(["check", "evaluate"]))
    argv = [command, "plan"] + (["--trials", "1", "-q"] if command == "evaluate" else [])
    with tempfile.TemporaryDirectory(dir=tmp_path) as d:
        root = Path(d)
        write_plan_dir(root, {**plan_files, "plan.json": content})
        run_cli(capsys, argv, root, outputs=(root / "plan" / "evaluation",))


# -- argument lists ---------------------------------------------------------------------------

BAD_VALUES = st.sampled_from(
    [
        "-1",
        "0",
        "abc",
        "nan",
        "inf",
        "",
        "1e9",
        "1000000000",
        "-0",
        "2.5",
        "auto",
        "file",
        "r0,r0",
        "bogus",
        "--out",
        "-O",
    ]
)
TEMPLATES: list[tuple[list[str], dict[str, str]]] = [
    (
        ["plan", "case1", "--out", "OUT", "--max-orderings", "1"],
        {
            "--seed": "V",
            "--anchor-release": "V",
            "--order": "V",
            "--search": "V",
            "--objective": "V",
            "--time-limit": "V",
            "--max-orderings": "V",
            "--planner": "V",
            "-O": "V",
        },
    ),
    (["check", "PLAN"], {"--motion": "V"}),
    (
        ["evaluate", "PLAN", "-q", "--trials", "1"],
        {"--trials": "V", "--seed": "V", "--workers": "V", "--init": "V", "--out": "OUT"},
    ),
    (["show", "case1", "-o", "OUT.png"], {"--format": "V", "-o": "OUT"}),
    (["validate", "V"], {}),
    (["reproduce", "--out", "OUT"], {"--trials": "V"}),
]


@settings(FUZZ, max_examples=30)
@given(data=st.data())
def test_fuzz_arguments(tmp_path, capsys, plan_files, data):
    base, options = data.draw(st.sampled_from(TEMPLATES))
    argv = list(base)
    flags = data.draw(st.lists(st.sampled_from(sorted(options) or ["--bogus"]), max_size=2))
    for flag in flags:
        argv += [flag, "V"]
    if base[0] == "reproduce" and not flags:
        argv += ["--trials", "abc"]  # reproduce runs the paper: only its argument errors here
    with tempfile.TemporaryDirectory(dir=tmp_path) as d:
        root = Path(d)
        write_plan_dir(root, plan_files)
        out = root / "out"
        argv = [
            data.draw(BAD_VALUES)
            if a == "V"
            else a.replace("OUT", str(out)).replace("PLAN", "plan")
            for a in argv
        ]
        if base[0] == "reproduce" and "--trials" in argv:
            i = argv.index("--trials") + 1
            if i < len(argv) and argv[i].isdigit():
                argv[i] = "abc"
        if base[0] == "plan":
            argv += ["--time-limit", "20"] if "--time-limit" not in argv else []
        outputs = (out, root / "out.png", root / "plan" / "evaluation")
        run_cli(capsys, argv, root, outputs=outputs)


@pytest.mark.parametrize(
    "argv",
    [
        ["plan", "case1", "--seed", "-1", "--out", "out"],
        ["plan", "case1", "--anchor-release", "1000000000", "--out", "out"],
        ["plan", "case1", "--max-orderings", "abc", "--out", "out"],
        ["plan", "case1"],
        ["reproduce", "--trials", "abc"],
        ["check", "plan", "--motion", "bogus"],
        ["plan", "case1", "--out", "plan/plan.json"],
        ["evaluate", "plan", "--trials", "1", "--out", "plan/plan.json"],
        ["show", "case1", "-o", "plan"],
        ["show", "case1", "-o", "plan/plan.json/x.png"],
    ],
)
def test_argument_families_exit_2(tmp_path, capsys, plan_files, argv):
    write_plan_dir(tmp_path, plan_files)
    assert run_cli(capsys, argv, tmp_path, outputs=(tmp_path / "out",)) == 2
