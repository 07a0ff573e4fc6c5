"""Shared fixtures: paths to the bundled data and small scenarios built in code."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import pytest
from hypothesis import settings

from lcgp_gtsam import _jit

matplotlib.use("Agg")

# The first compile of a process is announced on stderr; tests that compare a command's stderr
# must not depend on whether an earlier test (or a cold cache) compiled first.
# test_cli_startup checks the announcement in processes of its own.
_jit._FirstCompile.announced = True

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
