"""Result figures: plan snapshots (paper Fig. 2), error bars (Fig. 3), LC profiles, errors over
time, animations.

Every figure function returns a ``matplotlib.figure.Figure`` (:func:`animate` returns a
``FuncAnimation``) and writes a file only when given ``path=`` (format from the suffix: .png,
.pdf, .svg; the file is written under a temporary name and renamed, so it is never half
written). Figures are built with the object-oriented API on their own Agg canvas, never through
``pyplot``: they neither depend on nor change the process-wide backend, are not kept alive by a
global registry, and display in a notebook like any returned figure::

    from lcgp_gtsam.report import figures
    fig = figures.snapshots(scenario, result.trajectories)       # shown inline
    figures.lambda_min_plot({"lcgp": result.lambda_min}, 0.25, path="lam.png")

Sizes, fonts and the file type follow :mod:`lcgp_gtsam.report.style` (``"screen"``: PNGs for
the README and for looking at results; ``"paper"``: serif vector PDFs a column wide, inside
``style.use_style("paper")``).

Conventions shared by all figures (see :mod:`lcgp_gtsam.report.style`): maps in metres with
ticks and a scale bar, every robot in its own colour named in a key, anchors black squares
(black, not the red of :mod:`lcgp_gtsam.report.drawing`, because red is used here for range
edges of a network that violates the localizability constraint), obstacles grey, legends
outside the data; every planner has one colour (:data:`PLANNER_COLORS`) and one label
(:data:`PLANNER_LABELS`) in every figure; a planner that failed is the word "failed" where its
data would be; error bars say what they span and over how many trials. The main artists carry
a ``gid`` (``"range-edges"``, ``"trails"``, ``"lc-bound"``, ``"failed"``, ...) so that
scripts and tests can find them.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
from matplotlib.animation import FuncAnimation
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection, PathCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import NullLocator
from matplotlib.transforms import blended_transform_factory

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.fim import fim_batch, spectral_measures
from lcgp_gtsam.io.columns import with_current_names
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.report.canvas import atomic_path, new_figure, save_figure
from lcgp_gtsam.report.drawing import draw_world
from lcgp_gtsam.report.style import (
    ANCHOR_COLOR,
    ANCHOR_MARKER,
    ANIMATION_DPI,
    ANIMATION_SIZE,
    ROBOT_PALETTE,
    STYLES,
    ci_label,
    legend_outside,
    new_styled_figure,
    robot_colors,
    scale_bar,
    time_stamp,
    use_style,
)
from lcgp_gtsam.report.style import robot_key as style_robot_key

if TYPE_CHECKING:
    from lcgp_gtsam.montecarlo.evaluation import EvaluationResult

logger = logging.getLogger(__name__)

#: One colour per planner, the same in every figure.
PLANNER_COLORS: dict[str, str] = {
    "lcgp": "tab:blue",
    "astar": "tab:orange",
    "rrt": "tab:purple",
    "potential-field": "tab:brown",
}
#: Display names of the planners.
PLANNER_LABELS: dict[str, str] = {
    "lcgp": "LCGP",
    "astar": "A*",
    "rrt": "RRT",
    "potential-field": "Potential field",
}
#: Colours for planners not listed above, in order of first appearance.
_EXTRA_COLORS = ("tab:gray", "tab:olive", "tab:cyan", "tab:pink")

#: Range-edge colours: the network satisfies / violates the LC at that timestep.
LC_OK_COLOR = "tab:green"
LC_VIOLATED_COLOR = "tab:red"
#: Anchor marker colour in these figures (see the module docstring).
FIG_ANCHOR_COLOR = ANCHOR_COLOR


# ---------------------------------------------------------------------------------------------
# Small public helpers (also what the tests check directly).


def range_pairs(positions: np.ndarray, sensing_radius: float) -> np.ndarray:
    """Index pairs (i < j) of robots closer than ``sensing_radius``: the range edges, (m, 2).

    Distances use every coordinate (3-D networks too), exactly like the FIM.
    """
    p = np.asarray(positions, dtype=float)
    if p.ndim != 2:
        raise InputError("positions", f"expected an (n, d) array, got shape {p.shape}")
    d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1)
    i, j = np.nonzero(np.triu(d < sensing_radius, 1))
    return np.stack([i, j], axis=1)


def _network_fims(scenario: Scenario, traj: np.ndarray) -> list[np.ndarray | None]:
    """The FIM of the network at every timestep; None where robots coincide (FIM undefined)."""
    batch = np.transpose(traj, (1, 0, 2))
    anchors, radius, noise = scenario.anchors, scenario.sensing_radius, scenario.noise
    try:
        return list(fim_batch(batch, anchors, radius, noise))
    except InputError:  # coincident robots somewhere: redo one timestep at a time
        fims: list[np.ndarray | None] = []
        for conf in batch:
            try:
                fims.append(fim_batch(conf[None], anchors, radius, noise)[0])
            except InputError:
                fims.append(None)
        return fims


def _measures(scenario: Scenario, traj: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lambda_min, trace(F^-1), defined) per timestep; NaN where the FIM is undefined."""
    fims = _network_fims(scenario, traj)
    lam = np.full(len(fims), np.nan)
    trace_inv = np.full(len(fims), np.nan)
    present = [(k, f) for k, f in enumerate(fims) if f is not None]
    good = [k for k, _ in present]
    if present:
        lam[good], trace_inv[good] = spectral_measures(np.stack([f for _, f in present]))
    defined = np.zeros(len(fims), dtype=bool)
    defined[good] = True
    return lam, trace_inv, defined


def lc_status(scenario: Scenario, trajectories: np.ndarray) -> np.ndarray:
    """Whether the network satisfies the scenario's LC at each timestep: (T,) bool.

    The FIM of every configuration comes from :func:`fim_batch` and is tested with
    ``scenario.constraints.satisfied_measures``. A trivial constraint, or a network of anchors
    only, is always satisfied. A configuration with coincident robots (FIM undefined) counts as
    violated.
    """
    traj = _check_trajectories(scenario, trajectories)
    if scenario.constraints.is_trivial:
        return np.ones(traj.shape[1], dtype=bool)
    lam, trace_inv, defined = _measures(scenario, traj)
    ok = np.zeros(traj.shape[1], dtype=bool)
    ok[defined] = scenario.constraints.satisfied_measures(lam[defined], trace_inv[defined])
    return ok


def lambda_min_series(scenario: Scenario, trajectories: np.ndarray) -> np.ndarray:
    """lambda_min(F) of the whole network at each timestep: (T,) floats.

    +inf for a network of anchors only, NaN where robots coincide (FIM undefined); the input of
    :func:`lambda_min_plot` for one plan.
    """
    traj = _check_trajectories(scenario, trajectories)
    return _measures(scenario, traj)[0]


def planner_color(planner: str, order: Sequence[str] = ()) -> str:
    """The planner's colour; unknown planners get a spare colour by position in ``order``."""
    if planner in PLANNER_COLORS:
        return PLANNER_COLORS[planner]
    extras = [p for p in order if p not in PLANNER_COLORS]
    k = extras.index(planner) if planner in extras else 0
    return _EXTRA_COLORS[k % len(_EXTRA_COLORS)]


def planner_label(planner: str) -> str:
    return PLANNER_LABELS.get(planner, planner)


# ---------------------------------------------------------------------------------------------
# Internals.


def _finish(fig: Figure, path: str | Path | None) -> Figure:
    """Save ``fig`` when a path is given; return it either way."""
    if path is not None:
        out = save_figure(fig, path)
        logger.debug("saved %s", out)
    return fig


def _check_trajectories(scenario: Scenario, trajectories: np.ndarray) -> np.ndarray:
    traj = np.asarray(trajectories, dtype=float)
    n, d = len(scenario.robots), scenario.dimension
    if traj.ndim != 3 or traj.shape[0] != n or traj.shape[2] != d or traj.shape[1] == 0:
        raise InputError(
            "trajectories", f"expected shape ({n}, T, {d}) with T >= 1, got {traj.shape}"
        )
    if not np.all(np.isfinite(traj)):
        raise InputError("trajectories", "contains NaN or infinite coordinates")
    return traj


def _ordered_planners(names: Sequence[str]) -> list[str]:
    """Known planners in the canonical order, then the others in order of appearance."""
    seen = list(dict.fromkeys(str(n) for n in names))
    return [p for p in PLANNER_COLORS if p in seen] + [p for p in seen if p not in PLANNER_COLORS]


def _require_columns(df: pd.DataFrame, name: str, columns: Sequence[str]) -> None:
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise InputError(name, f"missing column(s) {', '.join(missing)}")


def _use_log(values: np.ndarray, ratio: float = 30.0) -> bool:
    """Log scale when the positive finite values span more than ``ratio``."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v) & (v > 0)]
    return v.size > 1 and v.max() / v.min() > ratio


def _draw_network(
    ax: Axes,
    positions: np.ndarray,
    colors: Sequence[str],
    anchors: np.ndarray,
    sensing_radius: float,
    edge_color: str,
    scale: float = 1.0,
) -> tuple[LineCollection, PathCollection, PathCollection]:
    """Range edges and robots of one configuration; returns the artists (for animation).

    Robots get their own colour (``colors``), anchors are black squares; ``scale`` enlarges
    markers and lines.
    """
    p = np.asarray(positions, dtype=float)
    pairs = range_pairs(p, sensing_radius)
    xy = p[:, :2]
    edges = LineCollection(
        xy[pairs], colors=edge_color, lw=0.8 * scale, alpha=0.6, zorder=1, gid="range-edges"
    )
    ax.add_collection(edges)
    movers = [c for c, a in zip(colors, anchors, strict=True) if not a]
    robots = ax.scatter(
        xy[~anchors, 0],
        xy[~anchors, 1],
        s=18 * scale**2,
        c=movers if movers else None,
        zorder=3,
        edgecolors="white",
        linewidths=0.4,
        gid="robots",
    )
    anchor_pts = ax.scatter(
        xy[anchors, 0],
        xy[anchors, 1],
        s=20 * scale**2,
        c=FIG_ANCHOR_COLOR,
        marker=ANCHOR_MARKER,
        zorder=3,
        edgecolors="white",
        linewidths=0.4,
        gid="anchors",
    )
    return edges, robots, anchor_pts


def robot_key(scenario: Scenario, colors: Sequence[str]) -> list[Line2D]:
    """Legend handles naming every robot of ``scenario`` in its colour, the anchors as one
    black square (:func:`~lcgp_gtsam.report.style.robot_key`)."""
    return style_robot_key(scenario.robot_names, scenario.anchors.tolist(), colors)


def _network_legend_handles(with_ok: bool, with_violated: bool) -> list[Any]:
    handles: list[Any] = []
    if with_ok:
        handles.append(Line2D([], [], color=LC_OK_COLOR, lw=1.2, label="range (LC holds)"))
    if with_violated:
        handles.append(Line2D([], [], color=LC_VIOLATED_COLOR, lw=1.2, label="range (LC violated)"))
    handles.append(Line2D([], [], color="0.3", lw=0.8, alpha=0.6, label="path so far"))
    handles.append(Line2D([], [], ls="", marker="o", ms=5, mfc="none", mec="0.35", label="goal"))
    return handles


def _map_axes(ax: Axes, scenario: Scenario, *, ylabel: bool = True) -> None:
    """The world in metres: bounds, obstacles, ticks, axis labels, a scale bar."""
    draw_world(ax, scenario)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)" if ylabel else "")
    ax.tick_params(direction="out", length=2.5)
    (x0, x1) = scenario.bounds[0]
    scale_bar(ax, x1 - x0)


# ---------------------------------------------------------------------------------------------
# 1. Snapshots of a plan (paper Fig. 2).


def default_timesteps(num_timesteps: int, panels: int = 5) -> list[int]:
    """``panels`` timesteps evenly spaced over [0, T - 1], first and last included."""
    if num_timesteps < 1:
        raise InputError("trajectories", "has no timesteps")
    k = min(panels, num_timesteps)
    return sorted({int(v) for v in np.rint(np.linspace(0, num_timesteps - 1, k))})


def snapshots(
    scenario: Scenario,
    trajectories: np.ndarray,
    timesteps: Sequence[int] | None = None,
    *,
    title: str | None = None,
    lc_ok: Sequence[bool] | np.ndarray | None = None,
    path: str | Path | None = None,
) -> Figure:
    """A row of map panels of the plan at a few timesteps, like the paper's Fig. 2.

    Each panel is the world in metres (ticks, a scale bar) with the obstacles, every robot in
    its own colour (anchors black squares; the key names them), the range edges
    (``gid="range-edges"``: pairs closer than the sensing radius; green while the network
    satisfies the LC, red when it violates it, from ``lc_ok`` or computed from the FIM), each
    robot's path up to that timestep in its colour (``gid="trails"``) and the goals (rings).
    ``timesteps`` defaults to 5 evenly spaced ones from 0 to T - 1. 3-D plans are drawn in
    the top view (x-y). The legend is below the panels.
    """
    traj = _check_trajectories(scenario, trajectories)
    steps = traj.shape[1]
    ts = default_timesteps(steps) if timesteps is None else [int(t) for t in timesteps]
    if not ts:
        raise InputError("timesteps", "is empty")
    bad = [t for t in ts if not 0 <= t < steps]
    if bad:
        raise InputError("timesteps", f"{bad[0]} is outside [0, {steps - 1}]")
    ok = _lc_flags(scenario, traj, lc_ok)
    anchors = scenario.anchors
    colors = robot_colors(anchors)
    (x0, x1), (y0, y1) = scenario.bounds[0], scenario.bounds[1]
    panel_h = 2.6 * (y1 - y0 + 2) / (x1 - x0 + 2)
    fig = new_styled_figure(2.6 * len(ts), panel_h + 1.3, wide=len(ts) > 1)
    axes = fig.subplots(1, len(ts), squeeze=False, sharey=True)[0]
    goals = scenario.goals
    for k, (ax, t) in enumerate(zip(axes, ts, strict=True)):
        _map_axes(ax, scenario, ylabel=k == 0)
        ax.scatter(
            goals[:, 0],
            goals[:, 1],
            s=18,
            facecolors="none",
            edgecolors="0.35",
            linewidths=0.6,
            zorder=2,
        )
        trails = [traj[i, : t + 1, :2] for i in range(traj.shape[0])]
        ax.add_collection(
            LineCollection(trails, colors=colors, lw=0.8, alpha=0.6, zorder=1, gid="trails")
        )
        color = LC_OK_COLOR if ok[t] else LC_VIOLATED_COLOR
        _draw_network(ax, traj[:, t], colors, anchors, scenario.sensing_radius, color)
        ax.set_title(f"t = {t}", color="black" if ok[t] else LC_VIOLATED_COLOR)
    shown = ok[ts]
    handles = robot_key(scenario, colors) + _network_legend_handles(
        bool(shown.any()), bool((~shown).any())
    )
    legend_outside(fig, handles, where="below", ncol=min(len(handles), 2 * len(ts) + 2))
    if title:
        fig.suptitle(title)
    return _finish(fig, path)


def _lc_flags(
    scenario: Scenario, traj: np.ndarray, lc_ok: Sequence[bool] | np.ndarray | None
) -> np.ndarray:
    if lc_ok is None:
        return lc_status(scenario, traj)
    ok = np.asarray(lc_ok, dtype=bool).reshape(-1)
    if ok.shape[0] != traj.shape[1]:
        raise InputError(
            "lc_ok", f"expected {traj.shape[1]} flags (one per timestep), got {ok.shape[0]}"
        )
    return ok


# ---------------------------------------------------------------------------------------------
# 2. Max localization error per case and planner (paper Fig. 3, with confidence intervals).


def _trial_counts(frame: pd.DataFrame, rows: pd.Series | None = None) -> int | str | None:
    """The N of the error bars: the ``trials`` column of the rows with a value (one number, or
    a range ``"4-20"`` when they differ); None without the column."""
    if "trials" not in frame:
        return None
    col = frame["trials"] if rows is None else frame.loc[rows, "trials"]
    values = sorted({int(v) for v in pd.to_numeric(col, errors="coerce").dropna() if v > 0})
    if not values:
        return None
    return values[0] if len(values) == 1 else f"{values[0]}-{values[-1]}"


def mle_bars(
    table: pd.DataFrame, *, log: bool | None = None, path: str | Path | None = None
) -> Figure:
    """Grouped bars of the max localization error: one group per case, one bar per planner.

    ``table`` has one row per (case, planner) with ``mle_mean``, ``mle_ci95_low`` and
    ``mle_ci95_high`` (a Table I); the error bars span the 95% confidence interval of the
    mean, and their legend entry says so with the number of trials (the ``trials`` column,
    when present). A planner without a value for a case gets no bar: the word "failed" stands
    in its slot when the row's ``success`` is false, "no data" when there is no value
    otherwise (``gid="failed"`` / ``"no-data"`` texts). ``log`` forces the y scale; by default
    it is logarithmic when the values span more than a factor 30 (baselines that lose
    localization are far off). Tables with the old column names (``mle_ci_low``, ...) are read
    too, for one release.
    """
    table = with_current_names(table, "table")
    cols = ["case", "planner", "mle_mean", "mle_ci95_low", "mle_ci95_high"]
    _require_columns(table, "table", cols)
    if table.empty:
        raise InputError("table", "has no rows")
    dup = table.duplicated(["case", "planner"])
    if dup.any():
        row = table[dup].iloc[0]
        raise InputError("table", f"case {row['case']} / planner {row['planner']} listed twice")
    cases = sorted(int(c) for c in table["case"].unique())
    planners = _ordered_planners(table["planner"].tolist())
    mean = np.full((len(planners), len(cases)), np.nan)
    low, high = mean.copy(), mean.copy()
    failed = np.zeros(mean.shape, dtype=bool)
    for _, row in table.iterrows():
        j, i = planners.index(str(row["planner"])), cases.index(int(row["case"]))
        mean[j, i] = row["mle_mean"]
        low[j, i], high[j, i] = row["mle_ci95_low"], row["mle_ci95_high"]
        failed[j, i] = "success" in row and not bool(row["success"])
    mean[failed] = np.nan
    has = np.isfinite(mean)
    use_log = _use_log(np.concatenate([mean[has], high[has]])) if log is None else log

    fig = new_styled_figure(max(4.5, 1.25 * len(cases) + 2.6), 3.3, wide=len(cases) > 2)
    ax = fig.add_subplot()
    width = 0.8 / len(planners)
    base = np.arange(len(cases), dtype=float)
    bottom_band = blended_transform_factory(ax.transData, ax.transAxes)
    for j, planner in enumerate(planners):
        color = planner_color(planner, planners)
        x = base + (j - (len(planners) - 1) / 2) * width
        ok = has[j]
        lo = np.where(np.isfinite(low[j]), mean[j] - low[j], 0.0).clip(min=0.0)
        hi = np.where(np.isfinite(high[j]), high[j] - mean[j], 0.0).clip(min=0.0)
        ax.bar(
            x[ok],
            mean[j, ok],
            width * 0.9,
            color=color,
            label=planner_label(planner),
            yerr=np.vstack([lo[ok], hi[ok]]),
            capsize=2.5,
            error_kw={"elinewidth": 0.9, "ecolor": "0.15"},
            zorder=2,
        )
        for k in np.flatnonzero(~ok):
            word, gid = ("failed", "failed") if failed[j, k] else ("no data", "no-data")
            ax.text(
                x[k],
                0.02,
                word,
                transform=bottom_band,
                rotation=90,
                ha="center",
                va="bottom",
                fontsize="x-small",
                color=color,
                gid=gid,
            )
    if use_log:
        ax.set_yscale("log")
        vals = np.concatenate([mean[has], low[has][low[has] > 0]])
        vals = vals[vals > 0]
        if vals.size:
            tops = np.concatenate([mean[has], high[has][np.isfinite(high[has])]])
            ax.set_ylim(
                10 ** (math.floor(math.log10(vals.min())) - 0.3),
                10 ** (math.log10(np.nanmax(tops)) + 0.25),
            )
    else:
        tops = np.where(np.isfinite(high), high, mean)[has]
        ax.set_ylim(0.0, 1.08 * float(tops.max()) if tops.size and tops.max() > 0 else 1.0)
    ax.set_xticks(base, [f"case {c}" for c in cases])
    ax.set_xlim(-0.6, len(cases) - 0.4)
    ax.set_ylabel("max localization error (m)")
    ax.grid(axis="y", lw=0.4, alpha=0.5, zorder=0)
    ax.set_axisbelow(True)
    handles, _ = ax.get_legend_handles_labels()
    handles.append(Line2D([], [], color="0.15", lw=0.9, label=ci_label(_trial_counts(table))))
    legend_outside(ax, handles)
    return _finish(fig, path)


# ---------------------------------------------------------------------------------------------
# 3. lambda_min(F) per timestep.


def lambda_min_plot(
    profiles: Mapping[str, Sequence[float] | np.ndarray] | Sequence[float] | np.ndarray,
    bound: float | None = None,
    *,
    title: str | None = None,
    path: str | Path | None = None,
) -> Figure:
    """lambda_min(F) of the network over time, one line per planner, on a symlog y axis.

    ``profiles`` maps planner names to their lambda_min per timestep (``PlanResult.lambda_min``
    or :func:`lambda_min_series`); a single sequence is drawn as one line labelled "plan".
    ``bound`` (the E-optimality bound) is drawn dashed (``gid="lc-bound"``); None or <= 0 draws
    no bound. The y axis is linear near zero and logarithmic above (symlog, the linear part
    up to a tenth of the bound), so a network that loses localization (lambda_min near 0 or
    a rounding error below it) sits at the bottom instead of stretching the axis over twenty
    decades: values <= 0 (a singular FIM) are drawn at 0, on a dotted line labelled
    "singular" (``gid="singular-floor"``). Infinite values (no non-anchor in the network) and
    NaN are skipped. The legend is right of the axes.
    """
    if not isinstance(profiles, Mapping):
        profiles = {"plan": profiles}
    if not profiles:
        raise InputError("profiles", "is empty")
    curves = {p: np.asarray(v, dtype=float).reshape(-1) for p, v in profiles.items()}
    finite = np.concatenate([v[np.isfinite(v) & (v > 0)] for v in curves.values()])
    beta = float(bound) if bound is not None and bound > 0 else None
    reference = beta if beta is not None else (float(np.median(finite)) if finite.size else 1.0)
    linthresh = 10.0 ** math.floor(math.log10(reference)) / 10.0
    order = _ordered_planners(list(curves))
    fig = new_styled_figure(6.6, 3.2)
    ax = fig.add_subplot()
    any_singular = False
    for planner in order:
        v = curves[planner].copy()
        v[np.isinf(v)] = np.nan
        singular = np.isfinite(v) & (v <= 0)
        any_singular |= bool(singular.any())
        v[singular] = 0.0
        t = np.arange(v.shape[0])
        ax.plot(
            t,
            v,
            lw=1.3,
            color=planner_color(planner, order),
            label=planner_label(planner),
            marker="." if v.shape[0] <= 60 else None,
            ms=3,
            gid=f"lambda-min-{planner}",
        )
    if beta is not None:
        ax.axhline(
            beta,
            ls="--",
            color="0.2",
            lw=1.0,
            label=f"LC bound β = {beta:g}",
            gid="lc-bound",
        )
    if any_singular:
        ax.axhline(
            0.0,
            ls=":",
            color="0.5",
            lw=0.8,
            label="singular (λmin ≤ 0)",
            gid="singular-floor",
        )
    ax.set_yscale("symlog", linthresh=linthresh, linscale=0.5)
    top = max([*finite.tolist(), *([beta] if beta is not None else []), linthresh])
    ax.set_ylim(0.0, top * 2.0)
    ax.set_xlabel("timestep t")
    ax.set_ylabel("λmin(F) (1/m²)")
    heading = "smallest FIM eigenvalue over the plan"
    ax.set_title(f"{title}: {heading}" if title else heading)
    ax.grid(lw=0.4, alpha=0.5, which="major")
    handles, _ = ax.get_legend_handles_labels()
    legend_outside(ax, handles)
    return _finish(fig, path)


# ---------------------------------------------------------------------------------------------
# 4. Localization errors over time (from a Monte Carlo evaluation).


def _table(data: pd.DataFrame | EvaluationResult, attr: str, name: str) -> pd.DataFrame:
    """A frame given directly, or the ``attr`` table of an ``EvaluationResult``."""
    frame = data if isinstance(data, pd.DataFrame) else getattr(data, attr, None)
    if not isinstance(frame, pd.DataFrame):
        raise InputError(name, f"expected a DataFrame or an EvaluationResult, got {type(data)}")
    return frame


def _trials_of(data: Any, trials: int | None) -> int | None:
    if trials is not None:
        return int(trials)
    summary = getattr(data, "summary", None)
    if isinstance(summary, dict) and isinstance(summary.get("trials"), int):
        return int(summary["trials"])
    return None


def _shade_violations(ax: Axes, t: np.ndarray, lc_ok: np.ndarray) -> bool:
    """Light red bands over the runs of timesteps that violate the LC; whether there were any."""
    bad = ~lc_ok
    edges = np.flatnonzero(np.diff(np.concatenate([[False], bad, [False]]).astype(int)))
    for first, stop in zip(edges[::2], edges[1::2], strict=True):
        ax.axvspan(
            t[first] - 0.5,
            t[stop - 1] + 0.5,
            color=LC_VIOLATED_COLOR,
            alpha=0.12,
            lw=0,
            zorder=0,
            gid="lc-violated",
        )
    return bool(bad.any())


def error_plot(
    timesteps: pd.DataFrame | EvaluationResult,
    *,
    trials: int | None = None,
    title: str | None = None,
    path: str | Path | None = None,
) -> Figure:
    """RMS localization error per timestep against the CRLB, and the mean error with its 95%
    confidence band beside it.

    The CRLB bounds the per-robot RMS error, not the mean (which is smaller), so the RMS line
    is the one to compare with the bound; the mean is drawn apart (dotted) and labelled as
    such. ``timesteps`` is an evaluation's ``timesteps.csv`` (or the ``EvaluationResult``):
    columns ``t``, ``mean_error``, ``ci95`` (half width of the interval), ``crlb`` and (drawn
    when present) ``rms_error``; with ``lc_ok`` the timesteps that violate the LC are shaded
    red. ``trials`` (default: the result's) is the N the band's label names. Artists: the RMS
    line (``gid="rms-error"``), the mean line (``gid="mean-error"``), the band
    (``gid="ci95"``), the bound (``gid="crlb"``). Timesteps with no localized trial (NaN) are
    gaps. The legend is right of the axes.
    """
    df = _table(timesteps, "timesteps", "timesteps")
    _require_columns(df, "timesteps", ["t", "mean_error", "ci95", "crlb"])
    if df.empty:
        raise InputError("timesteps", "has no rows")
    n = _trials_of(timesteps, trials)
    df = df.sort_values("t")
    t = df["t"].to_numpy(float)
    mean = df["mean_error"].to_numpy(float)
    half = df["ci95"].to_numpy(float)
    fig = new_styled_figure(6.6, 3.2)
    ax = fig.add_subplot()
    violated = False
    if "lc_ok" in df:
        violated = _shade_violations(ax, t, df["lc_ok"].astype(bool).to_numpy())
    if "rms_error" in df:
        rms = df["rms_error"].to_numpy(float)
        ax.plot(
            t, rms, color="0.1", lw=1.4, label="RMS error (bounded by the CRLB)", gid="rms-error"
        )
    crlb = df["crlb"].to_numpy(float, copy=True)
    crlb[~np.isfinite(crlb)] = np.nan
    ax.plot(t, crlb, ls="--", color="0.35", lw=1.0, label="CRLB (RMS bound)", gid="crlb")
    ax.plot(
        t,
        mean,
        color=PLANNER_COLORS["lcgp"],
        lw=1.0,
        ls=":",
        label="mean error (not what the CRLB bounds)",
        gid="mean-error",
    )
    band = np.isfinite(half) & np.isfinite(mean)
    ax.fill_between(
        t,
        np.where(band, mean - half, np.nan),
        np.where(band, mean + half, np.nan),
        color=PLANNER_COLORS["lcgp"],
        alpha=0.22,
        lw=0,
        label=ci_label(n, "mean error"),
        gid="ci95",
    )
    ax.set_xlabel("timestep t")
    ax.set_ylabel("localization error (m)")
    ax.set_ylim(bottom=0.0)
    heading = "localization error over the plan"
    ax.set_title(f"{title}: {heading}" if title else heading)
    ax.grid(lw=0.4, alpha=0.5)
    handles, _labels = ax.get_legend_handles_labels()
    if violated:
        handles.append(Patch(color=LC_VIOLATED_COLOR, alpha=0.12, label="LC violated"))
    legend_outside(ax, handles)
    return _finish(fig, path)


def robot_error_plot(
    errors: pd.DataFrame | EvaluationResult,
    *,
    scenario: Scenario | None = None,
    title: str | None = None,
    path: str | Path | None = None,
) -> Figure:
    """Each robot's localization error per timestep, averaged over the trials: one line each.

    ``errors`` is an evaluation's ``errors.csv`` (or the ``EvaluationResult``): columns
    ``t``, ``robot`` and ``error`` (NaN where the robot was not localized). With
    ``scenario`` every robot has the colour it has in the plan's figures
    (:func:`~lcgp_gtsam.report.style.robot_colors`). The lines carry ``gid="robot-<name>"``;
    the key is right of the axes.
    """
    df = _table(errors, "errors", "errors")
    _require_columns(df, "errors", ["t", "robot", "error"])
    if df.empty:
        raise InputError("errors", "has no rows")
    means = df.groupby(["robot", "t"], sort=False)["error"].mean()
    robots = list(dict.fromkeys(df["robot"].astype(str)))
    if scenario is not None:
        of = dict(zip(scenario.robot_names, robot_colors(scenario.anchors), strict=True))
        colors = [of.get(name, "0.5") for name in robots]
    else:
        colors = [ROBOT_PALETTE[k % len(ROBOT_PALETTE)] for k in range(len(robots))]
    fig = new_styled_figure(6.6, 3.2)
    ax = fig.add_subplot()
    for name, color in zip(robots, colors, strict=True):
        series = means.loc[name].sort_index()
        ax.plot(
            series.index.to_numpy(float),
            series.to_numpy(float),
            lw=1.0,
            color=color,
            label=name,
            gid=f"robot-{name}",
        )
    ax.set_xlabel("timestep t")
    ax.set_ylabel("mean localization error (m)")
    ax.set_ylim(bottom=0.0)
    heading = "error of each robot (mean over trials)"
    ax.set_title(f"{title}: {heading}" if title else heading)
    ax.grid(lw=0.4, alpha=0.5)
    handles, _ = ax.get_legend_handles_labels()
    legend_outside(ax, handles, ncol=2 if len(robots) > 12 else 1)
    return _finish(fig, path)


# ---------------------------------------------------------------------------------------------
# 5. Animation of a plan.


def animate(
    scenario: Scenario,
    trajectories: np.ndarray,
    *,
    fps: int = 8,
    lc_ok: Sequence[bool] | np.ndarray | None = None,
    hold_s: float = 1.0,
    dpi: int = ANIMATION_DPI,
    path: str | Path | None = None,
) -> FuncAnimation:
    """The plan as an animation: one frame per timestep, then the last one held ``hold_s``.

    The world in metres with a scale bar, every robot in its colour with its path so far,
    anchors as black squares, the key right of the map. Range edges are green at timesteps
    where the network satisfies the LC (``lc_ok[t]``, or computed from the FIM when not
    given) and red where it violates it; the frame title stamps the time (timestep and
    seconds) and says which. Frames are 960 x 720 px at the default ``dpi``. With ``path`` (a
    .gif) the animation is written there; either way it is returned, e.g. for
    ``IPython.display.HTML(anim.to_jshtml())`` in a notebook, or ``anim.save("plan.mp4")``.
    """
    from matplotlib.animation import PillowWriter

    if path is not None and Path(path).suffix.lower() != ".gif":
        raise InputError("path", f"animations are written as .gif, got {Path(path).suffix!r}")
    if fps <= 0:
        raise InputError("fps", f"must be positive, got {fps}")
    if hold_s < 0:
        raise InputError("hold_s", f"must be at least 0, got {hold_s}")
    traj = _check_trajectories(scenario, trajectories)
    steps = traj.shape[1]
    ok = _lc_flags(scenario, traj, lc_ok)
    anchors = scenario.anchors
    colors = robot_colors(anchors)
    with use_style(STYLES["screen"]):
        fig = new_figure(ANIMATION_SIZE, dpi=dpi, layout="constrained")
        ax = fig.add_subplot()
        _map_axes(ax, scenario)
        goals = scenario.goals
        ax.scatter(
            goals[:, 0],
            goals[:, 1],
            s=30,
            facecolors="none",
            edgecolors="0.35",
            linewidths=0.8,
            zorder=2,
        )
        trails = LineCollection(
            [traj[i, :1, :2] for i in range(traj.shape[0])],
            colors=colors,
            lw=1.0,
            alpha=0.6,
            zorder=1,
            gid="trails",
        )
        ax.add_collection(trails)
        edges, robots, anchor_pts = _draw_network(
            ax,
            traj[:, 0],
            colors,
            anchors,
            scenario.sensing_radius,
            LC_OK_COLOR if ok[0] else LC_VIOLATED_COLOR,
            scale=1.6,
        )
        handles = robot_key(scenario, colors) + _network_legend_handles(
            bool(ok.any()), bool((~ok).any())
        )
        legend_outside(ax, handles, ncol=2 if len(handles) > 16 else 1)
        title = ax.set_title("")
    frames = list(range(steps)) + [steps - 1] * max(0, round(hold_s * fps))

    def update(t: int) -> tuple[Any, ...]:
        pos = traj[:, t]
        pairs = range_pairs(pos, scenario.sensing_radius)
        edges.set_segments(pos[:, :2][pairs])
        edges.set_color(LC_OK_COLOR if ok[t] else LC_VIOLATED_COLOR)
        trails.set_segments([traj[i, : t + 1, :2] for i in range(traj.shape[0])])
        robots.set_offsets(pos[~anchors, :2])
        anchor_pts.set_offsets(pos[anchors, :2])
        state = "LC holds" if ok[t] else "LC violated"
        title.set_text(f"{scenario.name}   {time_stamp(t, scenario.dt)}   {state}")
        title.set_color("black" if ok[t] else LC_VIOLATED_COLOR)
        return edges, trails, robots, anchor_pts, title

    anim = FuncAnimation(
        fig, update, frames=frames, interval=1000.0 / fps, blit=False, repeat=False
    )
    if path is not None:
        with atomic_path(path) as tmp:
            anim.save(tmp, writer=PillowWriter(fps=fps), dpi=dpi)
        logger.debug("saved %s (%d frames)", path, len(frames))
    return anim


# ---------------------------------------------------------------------------------------------
# 6. Trade-off of the E-optimality bound.


def _bound_axis(ax: Axes, bound: np.ndarray) -> None:
    """The bounds on the x axis, each one a labelled tick: logarithmic when they span more
    than a factor 4, symlog (linear up to the smallest positive bound) when 0 is one of
    them, linear otherwise; every bound (failed ones too) inside the limits."""
    positive = bound[bound > 0]
    spread = positive.size > 1 and positive.max() / positive.min() > 4.0
    if spread and np.all(bound > 0):
        ax.set_xscale("log")
        ax.set_xlim(bound.min() / 1.4, bound.max() * 1.4)
    elif spread:
        ax.set_xscale("symlog", linthresh=float(positive.min()), linscale=0.6)
        ax.set_xlim(min(0.0, bound.min()) - 0.3 * positive.min(), bound.max() * 1.4)
    else:
        span = bound.max() - bound.min()
        pad = 0.05 * span if span > 0 else 0.5
        ax.set_xlim(bound.min() - pad, bound.max() + pad)
    ax.set_xticks(bound, [f"{b:g}" for b in bound])
    ax.xaxis.set_minor_locator(NullLocator())


def tradeoff(
    sweep: pd.DataFrame,
    references: Mapping[str, Mapping[str, float]] | None = None,
    *,
    path: str | Path | None = None,
) -> Figure:
    """Max localization error and travelled distance of LCGP against the E-optimality bound.

    ``sweep`` has one row per bound: ``bound``, ``success``, ``mle_mean``, ``mle_ci95_low``,
    ``mle_ci95_high``, ``ad_mean`` (optional ``ad_ci95_low``/``ad_ci95_high`` add error bars
    to the right panel; ``trials`` is the N the error bars' label names) as in tradeoff.csv.
    ``references`` maps baseline planners (A*, RRT: no LC) to their ``mle_mean`` and
    ``ad_mean``, drawn as horizontal lines. A bound where planning failed has no point: the
    word "failed" stands at its place on the x axis (``gid="failed"`` texts); the LCGP line
    is ``gid="lcgp-sweep"``. Old column
    names (``mle_ci_low``, ...) are read too, for one release. The legend is below the panels.
    """
    sweep = with_current_names(sweep, "sweep")
    _require_columns(
        sweep,
        "sweep",
        ["bound", "success", "mle_mean", "mle_ci95_low", "mle_ci95_high", "ad_mean"],
    )
    if sweep.empty:
        raise InputError("sweep", "has no rows")
    references = references or {}
    df = sweep.sort_values("bound")
    bound = df["bound"].to_numpy(float)
    success = df["success"].to_numpy(bool)
    ref_order = _ordered_planners(list(references))
    n = _trial_counts(df, df["success"].astype(bool))
    fig = new_styled_figure(8.2, 3.5, wide=True)
    ax_mle, ax_ad = fig.subplots(1, 2)
    lcgp = PLANNER_COLORS["lcgp"]
    panels = (
        (ax_mle, "mle", "max localization error (m)"),
        (ax_ad, "ad", "mean distance travelled (m)"),
    )
    for ax, key, ylabel in panels:
        mean = df[f"{key}_mean"].to_numpy(float)
        good = success & np.isfinite(mean)
        lo_col, hi_col = f"{key}_ci95_low", f"{key}_ci95_high"
        yerr = None
        if lo_col in df and hi_col in df:
            lo = np.nan_to_num(mean - df[lo_col].to_numpy(float)).clip(min=0.0)
            hi = np.nan_to_num(df[hi_col].to_numpy(float) - mean).clip(min=0.0)
            yerr = np.vstack([lo[good], hi[good]])
        sweep_line = ax.errorbar(
            bound[good],
            mean[good],
            yerr=yerr,
            fmt="o-",
            color=lcgp,
            ms=4,
            lw=1.3,
            capsize=3,
            elinewidth=0.9,
            label="LCGP",
            zorder=3,
        ).lines[0]
        sweep_line.set_gid("lcgp-sweep")
        values = [*mean[good].tolist()]
        for planner in ref_order:
            v = float(references[planner].get(f"{key}_mean", math.nan))
            if math.isfinite(v):
                values.append(v)
                ax.axhline(
                    v,
                    ls="--",
                    lw=1.1,
                    color=planner_color(planner, ref_order),
                    label=f"{planner_label(planner)} (no LC)",
                )
        if key == "mle" and _use_log(np.asarray(values)):
            ax.set_yscale("log")
        band = blended_transform_factory(ax.transData, ax.transAxes)
        for b in bound[~success]:
            ax.text(
                b,
                0.03,
                "failed",
                transform=band,
                rotation=90,
                ha="center",
                va="bottom",
                fontsize="x-small",
                color=LC_VIOLATED_COLOR,
                bbox={"fc": "white", "ec": "none", "pad": 0.6},  # readable over a reference
                zorder=4,
                gid="failed",
            )
        ax.set_xlabel("E-optimality bound β (1/m²)")
        ax.set_ylabel(ylabel)
        ax.grid(lw=0.4, alpha=0.5)
        _bound_axis(ax, bound)
    handles, labels = [], []
    for ax in (ax_mle, ax_ad):  # a reference may have a value in one panel only
        for h, label in zip(*ax.get_legend_handles_labels(), strict=True):
            if label not in labels:
                handles.append(h)
                labels.append(label)
    first = labels.index("LCGP")  # the sweep first, then the references
    handles.insert(0, handles.pop(first))
    handles.append(Line2D([], [], color=lcgp, lw=0.9, label=ci_label(n)))
    legend_outside(fig, handles, where="below", ncol=len(handles))
    return _finish(fig, path)
