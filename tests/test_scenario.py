"""Scenario loading and validation: the issue's example, round trips, and the bad-file corpus."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from lcgp_gtsam.cli.main import main
from lcgp_gtsam.errors import ScenarioError
from lcgp_gtsam.model.scenario import Scenario, ScenarioWarning, load_scenario, parse_scenario

HERE = Path(__file__).resolve().parent
BAD = sorted((HERE / "bad_scenarios").glob("*.yaml"))


def expected_message(path: Path) -> str:
    first = path.read_text().splitlines()[0]
    assert first.startswith("# expect: "), path
    return first.removeprefix("# expect: ")


def test_issue_example_loads_as_written():
    scn = load_scenario(HERE / "scenarios" / "issue_example.yaml")
    assert scn.name == "case3-adversarial1"
    assert scn.robot_names == ["r0", "r1", "r2", "r3"]
    assert scn.anchors.tolist() == [True, True, True, False]
    # one circle + 65 circles of the row; the row is linspace with both ends included
    circles = scn.circle_obstacles()
    assert len(circles) == 66
    np.testing.assert_allclose(circles[1:, 1], np.linspace(0, 35, 65))
    assert circles[-1, 1] == 35.0
    assert scn.constraints.e_bound == 0.25 and scn.constraints.a_bound is None
    assert scn.noise.model == "gaussian" and scn.noise.sigma == 0.25
    assert scn.roadmap.samples == 850 and scn.roadmap.neighbors == 9


def test_round_trip_through_dict_and_yaml():
    scn = load_scenario(HERE / "scenarios" / "issue_example.yaml")
    assert Scenario.from_dict(scn.to_dict()) == scn
    assert parse_scenario(scn.to_yaml()) == scn


def test_planning_order_puts_anchors_first_and_never_changes_anchor_flags():
    scn = load_scenario(HERE / "scenarios" / "issue_example.yaml")
    order = scn.planning_order(["r3", "r2", "r0", "r1"])
    assert order == [2, 0, 1, 3]
    assert scn.anchors.tolist() == [True, True, True, False]


def test_few_anchors_warns_but_loads():
    scn = load_scenario(HERE / "scenarios" / "issue_example.yaml")
    data = scn.to_dict()
    data["robots"][2]["anchor"] = False
    with pytest.warns(ScenarioWarning, match="only 2 anchor"):
        Scenario.from_dict(data)


def test_valid_file_raises_no_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_scenario(HERE / "scenarios" / "issue_example.yaml")


@pytest.mark.parametrize("path", BAD, ids=[p.stem for p in BAD])
def test_bad_file_raises_scenario_error_naming_field(path: Path):
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert expected_message(path) in str(info.value)


@pytest.mark.parametrize("path", BAD, ids=[p.stem for p in BAD])
def test_bad_file_cli_one_line_exit_2(path: Path, capsys):
    code = main(["validate", str(path)])
    _out, err = capsys.readouterr()
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and expected_message(path) in lines[0]
    assert "Traceback" not in err


def test_missing_and_truly_empty_files(tmp_path, capsys):
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    assert main(["validate", str(empty)]) == 2
    assert "file is empty" in capsys.readouterr().err
    assert main(["validate", str(tmp_path / "nope.yaml")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["validate", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err


def _case1_data() -> dict:
    return load_scenario("case1").to_dict()


def test_constraint_keys_new_and_old_names_load_the_same():
    data = _case1_data()
    data["constraints"] = {"e_bound": 0.4, "a_bound": -2.0}
    new = Scenario.from_dict(data)
    data["constraints"] = {"e_optimality": 0.4, "a_optimality": -2.0}
    old = Scenario.from_dict(data)
    assert new == old
    assert new.constraints.e_bound == 0.4 and new.constraints.a_bound == -2.0
    assert Scenario.from_dict(new.to_dict()) == new  # round trip writes the new names


def test_constraint_key_given_twice_is_an_error_naming_it():
    data = _case1_data()
    data["constraints"] = {"e_bound": 0.4, "e_optimality": 0.3}
    with pytest.raises(ScenarioError, match=r"constraints\.e_optimality: give e_bound or"):
        Scenario.from_dict(data)


def test_mistyped_key_gets_a_suggestion():
    data = _case1_data()
    data["sensing_radus"] = 5.0
    with pytest.raises(
        ScenarioError,
        match=r"sensing_radus: unknown key \(did you mean "
        r"'sensing_radius'\?",
    ):
        Scenario.from_dict(data)
    data = _case1_data()
    data["constraints"] = {"e_bund": 0.3}
    with pytest.raises(ScenarioError, match=r"constraints\.e_bund: .*did you mean 'e_bound'"):
        Scenario.from_dict(data)
