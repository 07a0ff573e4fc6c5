"""Result figures: plan snapshots (paper Fig. 2), error bars (Fig. 3), LC profiles, animations.

Every function writes one file and returns its ``Path``. Figures are built with the
object-oriented API (``matplotlib.figure.Figure`` on an explicit Agg canvas), never through
``pyplot``, so they neither depend on nor change the process-wide backend and need no closing.
They are kept small (dpi ~110, PNGs of a few tens of KB) because they are committed for the
README.

Conventions shared by all figures: non-anchors are blue dots, anchors black squares (black, not
the red of :mod:`lcgp_gtsam.report.drawing`, because red is used here for range edges of a
network that violates the localizability constraint), obstacles grey; every planner has one colour
(:data:`PLANNER_COLORS`) and one label (:data:`PLANNER_LABELS`) in every figure.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PathCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle
from matplotlib.transforms import blended_transform_factory

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.fim import fim_batch, spectral_measures
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.report.drawing import ROBOT_COLOR, draw_world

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
FIG_ANCHOR_COLOR = "black"

DPI = 110
_PNG_METADATA: dict[str, str | None] = {"Software": None}  # no version stamp: stable diffs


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


def lc_status(scenario: Scenario, trajectories: np.ndarray) -> np.ndarray:
    """Whether the network satisfies the scenario's LC at each timestep: (T,) bool.

    The FIM of every configuration comes from :func:`fim_batch` and is tested with
    ``scenario.constraints.satisfied``. A trivial constraint, or a network of anchors only, is
    always satisfied. A configuration with coincident robots (FIM undefined) counts as violated.
    """
    traj = _check_trajectories(scenario, trajectories)
    steps = traj.shape[1]
    if scenario.constraints.is_trivial:
        return np.ones(steps, dtype=bool)
    batch = np.transpose(traj, (1, 0, 2))
    anchors, radius, noise = scenario.anchors, scenario.sensing_radius, scenario.noise
    try:
        fims = list(fim_batch(batch, anchors, radius, noise))
    except InputError:  # coincident robots somewhere: redo one timestep at a time
        fims = []
        for conf in batch:
            try:
                fims.append(fim_batch(conf[None], anchors, radius, noise)[0])
            except InputError:
                fims.append(None)
    ok = np.zeros(len(fims), dtype=bool)
    good = [k for k, f in enumerate(fims) if f is not None]
    if good:
        lam, trace_inv = spectral_measures(np.stack([fims[k] for k in good]))
        ok[good] = scenario.constraints.satisfied_measures(lam, trace_inv)
    return ok


def edge_colors(scenario: Scenario, positions: np.ndarray, lc_ok: bool | None = None) -> list[str]:
    """Colour of each range edge of one configuration, in :func:`range_pairs` order.

    All edges are :data:`LC_OK_COLOR` when the network satisfies the LC and
    :data:`LC_VIOLATED_COLOR` otherwise; ``lc_ok`` overrides the FIM check.
    """
    pos = np.asarray(positions, dtype=float)
    if lc_ok is None:
        lc_ok = bool(lc_status(scenario, pos[:, None, :])[0])
    n_edges = range_pairs(pos, scenario.sensing_radius).shape[0]
    return [LC_OK_COLOR if lc_ok else LC_VIOLATED_COLOR] * n_edges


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


def _new_figure(figsize: tuple[float, float], **kw) -> Figure:
    fig = Figure(figsize=figsize, **kw)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | Path, dpi: int = DPI) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    kw = {"metadata": _PNG_METADATA} if out.suffix.lower() == ".png" else {}
    fig.savefig(out, dpi=dpi, **kw)
    return out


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
    anchors: np.ndarray,
    sensing_radius: float,
    color: str,
    scale: float = 1.0,
) -> tuple[LineCollection, PathCollection, PathCollection]:
    """Range edges and robots of one configuration; returns the artists (for animation).

    ``scale`` enlarges markers and lines (for the low-dpi animation frames).
    """
    p = np.asarray(positions, dtype=float)
    pairs = range_pairs(p, sensing_radius)
    xy = p[:, :2]
    edges = LineCollection(xy[pairs], colors=color, lw=0.7 * scale, alpha=0.55, zorder=1)
    ax.add_collection(edges)
    robots = ax.scatter(
        xy[~anchors, 0],
        xy[~anchors, 1],
        s=14 * scale**2,
        c=ROBOT_COLOR,
        zorder=3,
        edgecolors="white",
        linewidths=0.3,
    )
    anchor_pts = ax.scatter(
        xy[anchors, 0],
        xy[anchors, 1],
        s=16 * scale**2,
        c=FIG_ANCHOR_COLOR,
        marker="s",
        zorder=3,
        edgecolors="white",
        linewidths=0.3,
    )
    return edges, robots, anchor_pts


def _network_legend_handles(with_ok: bool, with_violated: bool) -> list:
    handles = [
        Line2D([], [], ls="", marker="o", ms=4.5, color=ROBOT_COLOR, label="robot"),
        Line2D([], [], ls="", marker="s", ms=4.5, color=FIG_ANCHOR_COLOR, label="anchor"),
    ]
    if with_ok:
        handles.append(Line2D([], [], color=LC_OK_COLOR, lw=1.2, label="range (LC holds)"))
    if with_violated:
        handles.append(Line2D([], [], color=LC_VIOLATED_COLOR, lw=1.2, label="range (LC violated)"))
    handles.append(Line2D([], [], color="0.3", lw=0.8, alpha=0.5, label="path so far"))
    handles.append(Line2D([], [], ls="", marker="o", ms=4.5, mfc="none", mec="0.35", label="goal"))
    return handles


def _map_axes(ax: Axes, scenario: Scenario) -> None:
    draw_world(ax, scenario)
    ax.set_xticks([])
    ax.set_yticks([])
    for s in ax.spines.values():
        s.set_visible(False)


# ---------------------------------------------------------------------------------------------
# 1. Snapshots of a plan (paper Fig. 2).


def default_timesteps(num_timesteps: int, panels: int = 5) -> list[int]:
    """``panels`` timesteps evenly spaced over [0, T - 1], first and last included."""
    if num_timesteps < 1:
        raise InputError("trajectories", "has no timesteps")
    k = min(panels, num_timesteps)
    return sorted({int(v) for v in np.rint(np.linspace(0, num_timesteps - 1, k))})


def snapshot_figure(
    scenario: Scenario,
    trajectories: np.ndarray,
    path: str | Path,
    timesteps: Sequence[int] | None = None,
    title: str | None = None,
    *,
    lc_ok: Sequence[bool] | np.ndarray | None = None,
) -> Path:
    """A row of map panels of the plan at a few timesteps, like the paper's Fig. 2.

    Each panel shows the obstacles, the robots (anchors as black squares), the range edges
    (pairs closer than the sensing radius; green while the network satisfies the LC, red when
    it violates it, from ``lc_ok`` or computed from the FIM), each robot's path up to that
    timestep (faint) and the goals (rings). ``timesteps`` defaults to 5 evenly spaced ones
    from 0 to T - 1.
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
    fig = _new_figure((2.55 * len(ts), 3.05), layout="constrained")
    axes = fig.subplots(1, len(ts), squeeze=False)[0]
    goals = scenario.goals
    for ax, t in zip(axes, ts, strict=True):
        _map_axes(ax, scenario)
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
        ax.add_collection(LineCollection(trails, colors="0.3", lw=0.6, alpha=0.4, zorder=1))
        color = LC_OK_COLOR if ok[t] else LC_VIOLATED_COLOR
        _draw_network(ax, traj[:, t], anchors, scenario.sensing_radius, color)
        ax.set_title(f"t = {t}", fontsize=9, color="black" if ok[t] else LC_VIOLATED_COLOR)
    shown = ok[ts]
    fig.legend(
        handles=_network_legend_handles(bool(shown.any()), bool((~shown).any())),
        loc="outside lower center",
        ncol=6,
        fontsize=7,
        frameon=False,
    )
    if title:
        fig.suptitle(title, fontsize=10)
    return _save(fig, path)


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


def mle_bar_chart(table: pd.DataFrame, path: str | Path, *, log: bool | None = None) -> Path:
    """Grouped bars of the max localization error: one group per case, one bar per planner.

    ``table`` has one row per (case, planner) with ``mle_mean``, ``mle_ci_low`` and
    ``mle_ci_high``; the error bars span the confidence interval. A planner without a value
    for a case (NaN: planning failed, or no row at all) gets a hatched empty box at the
    bottom of its slot. ``log`` forces the y scale; by default it is logarithmic when the
    values span more than a factor 30 (baselines that lose localization are far off).
    """
    cols = ["case", "planner", "mle_mean", "mle_ci_low", "mle_ci_high"]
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
    for _, row in table.iterrows():
        j, i = planners.index(str(row["planner"])), cases.index(int(row["case"]))
        mean[j, i], low[j, i], high[j, i] = row["mle_mean"], row["mle_ci_low"], row["mle_ci_high"]
    has = np.isfinite(mean)
    use_log = _use_log(np.concatenate([mean[has], high[has]])) if log is None else log

    fig = _new_figure((max(4.5, 1.25 * len(cases) + 2.0), 3.3), layout="constrained")
    ax = fig.add_subplot()
    width = 0.8 / len(planners)
    base = np.arange(len(cases), dtype=float)
    bottom_band = blended_transform_factory(ax.transData, ax.transAxes)
    any_failed = False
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
        for xi in x[~ok]:
            any_failed = True
            ax.add_patch(
                Rectangle(
                    (xi - 0.45 * width, 0.0),
                    0.9 * width,
                    0.07,
                    transform=bottom_band,
                    fill=False,
                    hatch="////",
                    edgecolor=color,
                    lw=0.8,
                    zorder=2,
                )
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
    if any_failed:
        handles.append(Patch(fill=False, hatch="////", edgecolor="0.3", label="failed / no data"))
    fig.legend(
        handles=handles, fontsize=7, ncol=len(handles), loc="outside upper center", frameon=False
    )
    return _save(fig, path)


# ---------------------------------------------------------------------------------------------
# 3. lambda_min(F) per timestep.


def lambda_min_figure(
    case_name: str,
    profiles: Mapping[str, Sequence[float] | np.ndarray],
    bound: float | None,
    path: str | Path,
) -> Path:
    """lambda_min(F) of the network over time, one line per planner, log y axis.

    ``bound`` (the E-optimality bound) is drawn dashed; None or <= 0 draws no bound. Infinite
    values (no non-anchor in the network) are skipped; values <= 0 (a singular FIM: the
    network is not localizable) are drawn on a dotted floor line labelled "singular".
    """
    if not profiles:
        raise InputError("profiles", "is empty")
    curves = {p: np.asarray(v, dtype=float).reshape(-1) for p, v in profiles.items()}
    finite = np.concatenate([v[np.isfinite(v) & (v > 0)] for v in curves.values()])
    active = bound is not None and bound > 0
    ref = [float(bound)] if active else []
    lowest = min([*finite.tolist(), *ref], default=1.0)
    floor = 10.0 ** (math.floor(math.log10(lowest)) - 1)
    order = _ordered_planners(list(curves))
    fig = _new_figure((5.6, 3.2), layout="constrained")
    ax = fig.add_subplot()
    any_singular = False
    for planner in order:
        v = curves[planner].copy()
        v[np.isinf(v)] = np.nan
        singular = np.isfinite(v) & (v <= 0)
        any_singular |= bool(singular.any())
        v[singular] = floor
        t = np.arange(v.shape[0])
        ax.plot(
            t,
            v,
            lw=1.3,
            color=planner_color(planner, order),
            label=planner_label(planner),
            marker="." if v.shape[0] <= 60 else None,
            ms=3,
        )
    if active:
        ax.axhline(
            float(bound),
            ls="--",
            color="0.2",
            lw=1.0,
            label=rf"LC bound $\beta$ = {float(bound):g}",
        )
    if any_singular:
        ax.axhline(floor, ls=":", color="0.5", lw=0.8, label=r"singular ($\lambda_{\min} \leq 0$)")
    ax.set_yscale("log")
    ax.set_xlabel("timestep t")
    ax.set_ylabel(r"$\lambda_{\min}(F)$  (E-optimality)")
    ax.set_title(f"{case_name}: smallest FIM eigenvalue over the plan", fontsize=9)
    ax.grid(lw=0.4, alpha=0.5, which="major")
    ax.legend(fontsize=7, framealpha=0.9)
    return _save(fig, path)


# ---------------------------------------------------------------------------------------------
# 4. Animated GIF of a plan.


def animate_plan(
    scenario: Scenario,
    trajectories: np.ndarray,
    path: str | Path,
    fps: int = 8,
    lc_ok: Sequence[bool] | np.ndarray | None = None,
    *,
    hold_s: float = 1.0,
    dpi: int = 70,
) -> Path:
    """An animated GIF of the plan: one frame per timestep, then the last one held ``hold_s``.

    Range edges are green at timesteps where the network satisfies the LC (``lc_ok[t]``, or
    computed from the FIM when not given) and red where it violates it; the frame title says
    which. About 25 KB per frame at the default size (4 x 4 in, 70 dpi).
    """
    from matplotlib.animation import FuncAnimation, PillowWriter

    out = Path(path)
    if out.suffix.lower() != ".gif":
        raise InputError("path", f"animations are written as .gif, got {out.suffix!r}")
    if fps <= 0:
        raise InputError("fps", f"must be positive, got {fps}")
    traj = _check_trajectories(scenario, trajectories)
    steps = traj.shape[1]
    ok = _lc_flags(scenario, traj, lc_ok)
    anchors = scenario.anchors
    fig = _new_figure((4.0, 4.0))
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.02, top=0.92)
    ax = fig.add_subplot()
    _map_axes(ax, scenario)
    goals = scenario.goals
    ax.scatter(
        goals[:, 0],
        goals[:, 1],
        s=16,
        facecolors="none",
        edgecolors="0.35",
        linewidths=0.6,
        zorder=2,
    )
    edges, robots, anchor_pts = _draw_network(
        ax,
        traj[:, 0],
        anchors,
        scenario.sensing_radius,
        LC_OK_COLOR if ok[0] else LC_VIOLATED_COLOR,
        scale=1.4,
    )
    title = ax.set_title("", fontsize=9)
    frames = list(range(steps)) + [steps - 1] * max(0, round(hold_s * fps))

    def update(t: int) -> tuple:
        pos = traj[:, t]
        pairs = range_pairs(pos, scenario.sensing_radius)
        edges.set_segments(pos[:, :2][pairs])
        edges.set_color(LC_OK_COLOR if ok[t] else LC_VIOLATED_COLOR)
        robots.set_offsets(pos[~anchors, :2])
        anchor_pts.set_offsets(pos[anchors, :2])
        state = "LC holds" if ok[t] else "LC violated"
        title.set_text(f"{scenario.name}   t = {t}   {state}")
        title.set_color("black" if ok[t] else LC_VIOLATED_COLOR)
        return edges, robots, anchor_pts, title

    anim = FuncAnimation(fig, update, frames=frames, blit=False, repeat=False)
    out.parent.mkdir(parents=True, exist_ok=True)
    anim.save(out, writer=PillowWriter(fps=fps), dpi=dpi)
    return out


# ---------------------------------------------------------------------------------------------
# 5. Trade-off of the E-optimality bound.


def tradeoff_figure(
    sweep: pd.DataFrame,
    references: Mapping[str, Mapping[str, float]],
    path: str | Path,
) -> Path:
    """Max localization error and travelled distance of LCGP against the E-optimality bound.

    ``sweep`` has one row per bound: ``bound``, ``success``, ``mle_mean``, ``mle_ci_low``,
    ``mle_ci_high``, ``ad_mean`` (optional ``ad_ci_low``/``ad_ci_high`` add error bars to the
    right panel). ``references`` maps baseline planners (A*, RRT: no LC) to their
    ``mle_mean`` and ``ad_mean``, drawn as horizontal lines. Bounds where planning failed
    are marked with a red x at the bottom of both panels.
    """
    _require_columns(
        sweep, "sweep", ["bound", "success", "mle_mean", "mle_ci_low", "mle_ci_high", "ad_mean"]
    )
    if sweep.empty:
        raise InputError("sweep", "has no rows")
    df = sweep.sort_values("bound")
    bound = df["bound"].to_numpy(float)
    success = df["success"].to_numpy(bool)
    ref_order = _ordered_planners(list(references))
    log_x = bool(np.all(bound > 0)) and _use_log(bound, ratio=20.0)
    fig = _new_figure((8.2, 3.3), layout="constrained")
    ax_mle, ax_ad = fig.subplots(1, 2)
    lcgp = PLANNER_COLORS["lcgp"]
    panels = (
        (ax_mle, "mle", "max localization error (m)"),
        (ax_ad, "ad", "mean distance travelled (m)"),
    )
    for ax, key, ylabel in panels:
        mean = df[f"{key}_mean"].to_numpy(float)
        good = success & np.isfinite(mean)
        lo_col, hi_col = f"{key}_ci_low", f"{key}_ci_high"
        yerr = None
        if lo_col in df and hi_col in df:
            lo = np.nan_to_num(mean - df[lo_col].to_numpy(float)).clip(min=0.0)
            hi = np.nan_to_num(df[hi_col].to_numpy(float) - mean).clip(min=0.0)
            yerr = np.vstack([lo[good], hi[good]])
        ax.errorbar(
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
        )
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
        failed = bound[~success]
        if failed.size:
            ax.autoscale_view()
            lo, hi = ax.get_ylim()  # room at the bottom for the failure marks
            if ax.get_yscale() == "log":
                ax.set_ylim(lo / (hi / lo) ** 0.12, hi)
            else:
                ax.set_ylim(lo - 0.12 * (hi - lo), hi)
            centre = float(np.exp(np.log(failed).mean()) if log_x else failed.mean())
            band = blended_transform_factory(ax.transData, ax.transAxes)
            ax.plot(
                failed,
                np.full(failed.size, 0.04),
                "x",
                color=LC_VIOLATED_COLOR,
                ms=7,
                mew=1.8,
                transform=band,
                clip_on=False,
                label="planning failed",
                zorder=4,
            )
            ax.annotate(
                "planning failed",
                (centre, 0.04),
                xycoords=band,
                xytext=(0, 7),
                textcoords="offset points",
                ha="center",
                fontsize=7,
                color=LC_VIOLATED_COLOR,
            )
        ax.set_xlabel(r"E-optimality bound $\beta$")
        ax.set_ylabel(ylabel)
        ax.grid(lw=0.4, alpha=0.5)
        if log_x:
            ax.set_xscale("log")
        else:
            span = bound.max() - bound.min()
            pad = 0.05 * span if span > 0 else 0.5
            ax.set_xlim(bound.min() - pad, bound.max() + pad)
    handles, labels = ax_mle.get_legend_handles_labels()
    first = labels.index("LCGP")  # the sweep first, then the references and the failures
    handles.insert(0, handles.pop(first))
    labels.insert(0, labels.pop(first))
    fig.legend(
        handles, labels, loc="outside lower center", ncol=len(handles), fontsize=7, frameon=False
    )
    return _save(fig, path)
