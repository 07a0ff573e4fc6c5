"""The figure of a localization: estimated and true trajectories with covariance ellipses.

:func:`localization_figure` draws, in the top view (x-y) of the scenario's world, every robot's
estimated trajectory (solid), its true trajectory when known (dashed, same colour), and at a
few timesteps the ``n_sigma`` ellipse of the estimate's marginal x-y covariance (from the
``std_x``, ``std_y`` and ``cov_xy`` columns of ``estimates.csv``). Anchors (robots that know
their position) are black squares. Like every figure of :mod:`lcgp_gtsam.report` it returns
a ``Figure`` on its own canvas and saves only when given ``path=``.

The n-sigma ellipse of a covariance ``C`` around an estimate ``m`` is the set of points ``p``
with Mahalanobis distance ``sqrt((p - m)^T C^-1 (p - m)) = n``: its semi-axes are ``n`` times
the square roots of the eigenvalues of ``C``, along the eigenvectors. In 2-D it holds the true
position with probability ``1 - exp(-n^2 / 2)`` for a Gaussian estimate (39% for n = 1, 86%
for n = 2, 99% for n = 3).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Ellipse, Patch

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.report import style
from lcgp_gtsam.report.canvas import save_figure
from lcgp_gtsam.report.drawing import OBSTACLE_COLOR, draw_world

#: Anchor markers (black, as in every figure of :mod:`lcgp_gtsam.report`).
ANCHOR_COLOR = style.ANCHOR_COLOR


def covariance_ellipse(
    cov: np.ndarray | Sequence[Sequence[float]], n_sigma: float = 2.0
) -> tuple[float, float, float]:
    """``(width, height, angle)`` of the ``n_sigma`` ellipse of a 2x2 covariance.

    ``width`` is the full length of the major axis (``2 n sqrt(lambda_max)``), ``height`` of the
    minor one, ``angle`` the direction of the major axis in degrees counter-clockwise from +x,
    in (-90, 90]: what ``matplotlib.patches.Ellipse`` takes. ``InputError`` for a matrix that
    is not a finite, symmetric, positive semi-definite 2x2 one.
    """
    c = np.asarray(cov, dtype=float)
    if c.shape != (2, 2) or not np.isfinite(c).all():
        raise InputError("covariance", f"expected a finite 2x2 matrix, got shape {c.shape}")
    scale = max(float(np.abs(c).max()), np.finfo(float).tiny)
    if abs(c[0, 1] - c[1, 0]) > 1e-9 * scale:
        raise InputError("covariance", "is not symmetric")
    if not math.isfinite(n_sigma) or n_sigma <= 0:
        raise InputError("n_sigma", f"must be a positive number, got {n_sigma!r}")
    values, vectors = np.linalg.eigh(c)
    if values[0] < -1e-9 * scale:
        raise InputError("covariance", f"is not positive semi-definite (eigenvalue {values[0]:g})")
    minor, major = np.sqrt(np.clip(values, 0.0, None))
    vx, vy = vectors[:, 1]
    angle = math.degrees(math.atan2(vy, vx))
    if angle <= -90.0:
        angle += 180.0
    elif angle > 90.0:
        angle -= 180.0
    return 2.0 * n_sigma * float(major), 2.0 * n_sigma * float(minor), angle


def covariance_from_columns(std_x: float, std_y: float, cov_xy: float) -> np.ndarray:
    """The 2x2 x-y covariance of one estimates.csv row."""
    return np.array([[std_x**2, cov_xy], [cov_xy, std_y**2]], dtype=float)


def ellipse_timesteps(num_timesteps: int, count: int = 4) -> list[int]:
    """``count`` timesteps evenly spaced over [0, T - 1], first and last included."""
    if num_timesteps < 1:
        raise InputError("estimates", "has no timesteps")
    k = min(count, num_timesteps)
    return sorted({int(v) for v in np.rint(np.linspace(0, num_timesteps - 1, k))})


def _positions(frame: pd.DataFrame, columns: list[str], robot: str, T: int) -> np.ndarray:
    """(T, len(columns)) of one robot, NaN at timesteps without a row (breaks the line)."""
    rows = frame.loc[frame["robot"] == robot].set_index("t")
    out = np.full((T, len(columns)), np.nan)
    ts = rows.index.to_numpy(dtype=np.int64)
    out[ts] = rows[columns].to_numpy(dtype=float)
    return out


def _check_frame(frame: pd.DataFrame, name: str, scenario: Scenario, xy: list[str]) -> None:
    missing = [c for c in ["robot", "t", *xy] if c not in frame.columns]
    if missing:
        raise InputError(name, f"missing column(s) {', '.join(missing)}")
    unknown = sorted(set(frame["robot"].astype(str)) - set(scenario.robot_names))
    if unknown:
        raise InputError(name, f"robot {unknown[0]!r} is not in scenario {scenario.name!r}")
    t = pd.to_numeric(frame["t"], errors="coerce").to_numpy(dtype=float)
    if not (np.isfinite(t) & (t >= 0) & (np.round(t) == t)).all():
        raise InputError(f"{name}: t", "must hold whole timesteps 0, 1, 2, ...")
    if frame.duplicated(["robot", "t"]).any():
        raise InputError(f"{name}: t", "a robot has two rows for one timestep")


def _truth_frame(estimates: pd.DataFrame, truth: pd.DataFrame | None) -> pd.DataFrame | None:
    """The true positions: ``truth`` as given, else the ``true_x, true_y`` columns if any."""
    if truth is not None:
        return truth
    if {"true_x", "true_y"} <= set(estimates.columns):
        named = estimates[["robot", "t", "true_x", "true_y"]]
        return named.rename(columns={"true_x": "x", "true_y": "y"})
    return None


def localization_figure(
    scenario: Scenario,
    estimates: pd.DataFrame,
    *,
    truth: pd.DataFrame | None = None,
    ellipse_steps: Sequence[int] | None = None,
    n_sigma: float = 2.0,
    title: str | None = None,
    path: str | Path | None = None,
) -> Figure:
    """Estimated vs true trajectories with ``n_sigma`` marginal covariance ellipses.

    ``estimates`` is a frame in the layout of ``estimates.csv`` (``lcgp localize``): columns
    ``robot, t, x, y`` and, for the ellipses, ``std_x, std_y, cov_xy`` (rows whose position or
    covariance is missing are not drawn). ``truth`` is a frame ``robot, t, x, y`` of true
    positions; without it the ``true_x, true_y`` columns of ``estimates`` are used when present.
    ``ellipse_steps`` (default: 4 timesteps evenly spaced over the estimates) are where ellipses
    are drawn, for every robot that is not an anchor. 3-D scenarios are drawn in the top view
    with the x-y marginals. Every robot has its own colour (anchors black squares), named in
    the key right of the map. With true positions a second panel below the map (the figure's
    second axes) draws each robot's position error over time (``gid="position-error"``).
    Artists carry a ``gid``: ``"estimate"`` and ``"truth"`` lines, ``"covariance-ellipse"``
    patches, ``"anchors"``.
    """
    xy = ["x", "y"]
    _check_frame(estimates, "estimates", scenario, xy)
    true = _truth_frame(estimates, truth)
    if true is not None:
        _check_frame(true, "truth", scenario, xy)
    if not math.isfinite(n_sigma) or n_sigma <= 0:
        raise InputError("n_sigma", f"must be a positive number, got {n_sigma!r}")
    est = estimates.assign(t=pd.to_numeric(estimates["t"]).astype(np.int64))
    T = int(est["t"].max()) + 1
    if true is not None:
        true = true.assign(t=pd.to_numeric(true["t"]).astype(np.int64))
        T = max(T, int(true["t"].max()) + 1)
    steps = ellipse_timesteps(T) if ellipse_steps is None else [int(s) for s in ellipse_steps]
    bad = [s for s in steps if not 0 <= s < T]
    if bad:
        raise InputError("ellipse_steps", f"{bad[0]} is outside [0, {T - 1}]")
    cov_columns = ["std_x", "std_y", "cov_xy"]
    with_cov = set(cov_columns) <= set(est.columns)

    if true is not None:
        fig = style.new_styled_figure(7.6, 8.6)
        ax, err_ax = fig.subplots(2, 1, height_ratios=[3.0, 1.0])
    else:
        fig = style.new_styled_figure(7.6, 6.4)
        ax, err_ax = fig.add_subplot(), None
    draw_world(ax, scenario)
    anchor_of = dict(zip(scenario.robot_names, scenario.anchors.tolist(), strict=True))
    present = [r for r in scenario.robot_names if r in set(est["robot"].astype(str))]
    est = est.assign(robot=est["robot"].astype(str))
    colors = dict(
        zip(scenario.robot_names, style.robot_colors(scenario.anchors.tolist()), strict=True)
    )
    n_ellipses = 0
    for robot in present:
        anchor = anchor_of[robot]
        color = ANCHOR_COLOR if anchor else colors[robot]
        p = _positions(est, xy, robot, T)
        ax.plot(p[:, 0], p[:, 1], color=color, lw=0.6 if anchor else 1.0, zorder=3, gid="estimate")
        if true is not None and not anchor:
            q = _positions(true.assign(robot=true["robot"].astype(str)), xy, robot, T)
            ax.plot(
                q[:, 0], q[:, 1], color=color, lw=0.8, ls="--", alpha=0.7, zorder=2, gid="truth"
            )
            if err_ax is not None:
                err_ax.plot(
                    np.arange(T),
                    np.linalg.norm(p - q, axis=1),
                    color=color,
                    lw=1.0,
                    gid="position-error",
                )
        if anchor:
            at = p[steps]
            ax.scatter(
                at[:, 0],
                at[:, 1],
                s=22,
                c=ANCHOR_COLOR,
                marker=style.ANCHOR_MARKER,
                zorder=4,
                gid="anchors",
            )
            continue
        ax.scatter(p[steps, 0], p[steps, 1], s=10, c=color, zorder=4, gid="ellipse-centres")
        if not with_cov:
            continue
        c = _positions(est, cov_columns, robot, T)
        for s in steps:
            if not (np.isfinite(p[s]).all() and np.isfinite(c[s]).all()):
                continue
            width, height, angle = covariance_ellipse(covariance_from_columns(*c[s]), n_sigma)
            ellipse = Ellipse(
                (float(p[s, 0]), float(p[s, 1])),
                width,
                height,
                angle=angle,
                fill=False,
                ec=color,
                lw=0.9,
                zorder=5,
                gid="covariance-ellipse",
            )
            ax.add_patch(ellipse)
            n_ellipses += 1

    handles = [
        Line2D([], [], color="0.2", lw=1.0, label="estimate"),
        Line2D([], [], color="0.2", lw=0.8, ls="--", label="truth") if true is not None else None,
        Line2D(
            [], [], ls="", marker="o", ms=6, mfc="none", mec="0.2", label=f"{n_sigma:g}σ ellipse"
        )
        if n_ellipses
        else None,
        Patch(fc=OBSTACLE_COLOR, label="obstacle") if scenario.obstacles else None,
    ]
    key = style.robot_key(present, [anchor_of[r] for r in present], [colors[r] for r in present])
    style.legend_outside(ax, key + [h for h in handles if h is not None])
    style.metre_axes(ax)
    (x0, x1) = scenario.bounds[0]
    style.scale_bar(ax, x1 - x0)
    if err_ax is not None:
        err_ax.set_xlabel("timestep t")
        err_ax.set_ylabel("position error (m)")
        err_ax.set_ylim(bottom=0.0)
        err_ax.grid(lw=0.4, alpha=0.5)
        err_ax.set_title("distance of each estimate from the true position")
    view = " (top view, x-y marginals)" if scenario.dimension == 3 else ""
    shown = ", ".join(str(s) for s in steps)
    subtitle = f"{n_sigma:g}-sigma marginal covariance ellipses at t = {shown}{view}"
    if not n_ellipses:
        subtitle = f"no covariances to draw{view}"
    ax.set_title(f"{title or scenario.name}\n{subtitle}")
    if path is not None:
        save_figure(fig, path)
    return fig
