"""Matplotlib drawings of scenarios and roadmaps (what ``lcgp show`` draws).

The ``draw_*`` functions draw onto a given ``Axes`` and return it, so callers compose their own
figures; ``plane`` picks the projection: ``"xy"`` is the top view, ``"xz"`` the side view of a
3-D scenario, where obstacles (vertical prisms over their 2-D footprint) are full-height bands.
:func:`scenario_figure` builds the whole picture of a scenario as a ``Figure`` (one top view,
or top and side views side by side in 3-D). Nothing here touches pyplot or the backend.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle as CirclePatch
from matplotlib.patches import Patch, Rectangle
from matplotlib.patches import Polygon as PolygonPatch

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.model.roadmap import Roadmap
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.report.canvas import new_figure, save_figure

ANCHOR_COLOR = "tab:red"
ROBOT_COLOR = "tab:blue"
OBSTACLE_COLOR = "0.55"

Plane = Literal["xy", "xz"]
_PLANE_AXES: dict[str, tuple[int, int]] = {"xy": (0, 1), "xz": (0, 2)}


def _plane_axes(scenario: Scenario, plane: str) -> tuple[int, int]:
    if plane not in _PLANE_AXES:
        raise InputError("plane", f"expected 'xy' or 'xz', got {plane!r}")
    if plane == "xz" and scenario.dimension != 3:
        raise InputError("plane", f"the side view needs a 3-D scenario, {scenario.name} is 2-D")
    return _PLANE_AXES[plane]


def obstacle_x_extents(scenario: Scenario) -> list[tuple[float, float]]:
    """The x intervals covered by obstacles, merged where they overlap, sorted.

    In the side view of a 3-D scenario every obstacle (a vertical prism) is a band over its
    footprint's x extent; overlapping bands are drawn as one.
    """
    spans = [(cx - r, cx + r) for cx, _cy, r in scenario.circle_obstacles()]
    for ob in scenario.obstacles:
        for poly in ob.polygons():
            xs = [p[0] for p in poly]
            spans.append((min(xs), max(xs)))
    merged: list[tuple[float, float]] = []
    for lo, hi in sorted(spans):
        if merged and lo <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], hi))
        else:
            merged.append((lo, hi))
    return merged


def draw_world(ax: Axes, scenario: Scenario, plane: Plane = "xy") -> Axes:
    """Bounds and obstacles: the footprint (top view) or full-height bands (side view)."""
    i, j = _plane_axes(scenario, plane)
    (x0, x1), (y0, y1) = scenario.bounds[i], scenario.bounds[j]
    ax.add_patch(
        PolygonPatch([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], fill=False, lw=0.8, ec="black")
    )
    patches: list[Patch]
    if plane == "xy":
        patches = [CirclePatch((cx, cy), r) for cx, cy, r in scenario.circle_obstacles()]
        patches += [PolygonPatch(p) for ob in scenario.obstacles for p in ob.polygons()]
    else:
        patches = [Rectangle((lo, y0), hi - lo, y1 - y0) for lo, hi in obstacle_x_extents(scenario)]
    ax.add_collection(PatchCollection(patches, fc=OBSTACLE_COLOR, ec="none"))
    ax.set_xlim(x0 - 1, x1 + 1)
    ax.set_ylim(y0 - 1, y1 + 1)
    ax.set_aspect("equal")
    return ax


def draw_roadmap(ax: Axes, roadmap: Roadmap, plane: Plane = "xy") -> Axes:
    """Roadmap edges and nodes, projected on ``plane``."""
    i, j = _PLANE_AXES[plane]
    if plane == "xz" and roadmap.positions.shape[1] < 3:
        raise InputError("plane", "the side view needs a 3-D roadmap")
    edges = np.array(list(roadmap.graph.edges()), dtype=int).reshape(-1, 2)
    p = roadmap.positions[:, [i, j]]
    ax.add_collection(LineCollection(p[edges], colors="0.8", lw=0.3, zorder=0))
    ax.plot(p[:, 0], p[:, 1], ".", ms=1.0, color="0.6", zorder=0)
    return ax


def draw_scenario(
    ax: Axes,
    scenario: Scenario,
    roadmap: Roadmap | None = None,
    plane: Plane = "xy",
    *,
    legend: bool = True,
) -> Axes:
    """Bounds, obstacles, optional roadmap, starts (filled; anchors red squares), goals (rings)."""
    i, j = _plane_axes(scenario, plane)
    draw_world(ax, scenario, plane)
    if roadmap is not None:
        draw_roadmap(ax, roadmap, plane)
    a = scenario.anchors
    s, g = scenario.starts[:, [i, j]], scenario.goals[:, [i, j]]
    ax.scatter(s[~a, 0], s[~a, 1], s=16, c=ROBOT_COLOR, zorder=3, label="start")
    ax.scatter(s[a, 0], s[a, 1], s=18, c=ANCHOR_COLOR, marker="s", zorder=3, label="anchor start")
    ax.scatter(
        g[:, 0], g[:, 1], s=22, facecolors="none", edgecolors="black", zorder=3, label="goal"
    )
    ax.set_xlabel("x (m)", fontsize=8)
    ax.set_ylabel("y (m)" if plane == "xy" else "z (m)", fontsize=8)
    ax.tick_params(labelsize=7)
    if legend:
        ax.legend(loc="upper left", fontsize=6, framealpha=0.8)
    return ax


def scenario_figure(
    scenario: Scenario,
    roadmap: Roadmap | None = None,
    *,
    path: str | Path | None = None,
    dpi: float = 120,
) -> Figure:
    """The picture of a scenario: the top view, and in 3-D the side view (x-z) beside it.

    Returns the ``Figure``; with ``path`` it is also saved there (format from the suffix:
    .png, .pdf, .svg, .jpg).
    """
    if scenario.dimension == 3:
        fig = new_figure((11.0, 5.5), dpi=dpi, layout="constrained")
        top, side = fig.subplots(1, 2)
        draw_scenario(top, scenario, roadmap, "xy")
        draw_scenario(side, scenario, roadmap, "xz", legend=False)
        top.set_title("top view (x-y)", fontsize=9)
        side.set_title("side view (x-z); obstacles span the full height", fontsize=9)
        fig.suptitle(scenario.name, fontsize=10)
    else:
        fig = new_figure((6.0, 6.0), dpi=dpi, layout="constrained")
        ax = fig.add_subplot()
        draw_scenario(ax, scenario, roadmap)
        ax.set_title(scenario.name)
    if path is not None:
        save_figure(fig, path)
    return fig
