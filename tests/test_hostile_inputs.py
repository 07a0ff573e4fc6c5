"""Hostile input: every mistake is one ``error: field: problem`` line and exit 2.

Each test here is a case a systematic attack found (a hang, a traceback, a huge allocation or a
silently wrong answer); the bad scenario files of the same families are in
``tests/bad_scenarios`` (checked by ``test_scenario.py``).
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from lcgp_gtsam.cli.main import main
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.io.plan_dir import load_plan_dir
from lcgp_gtsam.model.bundled import find_bundled
from lcgp_gtsam.model.scenario import Scenario, load_scenario, parse_scenario
from lcgp_gtsam.model.schema import MAX_ROBOTS

CASE1 = yaml.safe_load(find_bundled("case1").read_text(encoding="utf-8"))


def case1(**changes) -> dict:
    data = copy.deepcopy(CASE1)
    data.update(changes)
    return data


def one_error_line(capsys, argv: list[str]) -> str:
    """Run the CLI; assert exit 2 with exactly one ``error:`` line on stderr; return it."""
    code = main(argv)
    _out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1, err
    assert lines[0].startswith("error: "), err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory) -> Path:
    """A plan of case1 (one ordering), written by ``lcgp plan``."""
    out = tmp_path_factory.mktemp("plan") / "case1"
    assert main(["plan", "case1", "--out", str(out), "--max-orderings", "1"]) == 0
    return out


def copy_plan(src: Path, dst: Path) -> Path:
    dst.mkdir()
    for f in src.iterdir():
        (dst / f.name).write_bytes(f.read_bytes())
    return dst


# -- YAML structure: aliases, depth, duplicate keys -------------------------------------------


def test_alias_with_many_leaves_gives_a_short_message(tmp_path, capsys):
    # 10^5 leaves (under the node limit): the message shows a truncated value, not all of it
    parts = ['&a ["lol","lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for prev, name in zip("abcd", "bcde", strict=True):
        parts.append(f"&{name} [{', '.join([f'*{prev}'] * 10)}]")
    rest = {k: v for k, v in CASE1.items() if k != "name"}
    text = "name: [" + ", ".join(parts) + "]\n" + yaml.safe_dump(rest)
    path = tmp_path / "leaves.yaml"
    path.write_text(text)
    line = one_error_line(capsys, ["validate", str(path)])
    assert len(line) < 200
    assert line.startswith("error: name: expected a non-empty string, got [[")


def test_alias_bomb_is_rejected_while_composing(tmp_path, capsys):
    path = Path(__file__).parent / "bad_scenarios" / "alias_bomb.yaml"
    line = one_error_line(capsys, ["validate", str(path)])
    assert "expands to more than" in line


@pytest.mark.parametrize(
    "text",
    [
        "name: " + "[" * 100_000 + "]" * 100_000,
        "name: " + "{a: " * 5000 + "1" + "}" * 5000,
        "".join(" " * k + "a:\n" for k in range(5000)) + " " * 5000 + "a: 1\n",
    ],
    ids=["list-1e5", "flow-map-5000", "block-map-5000"],
)
def test_deep_nesting_is_one_line(tmp_path, capsys, text):
    path = tmp_path / "deep.yaml"
    path.write_text(text)
    assert "nested deeper than" in one_error_line(capsys, ["validate", str(path)])


def test_duplicate_key_names_key_and_lines():
    text = yaml.safe_dump(case1()) + "sensing_radius: 2.0\n"
    with pytest.raises(InputError) as info:
        parse_scenario(text)
    assert info.value.field == "sensing_radius"
    assert "duplicate key at line" in info.value.problem


# -- limits -----------------------------------------------------------------------------------


def grid_robots(n: int) -> list[dict]:
    side = int(np.ceil(np.sqrt(n)))
    robots = []
    for k in range(n):
        x, y = 1.0 + 2.0 * (k % side), 1.0 + 2.0 * (k // side)
        robots.append({"name": f"r{k}", "start": [x, y], "goal": [x + 1.0, y], "anchor": k < 3})
    return robots


def grid_scenario(n: int) -> dict:
    side = 2.0 * np.ceil(np.sqrt(n)) + 2.0
    return {
        "name": "grid",
        "bounds": {"x": [0.0, side], "y": [0.0, side]},
        "robots": grid_robots(n),
    }


def test_the_robot_limit_itself_validates():
    scn = Scenario.from_dict(grid_scenario(MAX_ROBOTS))
    assert len(scn.robots) == MAX_ROBOTS


def test_more_robots_than_the_limit():
    with pytest.raises(InputError) as info:
        Scenario.from_dict(grid_scenario(MAX_ROBOTS + 1))
    assert info.value.field == "robots" and "limit" in info.value.problem


@pytest.mark.parametrize("which", ["start", "goal"])
def test_separation_reports_the_pair_a_full_scan_finds(which):
    # against brute force over every pair, scanned i ascending, then j < i
    rng = np.random.default_rng(7)
    found = 0
    for _ in range(30):
        data = grid_scenario(40)
        robots = data["robots"]
        for _k in range(int(rng.integers(0, 4))):
            a, b = rng.choice(len(robots), 2, replace=False)
            step = rng.uniform(0.0, 0.45) * np.array([1.0, 0.0]) if rng.random() < 0.8 else 0.0
            robots[a][which] = (np.array(robots[b][which]) + step).tolist()
        pts = np.array([r[which] for r in robots])
        first = None
        for i in range(len(pts)):
            for j in range(i):
                if first is None and np.linalg.norm(pts[i] - pts[j]) < 2 * 0.2:
                    first = (i, j)
        if first is None:
            Scenario.from_dict(data)
            continue
        found += 1
        with pytest.raises(InputError) as info:
            Scenario.from_dict(data)
        i, j = first
        assert info.value.field == f"robots[{i}].{which}"
        assert f" r{j}" in info.value.problem or f"with r{j}" in info.value.problem
    assert found >= 10


# -- trajectories, plan.json, the plan directory ----------------------------------------------


def names_scenario(names: list[str]) -> dict:
    data = case1()
    for r, name in zip(data["robots"], names, strict=True):
        r["name"] = name
    return data


@pytest.mark.parametrize(
    "names",
    [["NA", "nan", "None", "007", "1.0", "2.5"], ["1", "2", "3", "4", "5", "0"]],
    ids=["na-like", "numeric"],
)
def test_robot_names_that_look_like_numbers_round_trip(tmp_path, capsys, names):
    scn_file = tmp_path / "names.yaml"
    scn_file.write_text(yaml.safe_dump(names_scenario(names)))
    out = tmp_path / "plan"
    assert main(["plan", str(scn_file), "--out", str(out), "--max-orderings", "1"]) == 0
    capsys.readouterr()
    assert main(["check", str(out)]) == 0, capsys.readouterr().err
    capsys.readouterr()
    assert main(["evaluate", str(out), "--trials", "1", "-q"]) == 0, capsys.readouterr().err


def edit_csv(plan: Path, tmp_path: Path, edit) -> Path:
    d = copy_plan(plan, tmp_path / "edited")
    f = d / "trajectories.csv"
    f.write_text(edit(f.read_text()))
    return d


@pytest.mark.parametrize(
    ("edit", "expect"),
    [
        (lambda s: s.replace("\nr3,5,", "\nr3,two,", 1), "t: must hold whole timesteps"),
        (lambda s: s + ",3,1.0,1.0\nzz,4,1.0,1.0\n", "robot: empty robot name in data row"),
        (lambda s: s + "r3,999,1.0,1.0,7.0\n", "not a readable CSV"),
        (lambda s: s + "r3\n", "t: must hold whole timesteps"),
        (lambda s: s + "r3,1000000000,1.0,1.0\n", "timestep {T} is missing"),
        (lambda s: s + "r3,-1,1.0,1.0\n", "negative timestep -1"),
        (lambda s: s + "r3,2.5,1.0,1.0\n", "must hold whole timesteps"),
        (lambda s: s + "r3,1e300,1.0,1.0\n", "must hold whole timesteps"),
        (lambda s: s.replace("\nr3,5,", "\nr3,,", 1), "must hold whole timesteps"),
    ],
    ids=[
        "t-word",
        "empty-robot",
        "ragged-long",
        "ragged-short",
        "t-huge",
        "t-negative",
        "t-fraction",
        "t-1e300",
        "t-empty",
    ],
)
def test_bad_trajectories_are_one_line(plan_dir, tmp_path, capsys, edit, expect):
    d = edit_csv(plan_dir, tmp_path, edit)
    line = one_error_line(capsys, ["check", str(d)])
    # {T}: the plan's own number of timesteps, the first one missing after the huge one
    steps = len(load_plan_dir(plan_dir)[1][0])
    assert expect.format(T=steps) in line


@pytest.mark.parametrize(
    ("content", "expect"),
    [
        (b"[1, 2]", "expected a JSON object, got list"),
        (b"null", "expected a JSON object, got NoneType"),
        (b'{"planner": "lcgp", "success": \xff}', "not UTF-8"),
        (b"[" * 100_000, "plan.json"),
        (b'{"planner": 7}', "planner: must be a string"),
    ],
    ids=["list", "null", "latin1", "deep", "planner-int"],
)
@pytest.mark.parametrize("command", ["check", "evaluate"])
def test_bad_plan_json_is_one_line(plan_dir, tmp_path, capsys, content, expect, command):
    d = copy_plan(plan_dir, tmp_path / "p")
    (d / "plan.json").write_bytes(content)
    argv = [command, str(d)] + (["--trials", "1", "-q"] if command == "evaluate" else [])
    assert expect in one_error_line(capsys, argv)


@pytest.mark.parametrize("command", ["check", "evaluate"])
def test_success_given_as_a_string_is_rejected(plan_dir, tmp_path, capsys, command):
    d = copy_plan(plan_dir, tmp_path / "p")
    meta = json.loads((d / "plan.json").read_text())
    meta["success"] = "false"
    (d / "plan.json").write_text(json.dumps(meta))
    argv = [command, str(d)] + (["--trials", "1", "-q"] if command == "evaluate" else [])
    assert "success: must be true or false" in one_error_line(capsys, argv)


def test_load_plan_result_rejects_malformed_plan_json(plan_dir, tmp_path):
    from lcgp_gtsam.io.plan_dir import load_plan_result

    d = copy_plan(plan_dir, tmp_path / "p")
    meta = json.loads((d / "plan.json").read_text())
    del meta["planner"]
    meta["orderings"] = [{"no": "order"}]
    (d / "plan.json").write_text(json.dumps(meta))
    with pytest.raises(InputError) as info:
        load_plan_result(d)
    assert "plan.json" in info.value.field and "malformed" in info.value.problem


# -- command-line arguments and output paths --------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "expect"),
    [
        (["plan", "case1", "--seed", "-1", "--out", "{tmp}/o"], "error: --seed: "),
        (
            ["plan", "case1", "--anchor-release", "1000000000", "--out", "{tmp}/o"],
            "error: --anchor-release: ",
        ),
        (["plan", "case1", "--max-orderings", "abc", "--out", "{tmp}/o"], "--max-orderings"),
        (["plan", "case1"], "--out"),
        (["reproduce", "--trials", "abc"], "--trials"),
        (["check", "{tmp}", "--motion", "bogus"], "--motion"),
    ],
    ids=["seed", "anchor-release", "max-orderings", "no-out", "trials", "motion"],
)
def test_bad_arguments_are_one_line(tmp_path, capsys, argv, expect):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert expect in one_error_line(capsys, argv)
    assert not (tmp_path / "o").exists()


def test_plan_out_below_a_file(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    out = tmp_path / "file" / "sub"
    line = one_error_line(capsys, ["plan", "case1", "--out", str(out), "--max-orderings", "1"])
    assert line.startswith("error: --out: ")


def test_plan_out_naming_a_file(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    out = tmp_path / "file"
    line = one_error_line(capsys, ["plan", "case1", "--out", str(out), "--max-orderings", "1"])
    assert str(out) in line
    assert (tmp_path / "file").read_text() == "x"


def test_evaluate_out_naming_a_file(plan_dir, tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    argv = ["evaluate", str(plan_dir), "--trials", "1", "-q", "--out", str(tmp_path / "file")]
    line = one_error_line(capsys, argv)
    assert "--out" in line and str(tmp_path / "file") in line


def test_plan_out_where_nothing_can_be_created(capsys):
    # /proc refuses new folders even to root (a read-only location that root cannot override)
    argv = ["plan", "case1", "--out", "/proc/lcgp-no-such-place/x", "--max-orderings", "1"]
    line = one_error_line(capsys, argv)
    assert line.startswith("error: --out: ") and "/proc/lcgp-no-such-place" in line


@pytest.mark.parametrize("target", ["dir", "dir.png", "file/x.png"])
def test_show_output_that_cannot_be_written(tmp_path, capsys, target):
    (tmp_path / "dir").mkdir()
    (tmp_path / "dir.png").mkdir()
    (tmp_path / "file").write_text("x")
    line = one_error_line(capsys, ["show", "case1", "-o", str(tmp_path / target)])
    assert line.startswith("error: --output: ")


# -- the Python API ---------------------------------------------------------------------------


def test_plan_validates_its_arguments():
    from lcgp_gtsam.planning import plan

    scn = load_scenario("case1")
    with pytest.raises(InputError) as info:
        plan("not a scenario")  # type: ignore[arg-type]
    assert info.value.field == "scenario"
    for kwargs, fld in [
        ({"seed": -1}, "seed"),
        ({"anchor_release": 10**9}, "anchor_release"),
        ({"max_orderings": "abc"}, "max_orderings"),
        ({"max_orderings": 0}, "max_orderings"),
        ({"order": "bogus"}, "order"),
    ]:
        with pytest.raises(InputError) as info:
            plan(scn, **kwargs)
        assert info.value.field == fld


@pytest.mark.parametrize(
    ("traj", "motion", "fld"),
    [
        (np.zeros((6, 3)), "roadmap", "trajectories"),
        (np.zeros((5, 3, 2)), "roadmap", "trajectories"),
        (np.zeros((6, 0, 2)), "roadmap", "trajectories"),
        (np.full((6, 2, 2), np.nan), "roadmap", "trajectories"),
        ("abc", "roadmap", "trajectories"),
        (None, "continuous", "trajectories"),
        (np.zeros((6, 2, 2)), "bogus", "motion"),
    ],
    ids=["2d", "robots", "no-steps", "nan", "text", "none", "motion"],
)
def test_check_trajectories_validates(traj, motion, fld):
    from lcgp_gtsam.planning.trajectory_check import check_trajectories

    with pytest.raises(InputError) as info:
        check_trajectories(load_scenario("case1"), traj, motion)
    assert info.value.field == fld


def test_check_trajectories_rejects_a_non_scenario():
    from lcgp_gtsam.planning.trajectory_check import check_trajectories

    with pytest.raises(InputError) as info:
        check_trajectories({"name": "x"}, np.zeros((1, 1, 2)))  # type: ignore[arg-type]
    assert info.value.field == "scenario"


@pytest.mark.parametrize("traj", ["abc", None, [[1, 2], [3]], np.zeros((6, 2))])
def test_evaluate_validates_trajectories(traj):
    from lcgp_gtsam.montecarlo.evaluation import evaluate

    with pytest.raises(InputError) as info:
        evaluate(load_scenario("case1"), traj, trials=1)
    assert info.value.field == "trajectories"


def test_range_noise_rejects_sigma_without_finite_weights():
    from lcgp_gtsam.model.noise import RangeNoise

    for sigma in (1e-200, 1e-160, 1e200):
        with pytest.raises(InputError) as info:
            RangeNoise(sigma=sigma)
        assert info.value.field == "noise.sigma"
    w = RangeNoise(sigma=1e-6).fisher_weight(np.ones(3))
    assert np.all(np.isfinite(w)) and np.allclose(w, 1e12)
