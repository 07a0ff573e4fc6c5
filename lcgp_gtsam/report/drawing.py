"""Matplotlib drawings of scenarios, roadmaps and plans (kept out of the library core).

Every function draws onto a given ``Axes`` and returns it, so callers compose figures; the
backend is forced to Agg by the callers that write files, never here at import time.
"""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.patches import Circle as CirclePatch
from matplotlib.patches import Polygon as PolygonPatch

from lcgp_gtsam.model.roadmap import Roadmap
from lcgp_gtsam.model.scenario import Scenario

ANCHOR_COLOR = "tab:red"
ROBOT_COLOR = "tab:blue"


def draw_world(ax: Axes, scenario: Scenario) -> Axes:
    """Bounds and obstacles (2-D footprint)."""
    (x0, x1), (y0, y1) = scenario.bounds[0], scenario.bounds[1]
    ax.add_patch(
        PolygonPatch([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], fill=False, lw=0.8, ec="black")
    )
    circles = [CirclePatch((cx, cy), r) for cx, cy, r in scenario.circle_obstacles()]
    polys = [PolygonPatch(p) for ob in scenario.obstacles for p in ob.polygons()]
    ax.add_collection(PatchCollection(circles + polys, fc="0.55", ec="none"))
    ax.set_xlim(x0 - 1, x1 + 1)
    ax.set_ylim(y0 - 1, y1 + 1)
    ax.set_aspect("equal")
    return ax


def draw_roadmap(ax: Axes, roadmap: Roadmap) -> Axes:
    edges = np.array(list(roadmap.graph.edges()), dtype=int).reshape(-1, 2)
    p = roadmap.positions[:, :2]
    ax.add_collection(LineCollection(p[edges], colors="0.8", lw=0.3, zorder=0))
    ax.plot(p[:, 0], p[:, 1], ".", ms=1.0, color="0.6", zorder=0)
    return ax


def draw_scenario(ax: Axes, scenario: Scenario, roadmap: Roadmap | None = None) -> Axes:
    """Bounds, obstacles, optional roadmap, starts (filled) and goals (rings)."""
    draw_world(ax, scenario)
    if roadmap is not None:
        draw_roadmap(ax, roadmap)
    a = scenario.anchors
    s, g = scenario.starts, scenario.goals
    ax.scatter(s[~a, 0], s[~a, 1], s=16, c=ROBOT_COLOR, zorder=3, label="start")
    ax.scatter(s[a, 0], s[a, 1], s=18, c=ANCHOR_COLOR, marker="s", zorder=3, label="anchor start")
    ax.scatter(
        g[:, 0], g[:, 1], s=22, facecolors="none", edgecolors="black", zorder=3, label="goal"
    )
    ax.set_title(scenario.name)
    ax.legend(loc="upper left", fontsize=6, framealpha=0.8)
    return ax
