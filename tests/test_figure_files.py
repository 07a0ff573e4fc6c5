"""Every figure `lcgp plot` and `lcgp animate` write, opened from its file: the axes say what
they show (in metres where they are maps), the legend names what is drawn, the size is the
style's.

The folders are made as a user makes them: `lcgp plan` of case 1, `lcgp evaluate`, `lcgp
execute`, `lcgp simulate-ranges` and `lcgp localize`. Figures are written as SVG, which keeps
text as text, and read back with ``svg_figure`` (conftest); animations are read as GIFs.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image, ImageSequence

from lcgp_gtsam.cli import main
from lcgp_gtsam.io.plan_dir import load_plan_dir
from lcgp_gtsam.model.scenario import load_scenario
from lcgp_gtsam.report.style import STYLES, robot_colors

#: Screen figures: at the screen style's dpi at least this many pixels wide, and at most that.
SCREEN_PIXELS = (700, 1600)


@pytest.fixture(scope="module")
def folders(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("figure-files")
    plan = root / "plan"
    assert main(["plan", "case1", "--out", str(plan), "-q"]) == 0
    evaluated = root / "evaluated"
    shutil.copytree(plan, evaluated)
    assert main(["evaluate", str(evaluated), "--trials", "2", "-q"]) == 0
    execution = root / "execution"
    argv = ["execute", str(plan), "--runs", "1", "--out", str(execution), "-q"]
    assert main(argv) == 0
    log = root / "log"
    assert main(["simulate-ranges", str(plan), "--out", str(log), "--seed", "3", "-q"]) == 0
    loc = root / "loc"
    argv = ["localize", "--scenario", str(log / "scenario.yaml"), "--ranges"]
    argv += [str(log / "ranges.csv"), "--truth", str(log / "truth.csv"), "--out", str(loc), "-q"]
    assert main(argv) == 0
    return {"plan": plan, "evaluated": evaluated, "execution": execution, "localization": loc}


def _movers(scenario) -> list[str]:
    return [n for n, a in zip(scenario.robot_names, scenario.anchors, strict=True) if not a]


def _anchor_entry(scenario) -> str:
    names = [n for n, a in zip(scenario.robot_names, scenario.anchors, strict=True) if a]
    return ("anchor " if len(names) == 1 else "anchors ") + ", ".join(names)


@pytest.mark.parametrize("style", ["screen", "paper"])
def test_every_figure_of_lcgp_plot_has_its_labels_legend_and_size(
    folders, style, tmp_path, capsys, svg_figure
):
    scenario = load_scenario("case1")
    movers, anchors = _movers(scenario), _anchor_entry(scenario)
    # file: (the axis labels in panel order, legend entries that must be there)
    expected = {
        "evaluated": {
            "snapshots.svg": (
                ["x (m)", "y (m)"] + ["x (m)", ""] * 4,
                [*movers, anchors, "path so far", "goal", "range (LC holds)"],
            ),
            "lambda_min.svg": (["timestep t", "λmin(F) (1/m²)"], ["LCGP", "LC bound β = "]),
            "errors.svg": (
                ["timestep t", "localization error (m)"],
                [
                    "RMS error (bounded by the CRLB)",
                    "CRLB (RMS bound)",
                    "mean error (not what the CRLB bounds)",
                    "95% CI of the mean error, N = 2 trials",
                ],
            ),
            "robot_errors.svg": (["timestep t", "mean localization error (m)"], movers),
        },
        "execution": {
            "execution_run0.svg": (
                ["x (m)", "y (m)"],
                ["planned", "executed (true)", "estimate", *movers, anchors],
            )
        },
        "localization": {
            "localization.svg": (
                ["x (m)", "y (m)", "timestep t", "position error (m)"],
                ["estimate", "truth", "2σ ellipse", *movers],
            )
        },
    }
    chosen = STYLES[style]
    for kind, files in expected.items():
        out = tmp_path / kind
        argv = ["plot", str(folders[kind]), "--format", "svg", "--style", style, "-o", str(out)]
        code = main(argv)
        assert code == 0, capsys.readouterr().err
        assert sorted(p.name for p in out.iterdir()) == sorted([*files, "figures.json"]), kind
        for name, (labels, legend) in files.items():
            fig = svg_figure(out / name)
            assert len(fig.axis_labels) == len(labels), (name, fig.axis_labels)
            assert fig.axis_labels == labels, name
            for entry in legend:
                assert any(e.startswith(entry) for e in fig.legend), (name, entry, fig.legend)
            if style == "paper":
                assert fig.width_in in (chosen.column_width, chosen.wide_width), name
                assert fig.height_in <= 9.0, name
                assert fig.fonts == {"DejaVu Serif"}, (name, fig.fonts)
            else:
                low, high = SCREEN_PIXELS
                assert low <= fig.width_in * chosen.dpi <= high, (name, fig.width_in)
                assert fig.height_in <= fig.width_in * 1.4, name
                assert "DejaVu Sans" in fig.fonts, (name, fig.fonts)
    # the execution figure's title counts run 0's events, each kind in its own words
    events = pd.read_csv(folders["execution"] / "events.csv")
    counts = events[events["run"] == 0]["kind"].value_counts()
    words = {"collision": "collision", "intrusion": "obstacle intrusion", "bounds": "bounds exit"}
    expected_counts = [
        f"{counts[k]} {w}{'s' if counts[k] != 1 else ''}" for k, w in words.items() if k in counts
    ]
    if "lc" in counts:
        expected_counts.append(f"{counts['lc']} LC violated")
    title = svg_figure(tmp_path / "execution" / "execution_run0.svg").texts
    want = f"{scenario.name}, run 0: {', '.join(expected_counts) or 'no events'}"
    assert want in title, (want, title)


def _frames(path: Path) -> list[np.ndarray]:
    with Image.open(path) as gif:
        return [np.asarray(f.convert("RGB"), dtype=int) for f in ImageSequence.Iterator(gif)]


def _key_colors_right_of_the_map(frame: np.ndarray, colors: list[str]) -> list[str]:
    """The colours of ``colors`` found right of the map (its right spine: the rightmost
    column that is dark over most of the map's height), where the key is."""
    dark = (frame < 90).all(axis=2)
    spine = int(np.flatnonzero(dark.mean(axis=0) > 0.4).max())
    key = frame[:, spine + 3 :].reshape(-1, 3)
    found = []
    for color in colors:
        rgb = np.array([int(color[k : k + 2], 16) for k in (1, 3, 5)])
        if (np.abs(key - rgb).sum(axis=1) < 45).any():
            found.append(color)
    return found


@pytest.mark.parametrize("kind", ["plan", "execution"])
def test_lcgp_animate_frames_are_960_by_720_with_a_key_and_a_time_stamp(
    folders, kind, tmp_path, capsys
):
    scenario, traj, _ = load_plan_dir(folders["plan"])
    gif = tmp_path / f"{kind}.gif"
    argv = ["animate", str(folders[kind]), "-o", str(gif), "--fps", "4", "--hold", "0.5"]
    assert main(argv) == 0, capsys.readouterr().err
    with Image.open(gif) as image:
        assert image.size == (960, 720)
    frames = _frames(gif)
    # one frame per timestep, the last held two frames (the GIF writer may merge equal ones)
    assert traj.shape[1] <= len(frames) <= traj.shape[1] + 2
    colors = [c for c, a in zip(robot_colors(scenario.anchors), scenario.anchors, strict=True)]
    movers = [c for c, a in zip(colors, scenario.anchors, strict=True) if not a]
    for frame in (frames[0], frames[-1]):
        assert _key_colors_right_of_the_map(frame, movers) == movers
    title = slice(0, 60)  # the time stamp changes from frame to frame, the map's corner not
    assert not np.array_equal(frames[0][title], frames[1][title])
    assert not np.array_equal(frames[1][title], frames[2][title])
