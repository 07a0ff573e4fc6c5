"""Shared fixtures: paths to the bundled data and small scenarios built in code."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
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


@pytest.fixture(scope="session")
def undocumented_columns():
    """A check of a result table's columns against the one column vocabulary: the names that
    are not documented in docs/formats.md or not current (an old name is never documented;
    ``study``: the table is a study.csv / table1.csv, where ``availability`` is an old name).

    A name is documented when docs/formats.md writes it in backticks, or when it is two
    documented names joined by ``_`` (``ale`` + ``ci95_low``, ``range_model`` + ``sigma``:
    a nested summary.json key flattened into summary.csv)."""
    import re

    from lcgp_gtsam.io.columns import RENAMED, current_name

    text = (ROOT / "docs" / "formats.md").read_text(encoding="utf-8")
    words = {w for w in re.findall(r"`([A-Za-z0-9_]+)`", text) if w not in RENAMED}

    def documented(name: str) -> bool:
        if name in words:
            return True
        parts = name.split("_")
        return any(
            "_".join(parts[:k]) in words and "_".join(parts[k:]) in words
            for k in range(1, len(parts))
        )

    def check(columns, *, study: bool = False) -> list[str]:
        return [
            str(c)
            for c in columns
            if not documented(str(c)) or current_name(str(c), study=study) != str(c)
        ]

    return check


@dataclass(frozen=True)
class SvgFigure:
    """What a matplotlib SVG file shows: its size in inches, the label of every axis (x and y
    of every panel, in panel order; "" for an axis without one), every legend's entries, and
    every text and font family in it."""

    width_in: float
    height_in: float
    axis_labels: list[str]
    legend: list[str]
    texts: list[str]
    fonts: set[str]


def _svg_text(node: ET.Element) -> str:
    """The text of an element (mathtext is one element per glyph, with no-break spaces)."""
    return "".join(node.itertext()).replace("\xa0", " ").strip()


def read_svg_figure(path: Path) -> SvgFigure:
    """Open a figure written as SVG (text kept as text) and read it back (:class:`SvgFigure`)."""
    root = ET.parse(path).getroot()
    ns = "{http://www.w3.org/2000/svg}"

    def inches(value: str) -> float:
        assert value.endswith("pt"), value
        return float(value[:-2]) / 72.0

    labels, legend = [], []
    for group in root.iter(f"{ns}g"):
        gid = group.get("id", "")
        if re.fullmatch(r"matplotlib\.axis_\d+", gid):
            direct = [c for c in group if re.fullmatch(r"text_\d+", c.get("id", ""))]
            labels.append(" ".join(_svg_text(c) for c in direct))
        elif re.fullmatch(r"legend_\d+", gid):
            entries = [
                g for g in group.iter(f"{ns}g") if re.fullmatch(r"text_\d+", g.get("id", ""))
            ]
            legend += [_svg_text(g) for g in entries]
    texts = [_svg_text(t) for t in root.iter(f"{ns}text")]
    fonts = set(re.findall(r"font-family: ?'?([^',;\"]+)", ET.tostring(root, encoding="unicode")))
    return SvgFigure(
        width_in=inches(root.get("width", "")),
        height_in=inches(root.get("height", "")),
        axis_labels=labels,
        legend=legend,
        texts=texts,
        fonts=fonts,
    )


@pytest.fixture(scope="session")
def svg_figure():
    """:func:`read_svg_figure`, for tests that open the figures a command wrote."""
    return read_svg_figure
