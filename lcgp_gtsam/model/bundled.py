"""The scenarios that ship with the package, by name.

Every file in the wheel's ``lcgp_gtsam.data/scenarios`` (the repository's ``data/scenarios``)
is a bundled scenario, named by its file stem (``case3-adversarial1-8robots``); each of the
paper's five cases also answers to its short name (``case3``). ``load_scenario`` accepts these
names wherever it accepts a path, so ``lcgp plan case3 ...`` works from any folder.
"""

from __future__ import annotations

from importlib import resources
from importlib.abc import Traversable

#: The paper's five test cases (section V), by case number: the one list of their files.
PAPER_CASES: dict[int, str] = {
    1: "case1-rectangle-6robots",
    2: "case2-curve-maze-8robots",
    3: "case3-adversarial1-8robots",
    4: "case4-adversarial1-12robots",
    5: "case5-adversarial1-20robots",
}

#: The paper's description of each case's environment complexity.
PAPER_CASE_ENVIRONMENTS: dict[int, str] = {1: "low", 2: "medium", 3: "high", 4: "high", 5: "high"}


def data_files() -> Traversable:
    """The bundled data folder (scenarios and the paper's Table I)."""
    return resources.files("lcgp_gtsam.data")


def bundled_scenarios() -> dict[str, Traversable]:
    """Every bundled scenario file by its name (file stem), sorted by name."""
    folder = data_files().joinpath("scenarios")
    files = [f for f in folder.iterdir() if f.name.endswith(".yaml")]
    return {f.name.removesuffix(".yaml"): f for f in sorted(files, key=lambda f: f.name)}


def scenario_aliases() -> dict[str, str]:
    """Short names of the paper's cases (``case3``) -> their full bundled names."""
    return {f"case{k}": name for k, name in PAPER_CASES.items()}


def find_bundled(name: str) -> Traversable | None:
    """The bundled scenario file called ``name`` (full or short name), or None."""
    files = bundled_scenarios()
    full = scenario_aliases().get(name, name)
    return files.get(full.removesuffix(".yaml"))


def paper_case_file(case: int) -> Traversable:
    """The bundled file of paper case ``case`` (1-5)."""
    found = find_bundled(PAPER_CASES[case])
    if found is None:  # a broken install: the package data is missing
        raise FileNotFoundError(f"bundled scenario {PAPER_CASES[case]} is missing")
    return found
