"""Shared fixtures: paths to the bundled data and small scenarios built in code."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import pytest
from hypothesis import settings

matplotlib.use("Agg")

# Property tests draw their examples from a fixed seed, so a run is the same on every machine
# and in CI; a test's own @settings still chooses its example count.
settings.register_profile("seeded", derandomize=True, print_blob=True)
settings.load_profile("seeded")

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
