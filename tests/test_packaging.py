"""The package as a user installs and imports it: layout, bundled data, a GTSAM-free model."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import lcgp_gtsam
from lcgp_gtsam import ScenarioError, load_scenario
from lcgp_gtsam.model.bundled import PAPER_CASES, bundled_scenarios

ROOT = Path(__file__).resolve().parent.parent


def test_pyproject_lists_every_package_folder():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    listed = set(config["tool"]["setuptools"]["packages"])
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for p in (ROOT / "lcgp_gtsam").rglob("__init__.py")
    }
    assert found | {"lcgp_gtsam.data"} == listed


def test_no_top_level_folder_shares_a_name_with_a_package_folder():
    top = {p.name for p in ROOT.iterdir() if p.is_dir() and not p.name.startswith(".")}
    inner = {p.name for p in (ROOT / "lcgp_gtsam").rglob("*") if p.is_dir()} - {"__pycache__"}
    assert not top & inner


def test_loading_a_scenario_does_not_import_gtsam():
    code = (
        "import sys, lcgp_gtsam as L; "
        "L.load_scenario('data/scenarios/case3-adversarial1-8robots.yaml'); "
        "L.load_scenario('case5'); L.build_roadmap(L.load_scenario('case1')); "
        "print('gtsam' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "False"


def test_dir_lists_the_public_api():
    names = set(dir(lcgp_gtsam))
    for name in (
        "plan",
        "evaluate",
        "load_scenario",
        "check_trajectories",
        "localize",
        "fim_gtsam",
        "Scenario",
        "PlanResult",
        "InputError",
    ):
        assert name in names
        assert getattr(lcgp_gtsam, name) is not None
    assert "importlib" not in names


def test_every_paper_case_is_bundled_and_loads_by_short_and_full_name():
    files = bundled_scenarios()
    for k, name in PAPER_CASES.items():
        assert name in files
        by_short = load_scenario(f"case{k}")
        by_path = load_scenario(ROOT / "data" / "scenarios" / f"{name}.yaml")
        assert by_short == by_path
    assert load_scenario("scale-20robots").name == "scale-20robots"


def test_unknown_scenario_name_suggests_the_closest_bundled_one():
    with pytest.raises(ScenarioError, match="did you mean the bundled scenario 'case3'"):
        load_scenario("cas3")


def test_an_existing_file_wins_over_a_bundled_name(tmp_path, monkeypatch):
    text = (ROOT / "data" / "scenarios" / "case1-rectangle-6robots.yaml").read_text()
    (tmp_path / "case3").write_text(text)
    monkeypatch.chdir(tmp_path)
    assert load_scenario("case3").name == load_scenario("case1").name
