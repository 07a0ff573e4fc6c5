"""The planner registry: the built-in planners, option checks, defaults and presets, the one
planning budget (time_limit), and a third-party planner plugged in through an entry point."""

from __future__ import annotations

import json
import os
import pydoc
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from lcgp_gtsam.cli.main import main
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.model.roadmap import build_roadmap
from lcgp_gtsam.model.scenario import Scenario, load_scenario
from lcgp_gtsam.planning import (
    Deadline,
    OptionSpec,
    PlannerSpec,
    define_planner,
    get_planner,
    plan,
    planners,
    register_planner,
    unregister_planner,
)
from lcgp_gtsam.planning.budget import TimeLimitReached
from lcgp_gtsam.planning.network import PlannedNetwork
from lcgp_gtsam.planning.prioritized import localizable_order
from lcgp_gtsam.planning.roadmap_search.occupancy import NetworkOccupancy
from lcgp_gtsam.planning.roadmap_search.planner import resolve_anchor_release
from lcgp_gtsam.planning.roadmap_search.sipp import search_path
from lcgp_gtsam.planning.roadmap_search.sweep import sweep_path

ROOT = Path(__file__).resolve().parent.parent
BUILT_IN = {
    # name: (motion, prioritized, some of its options)
    "lcgp": ("roadmap", True, {"order", "anchor_release", "search", "objective", "time_limit"}),
    "astar": ("roadmap", True, {"order", "search", "objective", "time_limit"}),
    "rrt": ("continuous", True, {"order", "step", "goal_bias", "time_limit"}),
    "potential-field": ("continuous", False, {"lc_gain", "stall_window", "time_limit"}),
}


def corridor() -> Scenario:
    """A 30 x 10 box: three anchors and one non-anchor cross it left to right."""
    return Scenario.from_dict(
        {
            "name": "corridor",
            "bounds": {"x": [0, 30], "y": [0, 10]},
            "robots": [
                {"name": "a0", "start": [2, 2], "goal": [26, 2], "anchor": True},
                {"name": "a1", "start": [2, 6], "goal": [26, 6], "anchor": True},
                {"name": "a2", "start": [5, 4], "goal": [29, 4], "anchor": True},
                {"name": "n0", "start": [1, 4], "goal": [28, 8]},
            ],
            "sensing_radius": 6.0,
            "constraints": {"e_optimality": 2.0},
            "roadmap": {"samples": 300, "max_edge": 2.5, "neighbors": 8},
        }
    )


# -- the built-in planners ---------------------------------------------------------------------


def test_the_four_built_in_planners_are_listed_with_their_specs():
    known = planners()
    assert list(known)[:4] == list(BUILT_IN)
    for name, (motion, prioritized, some) in BUILT_IN.items():
        spec = known[name]
        assert spec.name == name and get_planner(name) is spec
        assert (spec.motion, spec.prioritized) == (motion, prioritized)
        assert some <= set(spec.option_names)
        assert spec.description and all(o.help for o in spec.options)
    # one budget for all, and the SIPP-only expansion budget is gone
    assert all("max_expansions" not in s.option_names for s in known.values())


def test_defaults_live_in_the_specs():
    assert get_planner("lcgp").defaults()["order"] == "auto"
    assert get_planner("lcgp").defaults()["anchor_release"] == "auto"
    assert get_planner("lcgp").defaults()["search"] == "sweep"
    assert get_planner("astar").defaults()["search"] == "sipp"
    assert get_planner("rrt").defaults()["order"] == "auto"
    assert all(s.defaults()["time_limit"] is None for s in planners().values())


def test_help_lists_every_planner_and_option():
    doc = plan.__doc__
    rendered = pydoc.render_doc(plan, renderer=pydoc.plaintext)
    assert "scenario" in rendered and "planner" in rendered  # the real signature
    for text in (doc, rendered):
        for spec in planners().values():
            assert f"{spec.name} ({spec.motion}," in text
            assert spec.description.split()[0] in text
            for option in spec.options:
                assert f"{option.name} (" in text, (spec.name, option.name)
        assert "'sweep', 'sipp'" in text and "'distance', 'time'" in text


# -- option checks -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("planner", "options", "match"),
    [
        (
            "lcgp",
            {"serach": "sweep"},
            r"serach: not an option of planner lcgp; did you mean 'search'",
        ),
        ("lcgp", {"serach": "sweep"}, r"its options: order, max_orderings"),
        ("rrt", {"search": "sweep"}, r"search: not an option of planner rrt \(its options:"),
        ("lcgp", {"max_orderings": "3"}, r"max_orderings: must be an integer >= 1, got '3'"),
        ("lcgp", {"max_orderings": 0}, r"max_orderings: must be an integer >= 1, got 0"),
        ("lcgp", {"max_orderings": True}, r"max_orderings: must be an integer"),
        ("lcgp", {"search": "bfs"}, r"search: must be one of 'sweep', 'sipp', got 'bfs'"),
        ("astar", {"objective": "tme"}, r"objective: .*did you mean 'time'"),
        ("lcgp", {"anchor_release": "atuo"}, r"anchor_release: .*did you mean 'auto'"),
        (
            "lcgp",
            {"anchor_release": -1},
            r"anchor_release: must be an integer in \[0, 10000\] or 'auto'",
        ),
        ("lcgp", {"order": ["n0"]}, r"order: must list every robot of corridor exactly once"),
        ("lcgp", {"order": ["a0", "a1", "a2", "zz"]}, r"order: .*unknown: zz"),
        ("rrt", {"goal_bias": 1.5}, r"goal_bias: must be a number in \[0, 1\]"),
        ("rrt", {"step": 0.0}, r"step: must be a number > 0"),
        ("potential-field", {"time_limit": -1.0}, r"time_limit: must be a number >= 0 or None"),
        ("potential-field", {"seed": 1}, r"seed: not an option of planner potential-field"),
        ("lcgp", {"rules": "papers"}, r"rules: must be one of 'default', 'paper'"),
        ("lcpg", {}, r"planner: unknown planner 'lcpg'; did you mean 'lcgp'"),
    ],
)
def test_option_mistakes_raise_input_error_naming_the_option(planner, options, match):
    with pytest.raises(InputError, match=match):
        plan(corridor(), planner, **options)


def test_option_values_are_normalized():
    spec = get_planner("rrt")
    values = spec.resolve({"max_orderings": np.int64(3), "step": 2, "order": ("a", "b")})
    assert values["max_orderings"] == 3 and type(values["max_orderings"]) is int
    assert values["step"] == 2.0 and type(values["step"]) is float
    assert values["order"] == ["a", "b"]
    release = get_planner("lcgp").option("anchor_release")
    assert release.parse("auto") == "auto" and release.parse(" 4 ") == 4
    with pytest.raises(InputError, match="--anchor-release: must be an integer"):
        release.parse("soon", "--anchor-release")
    flag = OptionSpec("fast", bool, False, help="a flag")
    assert flag.parse("yes") is True and flag.parse("off") is False
    assert get_planner("potential-field").option("lc_activation").parse("none") is None


def test_a_planner_registered_in_code_is_checked_like_the_built_in_ones():
    calls = []

    @define_planner(
        "echo",
        motion="roadmap",
        prioritized=False,
        options=(OptionSpec("k", int, 2, help="a number", minimum=0),),
        description="returns A*'s plan and records k",
    )
    def echo(scenario, *, k):
        calls.append(k)
        return plan(scenario, "astar")

    try:
        assert "echo" in planners() and "echo (roadmap" in plan.__doc__
        res = plan(corridor(), "echo")
        assert calls == [2] and res.info["options"] == {"k": 2}
        with pytest.raises(InputError, match="k: must be an integer >= 0"):
            plan(corridor(), "echo", k=-1)
        with pytest.raises(InputError, match="already registered"):
            register_planner(PlannerSpec("echo", len, "roadmap", prioritized=False))
    finally:
        unregister_planner("echo")
    assert "echo" not in planners()
    with pytest.raises(InputError, match="motion"):
        PlannerSpec("bad", len, "teleport", prioritized=False)  # type: ignore[arg-type]


# -- one set of defaults, and the paper's preset -----------------------------------------------


def test_plan_with_no_options_uses_auto_order_and_auto_anchor_release():
    scn = corridor()
    res = plan(scn, "lcgp")
    assert res.success, res.reason
    assert res.info["rules"] == "default"
    assert res.info["options"]["order"] == "auto"
    assert res.info["options"]["anchor_release"] == "auto"
    assert res.info["options"]["seed"] == scn.seed  # None means the scenario's seed
    # what "auto" means, computed independently of the planner
    assert res.attempts[0].order == localizable_order(scn)
    k = resolve_anchor_release(scn, build_roadmap(scn), "auto")
    assert k > 0 and res.info["anchor_release_timesteps"] == k
    for i in range(3):  # the anchors wait k timesteps at their starts
        np.testing.assert_array_equal(
            res.trajectories[i, : k + 1], np.repeat(scn.starts[i : i + 1], k + 1, 0)
        )


def test_paper_rules_are_file_order_and_free_anchors_and_options_override_them():
    scn = corridor()
    paper = plan(scn, "lcgp", rules="paper")
    assert paper.info["rules"] == "paper"
    assert paper.info["options"]["order"] == "file"
    assert paper.info["options"]["anchor_release"] == 0
    assert paper.attempts[0].order == scn.robot_names  # file order (anchors first already)
    free = plan(scn, "astar", rules="paper")  # A* takes the order, has no anchor release
    assert free.info["options"]["order"] == "file" and "anchor_release" not in free.info["options"]
    n = min(free.num_timesteps, paper.num_timesteps)
    # free anchors: planned first without any constraint, exactly as A* plans them
    np.testing.assert_array_equal(paper.trajectories[:3, :n], free.trajectories[:3, :n])
    held = plan(scn, "lcgp", rules="paper", anchor_release=2)
    assert held.info["options"]["anchor_release"] == 2 and held.info["options"]["order"] == "file"
    np.testing.assert_array_equal(held.trajectories[0, :3], np.repeat(scn.starts[:1], 3, 0))
    assert not np.array_equal(held.trajectories[0, :3], paper.trajectories[0, :3])
    # a planner without those options ignores the preset
    assert plan(load_scenario("case1"), "potential-field", rules="paper").info["options"][
        "step"
    ] == pytest.approx(1.0)


# -- one budget: time_limit --------------------------------------------------------------------


@pytest.mark.parametrize("planner", list(BUILT_IN))
@pytest.mark.parametrize("limit", [0.0, 1e-9])
def test_a_tiny_time_limit_fails_every_planner_with_that_reason(planner, limit):
    scn = load_scenario("case1")
    res = plan(scn, planner, time_limit=limit)
    assert not res.success
    assert f"time limit of {limit:g} s reached" in res.reason
    assert len(res.attempts) == 1  # no further ordering once the budget is spent
    if get_planner(planner).prioritized:
        first = res.attempts[0]
        assert first.cause == "time_limit" and first.failed_robot in scn.robot_names
        assert f"while planning robot {first.failed_robot}" in res.reason
        assert "in ordering 1" in res.reason


@pytest.mark.parametrize("planner", list(BUILT_IN))
def test_no_or_a_generous_time_limit_plans_normally(planner):
    scn = load_scenario("case1")
    free = plan(scn, planner)
    assert free.success, free.reason
    limited = plan(scn, planner, time_limit=1e6)
    assert limited.success
    np.testing.assert_array_equal(free.trajectories, limited.trajectories)


def _line_world():
    """Nodes on a line 0 - 1 - 2 - 3, goal 3, one planned robot walking far away."""
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    nbrs = (np.array([1]), np.array([0, 2]), np.array([1, 3]), np.array([2]))
    net = PlannedNetwork(2)
    net.add(9, True, np.array([[0.0, 9.0 + t] for t in range(6)]))
    occ = NetworkOccupancy(pos, nbrs, min_separation=0.4, sensing_radius=3.0).sync(net)
    h, hops = np.array([3.0, 2.0, 1.0, 0.0]), np.array([3, 2, 1, 0])

    class Everywhere:
        def valid(self, nodes, t, prefetch=None):
            return np.ones(len(nodes), dtype=bool)

    return pos, nbrs, net, occ, h, hops, Everywhere()


def test_both_roadmap_searches_honour_the_deadline():
    pos, nbrs, net, occ, h, hops, valid = _line_world()
    for deadline in (Deadline(0.0), Deadline(1e-9)):
        with pytest.raises(TimeLimitReached, match="time limit of"):
            sweep_path(pos, 0, 3, h, valid, net, occ, deadline=deadline)
        with pytest.raises(TimeLimitReached, match="time limit of"):
            search_path(pos, nbrs, 0, 3, h, hops, valid, net, occ, deadline=deadline)
    for deadline in (None, Deadline(None), Deadline(1e6)):
        assert sweep_path(pos, 0, 3, h, valid, net, occ, deadline=deadline)[0] == [0, 1, 2, 3]
        path = search_path(pos, nbrs, 0, 3, h, hops, valid, net, occ, deadline=deadline)[0]
        assert path == [0, 1, 2, 3]


# -- the command line --------------------------------------------------------------------------


def test_plan_help_lists_planners_descriptions_and_choices(capsys):
    assert main(["plan", "--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())  # whatever the terminal's width
    for spec in planners().values():
        assert f"{spec.name} ({spec.motion}" in out
    assert "one of 'sweep', 'sipp'" in out and "one of 'distance', 'time'" in out
    assert "-O NAME=VALUE" in out and "--paper-rules" in out and "--time-limit" in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["--planner", "rrt", "--search", "sweep"],
            "error: --search: not an option of planner rrt (its options: ",
        ),
        (
            ["--planner", "astar", "--anchor-release", "3"],
            "error: --anchor-release: not an option of planner astar",
        ),
        (["--planner", "lcpg"], "error: --planner: unknown planner 'lcpg'; did you mean 'lcgp'?"),
        (
            ["-O", "serach=sipp"],
            "error: -O serach: not an option of planner lcgp; did you mean 'search'?",
        ),
        (["-O", "search"], "error: -O: expected NAME=VALUE"),
        (["--search", "bfs"], "error: --search: must be one of 'sweep', 'sipp', got 'bfs'"),
        (["--max-orderings", "many"], "error: --max-orderings: must be an integer >= 1"),
        (["--seed", "1", "-O", "seed=2"], "error: -O seed: given twice (also as --seed)"),
        (["--order", "r0,r1"], "error: --order: must list every robot of"),
        (["--time-limit", "-1"], "error: --time-limit: must be a number >= 0"),
        (
            ["--planner", "potential-field", "--order", "file"],
            "error: --order: not an option of planner potential-field",
        ),
    ],
)
def test_plan_flag_mistakes_exit_2_naming_the_flag(argv, message, tmp_path, capsys):
    assert main(["plan", "case1", "--out", str(tmp_path / "p"), *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not (tmp_path / "p").exists()


def test_plan_options_from_flags_and_o_reach_the_planner(tmp_path, capsys):
    d = tmp_path / "p"
    argv = ["plan", "case1", "--planner", "rrt", "--out", str(d), "--seed", "3"]
    argv += ["-O", "goal_bias=0.25", "-O", "max-iterations=5000", "--paper-rules"]
    code = main(argv)
    assert code == 0, capsys.readouterr().err
    capsys.readouterr()
    meta = json.loads((d / "plan.json").read_text())
    assert meta["rules"] == "paper" and meta["planner"] == "rrt"
    opts = meta["options"]
    assert (opts["seed"], opts["goal_bias"], opts["max_iterations"]) == (3, 0.25, 5000)
    assert opts["order"] == "file"  # from the preset
    assert main(["check", str(d), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["motion"] == "continuous"


def test_plan_time_limit_from_the_command_line(tmp_path, capsys):
    d = tmp_path / "p"
    assert main(["plan", "case1", "--out", str(d), "--objective", "time", "--time-limit", "0"]) == 1
    out = capsys.readouterr().out
    assert "time limit of 0 s reached while planning robot r0" in out
    meta = json.loads((d / "plan.json").read_text())
    assert meta["success"] is False and meta["options"]["objective"] == "time"


# -- a third-party planner through an entry point ----------------------------------------------

PLUGIN = '''
"""A test plugin: the built-in A* under another name, with one option of its own."""

from lcgp_gtsam.planning.registry import OptionSpec, PlannerSpec, get_planner


def plan_copy(scenario, *, label, **options):
    result = get_planner("astar").function(scenario, **options)
    result.planner = "astar-copy"
    result.info["label"] = label
    return result


def spec():
    astar = get_planner("astar")
    return PlannerSpec(
        name="astar-copy",
        function=plan_copy,
        motion="roadmap",
        prioritized=True,
        options=(*astar.options, OptionSpec("label", str, "none", help="recorded in plan.json")),
        description="prioritized A* under another name (a test plugin)",
    )
'''


@pytest.fixture(scope="module")
def plugin_path(tmp_path_factory) -> Path:
    """A folder holding a plugin module and its dist-info (what pip would install)."""
    root = tmp_path_factory.mktemp("plugin")
    (root / "lcgp_test_plugin.py").write_text(PLUGIN)
    info = root / "lcgp_test_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: lcgp-test-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        textwrap.dedent(
            """\
            [lcgp_gtsam.planners]
            astar-copy = lcgp_test_plugin:spec
            broken = lcgp_test_plugin_missing:spec
            """
        )
    )
    return root


def _run(args: list[str], plugin_path: Path, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(plugin_path), env.get("PYTHONPATH", "")])
    return subprocess.run(
        [sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300
    )


def test_an_entry_point_planner_is_usable_from_lcgp_plan_and_check(plugin_path, tmp_path):
    d = tmp_path / "plan"
    planned = _run(
        ["-m", "lcgp_gtsam", "plan", "case1", "--planner", "astar-copy", "-O", "label=hello"]
        + ["--order", "file", "--out", str(d)],
        plugin_path,
        tmp_path,
    )
    assert planned.returncode == 0, planned.stderr
    # the broken plugin is skipped with a warning naming it, not a crash
    assert "warning: planner plugin 'broken'" in planned.stderr
    assert "lcgp_test_plugin_missing" in planned.stderr
    meta = json.loads((d / "plan.json").read_text())
    assert meta["planner"] == "astar-copy" and meta["label"] == "hello" and meta["success"]
    assert meta["options"]["order"] == "file" and meta["options"]["label"] == "hello"
    # a fresh interpreter lists the built-in planners, then the plugin, before any plan();
    # `lcgp check` takes the plugin's motion model (roadmap) from the registry
    script = (
        "import json, sys, warnings; warnings.simplefilter('ignore');"
        "from lcgp_gtsam.planning.registry import planners;"
        "print(json.dumps(list(planners())));"
        "from lcgp_gtsam.cli.main import main;"
        f"sys.exit(main(['check', {str(d)!r}, '--json']))"
    )
    checked = _run(["-c", script], plugin_path, tmp_path)
    listing, report = checked.stdout.split("\n", 1)
    assert json.loads(listing) == [*BUILT_IN, "astar-copy"]
    rep = json.loads(report)
    assert rep["motion"] == "roadmap" and rep["geometry_ok"], checked.stderr
    assert checked.returncode in (0, 1)  # A* ignores the LC: 1 when it violates it
    assert checked.returncode == (0 if rep["lc_violating_timesteps"] == 0 else 1)
