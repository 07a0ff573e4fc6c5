"""Figures of a closed-loop execution: planned against executed tracks of one run, events marked.

The inputs are the tables of an execution (``ExecutionResult.executed`` / ``.events``, or
executed.csv / events.csv of an execution folder): per robot the planned track (the waypoints
of the plan in force, dashed), the true executed track (solid) and the team's estimate (thin
dotted); collisions (a cross midway between the two robots), obstacle intrusions (a triangle
at the robot), bounds exits (a square) and LC-violating timesteps (a ring around the team's
centroid) at the timestep of the event. :func:`execution_animation` shows the same run frame by
frame.

Both follow :mod:`lcgp_gtsam.report.style`: the world in metres with a scale bar, every robot
in its own colour named in the key (anchors black squares), the key right of the map; the
animation's frames are 960 x 720 px with the time stamped in the title.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.animation import FuncAnimation
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.report.canvas import atomic_path, new_figure, save_figure
from lcgp_gtsam.report.drawing import draw_world
from lcgp_gtsam.report.style import (
    ANCHOR_MARKER,
    ANIMATION_DPI,
    ANIMATION_SIZE,
    STYLES,
    legend_outside,
    new_styled_figure,
    robot_colors,
    robot_key,
    scale_bar,
    time_stamp,
    use_style,
)

EVENT_STYLE: dict[str, dict[str, Any]] = {
    "collision": {"marker": "X", "color": "crimson", "label": "collision"},
    "intrusion": {"marker": "^", "color": "darkorange", "label": "obstacle intrusion"},
    "bounds": {"marker": "s", "color": "saddlebrown", "label": "bounds exit"},
    "lc": {"marker": "o", "color": "purple", "label": "LC violated", "facecolors": "none"},
}
_COLUMNS = ["run", "robot", "t", "x", "y", "est_x", "est_y", "plan_x", "plan_y"]
_PAIRS = (("x", "y"), ("est_x", "est_y"), ("plan_x", "plan_y"))


def run_tracks(
    scenario: Scenario, executed: pd.DataFrame, run: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(true, estimate, planned) positions (n, T, 2) of ``run`` from the executed table."""
    missing = [c for c in _COLUMNS if c not in executed.columns]
    if missing:
        raise InputError("executed", f"missing column(s) {', '.join(missing)}")
    rows = executed[executed["run"] == run]
    if rows.empty:
        runs = sorted(int(k) for k in executed["run"].unique())
        shown = f"{runs[0]}..{runs[-1]}" if runs else "none"
        raise InputError("run", f"no run {run} in the execution (runs {shown})")
    names = scenario.robot_names
    T = int(rows["t"].max()) + 1
    out = [np.full((len(names), T, 2), np.nan) for _ in range(3)]
    for i, name in enumerate(names):
        r = rows[rows["robot"] == name].sort_values("t")
        t = r["t"].to_numpy(dtype=int)
        for arr, (cx, cy) in zip(out, _PAIRS, strict=True):
            arr[i, t, 0] = r[cx].to_numpy(dtype=float)
            arr[i, t, 1] = r[cy].to_numpy(dtype=float)
    return out[0], out[1], out[2]


def _event_points(
    scenario: Scenario, true: np.ndarray, events: pd.DataFrame, run: int, upto: int | None
) -> dict[str, np.ndarray]:
    """Where to mark each kind of event of ``run`` (up to timestep ``upto``): kind -> (k, 2)."""
    index = {name: i for i, name in enumerate(scenario.robot_names)}
    na = ~scenario.anchors
    pts: dict[str, list[np.ndarray]] = {k: [] for k in EVENT_STYLE}
    rows = events[events["run"] == run] if len(events) else events
    T = true.shape[1]
    for ev in rows.itertuples(index=False):
        t = min(int(ev.t), T - 1)
        if upto is not None and t > upto:
            continue
        kind = str(ev.kind)
        if kind not in pts:
            continue
        who = [index[r] for r in str(ev.robots).split() if r in index]
        if kind == "lc" or not who:
            pts[kind].append(true[na, t].mean(axis=0))
        elif kind == "collision" and len(who) == 2:
            t1 = min(t + 1, T - 1)
            mid = (true[who[0], t] + true[who[0], t1] + true[who[1], t] + true[who[1], t1]) / 4
            pts[kind].append(mid)
        else:
            pts[kind].append(true[who[0], t])
    return {k: np.array(v).reshape(-1, 2) for k, v in pts.items()}


def _draw_events(ax: Axes, points: dict[str, np.ndarray]) -> list[Any]:
    artists = []
    for kind, style in EVENT_STYLE.items():
        p = points.get(kind, np.zeros((0, 2)))
        face = style.get("facecolors", style["color"])
        artists.append(
            ax.scatter(
                p[:, 0],
                p[:, 1],
                marker=style["marker"],
                s=60 if kind == "lc" else 40,
                facecolors=face,
                edgecolors=style["color"],
                linewidths=1.2,
                zorder=6,
            )
        )
    return artists


def _legend(ax: Axes, scenario: Scenario, colors: list[str], kinds: set[str]) -> None:
    """The key right of the map: the line styles, the events that happened, every robot."""
    handles: list[Any] = [
        Line2D([], [], color="0.25", ls="--", lw=1.0, label="planned"),
        Line2D([], [], color="0.25", lw=1.4, label="executed (true)"),
        Line2D([], [], color="0.25", ls=":", lw=0.9, label="estimate"),
    ]
    for kind in EVENT_STYLE:
        if kind in kinds:
            s = EVENT_STYLE[kind]
            handles.append(
                Line2D(
                    [],
                    [],
                    ls="",
                    marker=s["marker"],
                    color=s["color"],
                    markerfacecolor="none" if kind == "lc" else s["color"],
                    label=s["label"],
                )
            )
    handles += robot_key(scenario.robot_names, scenario.anchors.tolist(), colors)
    legend_outside(ax, handles, ncol=2 if len(handles) > 18 else 1)


def _axes(ax: Axes, scenario: Scenario) -> None:
    """The world in metres: obstacles, axis labels, a scale bar."""
    draw_world(ax, scenario)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")
    ax.tick_params(direction="out", length=2.5)
    (x0, x1) = scenario.bounds[0]
    scale_bar(ax, x1 - x0)


def _draw_positions(
    ax: Axes, positions: np.ndarray, colors: list[str], anchors: np.ndarray
) -> tuple[Any, Any]:
    """The robots (dots in their colours) and anchors (black squares) at one timestep."""
    movers = [c for c, a in zip(colors, anchors, strict=True) if not a]
    robots = ax.scatter(
        positions[~anchors, 0],
        positions[~anchors, 1],
        s=28,
        c=movers if movers else None,
        edgecolors="white",
        linewidths=0.4,
        zorder=5,
        gid="robots",
    )
    anchor_pts = ax.scatter(
        positions[anchors, 0],
        positions[anchors, 1],
        s=30,
        c="black",
        marker=ANCHOR_MARKER,
        edgecolors="white",
        linewidths=0.4,
        zorder=5,
        gid="anchors",
    )
    return robots, anchor_pts


def _count(kind: str, n: int) -> str:
    """``"2 collisions"``, ``"1 bounds exit"``, ``"3 LC violated"``."""
    label = str(EVENT_STYLE[kind]["label"])
    plural = n != 1 and kind != "lc"
    return f"{n} {label}{'s' if plural else ''}"


def execution_figure(
    scenario: Scenario,
    executed: pd.DataFrame,
    events: pd.DataFrame,
    run: int = 0,
    *,
    title: str | None = None,
    path: str | Path | None = None,
) -> Figure:
    """Planned against executed tracks of ``run`` with its events marked (module docstring);
    saved to ``path`` when given."""
    true, est, planned = run_tracks(scenario, executed, run)
    anchors = scenario.anchors
    colors = robot_colors(anchors)
    fig = new_styled_figure(7.5, 5.0)
    ax = fig.add_subplot()
    _axes(ax, scenario)
    for i in range(true.shape[0]):
        color = colors[i]
        ax.plot(planned[i, :, 0], planned[i, :, 1], ls="--", lw=1.0, color=color, alpha=0.7)
        ax.plot(true[i, :, 0], true[i, :, 1], lw=1.4, color=color)
        if not anchors[i]:
            ax.plot(est[i, :, 0], est[i, :, 1], ls=":", lw=0.9, color=color, alpha=0.8)
    _draw_positions(ax, true[:, -1], colors, anchors)
    points = _event_points(scenario, true, events, run, None)
    _draw_events(ax, points)
    _legend(ax, scenario, colors, {k for k, p in points.items() if len(p)})
    counts = ", ".join(_count(k, len(p)) for k, p in points.items() if len(p))
    ax.set_title(title or f"{scenario.name}, run {run}: {counts or 'no events'}")
    if path is not None:
        save_figure(fig, path)
    return fig


def execution_animation(
    scenario: Scenario,
    executed: pd.DataFrame,
    events: pd.DataFrame,
    run: int = 0,
    *,
    fps: int = 8,
    hold_s: float = 1.0,
    dpi: int = ANIMATION_DPI,
    path: str | Path | None = None,
) -> FuncAnimation:
    """``run`` frame by frame: the planned tracks, the executed tracks up to t, the robots at
    t and the events so far, the time stamped in the title (960 x 720 px at the default
    ``dpi``). With ``path`` (a .gif) the animation is written there."""
    from matplotlib.animation import PillowWriter

    if path is not None and Path(path).suffix.lower() != ".gif":
        raise InputError("path", f"animations are written as .gif, got {Path(path).suffix!r}")
    if fps <= 0:
        raise InputError("fps", f"must be positive, got {fps}")
    true, _est, planned = run_tracks(scenario, executed, run)
    anchors = scenario.anchors
    colors = robot_colors(anchors)
    T = true.shape[1]
    all_points = _event_points(scenario, true, events, run, None)
    with use_style(STYLES["screen"]):
        fig = new_figure(ANIMATION_SIZE, dpi=dpi, layout="constrained")
        ax = fig.add_subplot()
        _axes(ax, scenario)
        lines = []
        for i in range(true.shape[0]):
            color = colors[i]
            ax.plot(planned[i, :, 0], planned[i, :, 1], ls="--", lw=0.8, color=color, alpha=0.5)
            (line,) = ax.plot([], [], lw=1.3, color=color)
            lines.append(line)
        robots, anchor_pts = _draw_positions(ax, true[:, 0], colors, anchors)
        markers = _draw_events(ax, {k: np.zeros((0, 2)) for k in EVENT_STYLE})
        _legend(ax, scenario, colors, {k for k, p in all_points.items() if len(p)})
        title = ax.set_title("")
    frames = list(range(T)) + [T - 1] * max(0, round(hold_s * fps))

    def update(t: int) -> tuple[Any, ...]:
        for i, line in enumerate(lines):
            line.set_data(true[i, : t + 1, 0], true[i, : t + 1, 1])
        robots.set_offsets(true[~anchors, t])
        anchor_pts.set_offsets(true[anchors, t])
        points = _event_points(scenario, true, events, run, t)
        for artist, kind in zip(markers, EVENT_STYLE, strict=True):
            artist.set_offsets(points[kind])
        title.set_text(f"{scenario.name}, run {run}   {time_stamp(t, scenario.dt)}")
        return (*lines, robots, anchor_pts, *markers, title)

    anim = FuncAnimation(fig, update, frames=frames, interval=1000.0 / fps, blit=False)
    if path is not None:
        with atomic_path(path) as tmp:
            anim.save(tmp, writer=PillowWriter(fps=fps), dpi=dpi)
    return anim
