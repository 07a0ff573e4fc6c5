"""Shared fixtures: paths to the bundled data and small scenarios built in code."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "data" / "scenarios"
CASE_FILES = {
    1: SCENARIOS / "case1-rectangle-6robots.yaml",
    2: SCENARIOS / "case2-curve-maze-8robots.yaml",
    3: SCENARIOS / "case3-adversarial1-8robots.yaml",
    4: SCENARIOS / "case4-adversarial1-12robots.yaml",
    5: SCENARIOS / "case5-adversarial1-20robots.yaml",
}


@pytest.fixture(scope="session")
def case_files() -> dict[int, Path]:
    return CASE_FILES
