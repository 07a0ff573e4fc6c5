"""Result figures: each returns a Figure (or an animation), writes only when given a path,
handles missing data, and colours the LC state."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from PIL import Image

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.fim import fim_batch, spectral_measures
from lcgp_gtsam.model.roadmap import build_roadmap
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.report import drawing, figures

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
BAD_T = 4  # the timestep at which the synthetic plan violates the LC


def small_scenario(**kw) -> Scenario:
    data = {
        "name": "tiny",
        "bounds": {"x": [0, 10], "y": [0, 10]},
        "obstacles": [{"circle": {"center": [5, 8], "radius": 0.8}}],
        "robots": [
            {"name": "a0", "start": [1, 1], "goal": [5, 1], "anchor": True},
            {"name": "a1", "start": [1, 3], "goal": [5, 3], "anchor": True},
            {"name": "a2", "start": [3, 1], "goal": [7, 1], "anchor": True},
            {"name": "r0", "start": [2.5, 2.5], "goal": [6.5, 2.5]},
            {"name": "r1", "start": [3, 3.5], "goal": [7, 3.5]},
        ],
        "sensing_radius": 4.0,
        "constraints": {"e_optimality": 0.25},
    }
    data.update(kw)
    return Scenario.from_dict(data)


def scenario_3d() -> Scenario:
    """Five robots at different heights, a disc and a triangle (vertical prisms) in between."""
    return Scenario.from_dict(
        {
            "name": "tiny3d",
            "dimension": 3,
            "bounds": {"x": [0, 10], "y": [0, 8], "z": [0, 4]},
            "obstacles": [
                {"circle": {"center": [5, 4], "radius": 1.0}},
                {"polygon": {"points": [[7.5, 1], [8.5, 1], [8.5, 3]]}},
            ],
            "robots": [
                {"name": "a0", "start": [1, 1, 0.5], "goal": [1, 1, 0.5], "anchor": True},
                {"name": "a1", "start": [1, 6, 3.5], "goal": [1, 6, 3.5], "anchor": True},
                {"name": "a2", "start": [2, 3, 2.0], "goal": [2, 3, 2.0], "anchor": True},
                {"name": "a3", "start": [2, 5, 1.0], "goal": [2, 5, 1.0], "anchor": True},
                {"name": "r0", "start": [3, 2, 1.0], "goal": [9, 6, 3.0]},
            ],
            "sensing_radius": 6.0,
            "roadmap": {"samples": 60, "max_edge": 3.5},
        }
    )


def synthetic_plan(scn: Scenario, steps: int = 9) -> np.ndarray:
    """Everyone moves 0.5 m right per step; at BAD_T robot r1 is far out of range of all."""
    shift = np.zeros((1, steps, 2))
    shift[0, :, 0] = 0.5 * np.arange(steps)
    traj = scn.starts[:, None, :] + shift
    traj[4, BAD_T] = [9.5, 9.5]
    return traj


def red_pixels(frame: Image.Image) -> int:
    """Pixels of the red of violated range edges (not the orange of a robot: g close to b)."""
    rgb = np.asarray(frame.convert("RGB"), dtype=int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return int(np.sum((r > 150) & (r - g > 60) & (r - b > 60) & (abs(g - b) < 40)))


def is_png(path: Path) -> bool:
    return path.stat().st_size > 1000 and path.read_bytes()[:8] == PNG_MAGIC


def by_gid(ax, gid: str) -> list:
    return [a for a in ax.get_children() if a.get_gid() == gid]


def legend_labels(legend) -> list[str]:
    return [t.get_text() for t in legend.get_texts()]


def outside(fig: Figure, legend, ax) -> bool:
    """Whether ``legend`` (drawn) lies outside the data area of ``ax``."""
    fig.canvas.draw()
    a, b = legend.get_window_extent(), ax.get_window_extent()
    return a.x0 >= b.x1 - 1 or a.x1 <= b.x0 + 1 or a.y0 >= b.y1 - 1 or a.y1 <= b.y0 + 1


def crop_to(frame: Image.Image, fig: Figure, ax) -> Image.Image:
    """The part of an animation frame inside ``ax`` (the frame is the figure at its dpi)."""
    box = ax.get_window_extent()
    height = frame.size[1]
    return frame.crop((int(box.x0), int(height - box.y1), int(box.x1), int(height - box.y0)))


@pytest.fixture()
def no_files(tmp_path, monkeypatch):
    """Run in an empty folder and check that nothing was written there (nor in pyplot)."""
    monkeypatch.chdir(tmp_path)
    before = plt.get_fignums()
    yield
    assert os.listdir(tmp_path) == []
    assert plt.get_fignums() == before


def test_lc_status_flags_the_violating_timestep():
    scn = small_scenario()
    traj = synthetic_plan(scn)
    ok = figures.lc_status(scn, traj)
    assert ok.tolist() == [t != BAD_T for t in range(traj.shape[1])]
    # the same answer as lambda_min of the FIMs against the bound
    fims = fim_batch(np.transpose(traj, (1, 0, 2)), scn.anchors, scn.sensing_radius, scn.noise)
    lam = spectral_measures(fims)[0]
    assert np.array_equal(ok, lam >= 0.25)
    np.testing.assert_allclose(figures.lambda_min_series(scn, traj), lam)


def test_lc_status_edge_cases():
    scn = small_scenario()
    traj = synthetic_plan(scn)
    trivial = small_scenario(constraints={"e_optimality": 0.0})
    assert figures.lc_status(trivial, traj).all()
    coincident = traj.copy()
    coincident[3, 2] = coincident[0, 2]  # FIM undefined: counted as violated, others unchanged
    ok = figures.lc_status(scn, coincident)
    assert not ok[2] and not ok[BAD_T] and ok.sum() == traj.shape[1] - 2
    lam = figures.lambda_min_series(scn, coincident)
    assert np.isnan(lam[2]) and np.isfinite(np.delete(lam, 2)).all()
    with pytest.raises(InputError, match="trajectories"):
        figures.lc_status(scn, traj[:3])


def test_snapshots_returns_a_figure_and_writes_nothing_without_a_path(no_files):
    scn = small_scenario()
    traj = synthetic_plan(scn)
    assert figures.default_timesteps(9) == [0, 2, 4, 6, 8]
    assert figures.default_timesteps(3) == [0, 1, 2]
    fig = figures.snapshots(scn, traj, title="tiny")
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 5
    ok_rgba, bad_rgba = to_rgba(figures.LC_OK_COLOR), to_rgba(figures.LC_VIOLATED_COLOR)
    for ax, t in zip(fig.axes, [0, 2, 4, 6, 8], strict=True):
        (trails,) = by_gid(ax, "trails")
        assert len(trails.get_segments()) == len(scn.robots)  # one line per robot
        assert len(trails.get_segments()[0]) == t + 1  # the path so far
        (edges,) = by_gid(ax, "range-edges")
        n_edges = len(figures.range_pairs(traj[:, t], scn.sensing_radius))
        assert len(edges.get_segments()) == n_edges > 0
        colour = tuple(edges.get_edgecolor()[0][:3])
        assert colour == (bad_rgba if t == BAD_T else ok_rgba)[:3]
        assert ax.get_title() == f"t = {t}"
        # the map in metres with a scale bar; every robot's trail in that robot's colour
        assert ax.get_xlabel() == "x (m)" and ax.get_aspect() == 1.0
        assert [a.get_text() for a in by_gid(ax, "scale-bar-label")] == ["2 m"]
        (bar,) = by_gid(ax, "scale-bar")
        assert np.ptp(bar.get_xdata()) == pytest.approx(2.0)
        trail_colours = {tuple(c) for c in trails.get_edgecolor()[3:]}
        assert len(trail_colours) == 2  # r0 and r1 differ
    assert fig.axes[0].get_ylabel() == "y (m)"
    (legend,) = fig.legends
    labels = legend_labels(legend)
    assert labels[:3] == ["r0", "r1", "anchors a0, a1, a2"]
    assert {"range (LC holds)", "range (LC violated)", "goal"} <= set(labels)
    colours = {h.get_label(): to_rgba(h.get_color()) for h in legend.legend_handles}
    assert colours["anchors a0, a1, a2"] == to_rgba("black")
    robots = by_gid(fig.axes[0], "robots")[0]
    assert [tuple(c) for c in robots.get_facecolor()] == [colours["r0"], colours["r1"]]
    assert all(outside(fig, legend, ax) for ax in fig.axes)
    # explicit flags override the FIM check
    fig = figures.snapshots(scn, traj, timesteps=[0, BAD_T, 8], lc_ok=np.ones(9, bool))
    assert len(fig.axes) == 3
    (edges,) = by_gid(fig.axes[1], "range-edges")
    assert tuple(edges.get_edgecolor()[0][:3]) == ok_rgba[:3]
    with pytest.raises(InputError, match="timesteps"):
        figures.snapshots(scn, traj, timesteps=[0, 9])
    with pytest.raises(InputError, match="lc_ok"):
        figures.snapshots(scn, traj, lc_ok=[True])


@pytest.mark.parametrize("suffix", [".png", ".pdf", ".svg"])
def test_snapshots_with_a_path_writes_that_file_and_returns_the_figure(tmp_path, suffix):
    scn = small_scenario()
    out = tmp_path / "sub" / f"snap{suffix}"
    fig = figures.snapshots(scn, synthetic_plan(scn), path=out)
    assert isinstance(fig, Figure) and out.is_file() and out.stat().st_size > 1000
    if suffix == ".png":
        assert is_png(out)
    assert sorted(p.name for p in out.parent.iterdir()) == [out.name]  # no temporary left over
    with pytest.raises(InputError, match="unsupported image type"):
        figures.snapshots(scn, synthetic_plan(scn), path=tmp_path / "snap.bmp")


def _mle_table() -> pd.DataFrame:
    """A Table I: four planners on three cases, 20 trials; RRT failed on case 2, no row for the
    potential field on case 3, no CI for A* on case 1."""
    rows = []
    for case in (1, 2, 3):
        for planner, m in (("lcgp", 0.4), ("astar", 2.0), ("rrt", 9.0), ("potential-field", 1.1)):
            v = m * (1 + 0.1 * case)
            rows.append(
                {
                    "case": case,
                    "planner": planner,
                    "success": True,
                    "trials": 20,
                    "mle_mean": v,
                    "mle_ci95_low": 0.8 * v,
                    "mle_ci95_high": 1.2 * v,
                }
            )
    df = pd.DataFrame(rows)
    failed = (df["case"] == 2) & (df["planner"] == "rrt")
    df.loc[failed, ["mle_mean", "mle_ci95_low", "mle_ci95_high"]] = np.nan
    df.loc[failed, ["success", "trials"]] = [False, 0]
    # no row at all for (3, potential-field), and a CI missing for (1, astar)
    df = df[~((df["case"] == 3) & (df["planner"] == "potential-field"))]
    no_ci = (df["case"] == 1) & (df["planner"] == "astar")
    df.loc[no_ci, ["mle_ci95_low", "mle_ci95_high"]] = np.nan
    return df


def _bars(ax) -> list:
    return [p for p in ax.patches if p.get_fill()]


@pytest.mark.parametrize("log", [None, False])
def test_mle_bars_handles_failed_planners(no_files, log):
    table = _mle_table()
    fig = figures.mle_bars(table, log=log)
    (ax,) = fig.axes
    assert ax.get_yscale() == ("log" if log is None else "linear")  # values span > 30x
    # 12 slots: 10 bars with a value; the failed RRT run is a word, never a bar
    bars = _bars(ax)
    assert len(bars) == 10 and not [p for p in ax.patches if p.get_hatch()]
    assert sorted(round(b.get_height(), 9) for b in bars) == sorted(
        round(v, 9) for v in table["mle_mean"].dropna()
    )
    (failed,) = by_gid(ax, "failed")
    (missing,) = by_gid(ax, "no-data")
    assert failed.get_text() == "failed" and missing.get_text() == "no data"
    # the word stands in the slot of RRT (third of four planners) on case 2
    width = bars[0].get_width() / 0.9
    assert failed.get_position()[0] == pytest.approx(1 + 0.5 * width)
    assert [t.get_text() for t in ax.get_xticklabels()] == ["case 1", "case 2", "case 3"]
    assert ax.get_ylabel() == "max localization error (m)"
    labels = legend_labels(ax.get_legend())
    assert labels == ["LCGP", "A*", "RRT", "Potential field", "95% CI of the mean, N = 20 trials"]
    assert outside(fig, ax.get_legend(), ax)


def test_mle_bars_a_failed_row_with_a_value_is_still_no_bar(no_files):
    table = _mle_table()
    table.loc[(table["case"] == 1) & (table["planner"] == "lcgp"), "success"] = False
    fig = figures.mle_bars(table)
    (ax,) = fig.axes
    assert len(_bars(ax)) == 9 and len(by_gid(ax, "failed")) == 2


def test_mle_bars_reads_old_column_names_with_a_warning(no_files):
    old = _mle_table().rename(
        columns={"mle_ci95_low": "mle_ci_low", "mle_ci95_high": "mle_ci_high"}
    )
    with pytest.warns(FutureWarning, match="mle_ci_low -> mle_ci95_low"):
        fig = figures.mle_bars(old)
    assert len(_bars(fig.axes[0])) == 10


def test_mle_bars_all_failed_and_bad_input(tmp_path):
    df = pd.DataFrame(
        {
            "case": [1, 1],
            "planner": ["lcgp", "custom"],
            "mle_mean": np.nan,
            "mle_ci95_low": np.nan,
            "mle_ci95_high": np.nan,
        }
    )
    out = tmp_path / "none.png"
    assert isinstance(figures.mle_bars(df, path=out), Figure) and is_png(out)
    with pytest.raises(InputError, match="mle_ci95_high"):
        figures.mle_bars(df.drop(columns="mle_ci95_high"))
    with pytest.raises(InputError, match="twice"):
        figures.mle_bars(pd.concat([df, df]))


def test_lambda_min_plot_draws_one_line_per_planner_and_the_bound(no_files):
    profiles = {
        "lcgp": np.array([np.inf, 2.0, 1.0, 0.5, 0.3, 1.5]),
        "astar": np.array([np.inf, 2.0, 0.0, -1e-12, 0.01, 1.0]),
        "my-planner": [1.0, 1.0, 1.0],
    }
    fig = figures.lambda_min_plot(profiles, 0.25, title="tiny")
    (ax,) = fig.axes
    assert ax.get_yscale() == "symlog" and ax.get_title().startswith("tiny:")
    assert ax.get_ylabel() == "λmin(F) (1/m²)"
    assert ax.get_ylim()[0] == 0.0 and ax.get_ylim()[1] >= 2.0  # the largest value is shown
    for planner in profiles:
        (line,) = by_gid(ax, f"lambda-min-{planner}")
        assert len(line.get_xdata()) == len(profiles[planner])
    (bound,) = by_gid(ax, "lc-bound")
    assert set(bound.get_ydata()) == {0.25} and "0.25" in bound.get_label()
    (floor,) = by_gid(ax, "singular-floor")  # astar's singular steps sit on the floor line
    line = by_gid(ax, "lambda-min-astar")[0]
    assert line.get_ydata()[2] == line.get_ydata()[3] == floor.get_ydata()[0] == 0.0
    assert "LC bound" in " ".join(legend_labels(ax.get_legend()))
    assert outside(fig, ax.get_legend(), ax)

    # a singular run near 1e-20 does not stretch the axis: the ticks stay near the bound
    squashed = figures.lambda_min_plot(
        {"lcgp": [1.0, 0.5], "potential-field": [1e-20, 1e-20]}, 0.25
    )
    (ax,) = squashed.axes
    ticks = [t for t in ax.get_yticks() if t > 0]
    assert min(ticks) >= 1e-3

    # a single profile; no bound and no singular value: neither line
    only_inf = figures.lambda_min_plot(np.full(4, np.inf))
    (ax,) = only_inf.axes
    assert len(by_gid(ax, "lambda-min-plan")) == 1
    assert by_gid(ax, "lc-bound") == [] and by_gid(ax, "singular-floor") == []
    with pytest.raises(InputError, match="profiles"):
        figures.lambda_min_plot({})


def _timesteps_table(steps: int = 12) -> pd.DataFrame:
    t = np.arange(steps)
    mean = 0.3 + 0.02 * t
    frame = pd.DataFrame(
        {
            "t": t,
            "lambda_min": 1.0 + t,
            "crlb": 0.9 * mean,
            "lc_ok": t != 5,
            "mean_error": mean,
            "ci95": np.full(steps, 0.05),
            "rms_error": 1.2 * mean,
        }
    )
    frame.loc[7, ["mean_error", "ci95", "rms_error"]] = np.nan  # no localized trial at t = 7
    return frame


def test_error_plot_mean_band_crlb_and_violations(no_files):
    frame = _timesteps_table()
    fig = figures.error_plot(frame, trials=20, title="tiny")
    (ax,) = fig.axes
    (mean,) = by_gid(ax, "mean-error")
    np.testing.assert_allclose(mean.get_ydata(), frame["mean_error"])
    (crlb,) = by_gid(ax, "crlb")
    np.testing.assert_allclose(crlb.get_ydata(), frame["crlb"])
    # the RMS error is what the CRLB bounds: drawn, and labelled apart from the mean
    (rms,) = by_gid(ax, "rms-error")
    np.testing.assert_allclose(rms.get_ydata(), frame["rms_error"])
    assert len(by_gid(ax, "ci95")) == 1
    (shade,) = by_gid(ax, "lc-violated")  # one band over the single violating timestep
    x0, x1 = shade.get_window_extent().x0, shade.get_window_extent().x1
    assert ax.transData.inverted().transform([[x0, 0], [x1, 0]])[:, 0] == pytest.approx([4.5, 5.5])
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "LC violated" in labels and "CRLB (RMS bound)" in labels
    assert "RMS error (bounded by the CRLB)" in labels
    assert "mean error (not what the CRLB bounds)" in labels
    assert "95% CI of the mean error, N = 20 trials" in labels
    assert ax.get_ylabel() == "localization error (m)" and outside(fig, ax.get_legend(), ax)
    # without the lc_ok column nothing is shaded
    plain = figures.error_plot(frame.drop(columns="lc_ok"))
    assert by_gid(plain.axes[0], "lc-violated") == []
    with pytest.raises(InputError, match="crlb"):
        figures.error_plot(frame.drop(columns="crlb"))
    with pytest.raises(InputError, match="DataFrame"):
        figures.error_plot([1, 2, 3])  # type: ignore[arg-type]


def test_robot_error_plot_one_line_per_robot(no_files):
    rng = np.random.default_rng(0)
    rows = [
        {"trial": k, "t": t, "robot": name, "error": rng.uniform(0.1, 0.5)}
        for k in range(3)
        for t in range(6)
        for name in ("r0", "r1", "r2")
    ]
    errors = pd.DataFrame(rows)
    fig = figures.robot_error_plot(errors)
    (ax,) = fig.axes
    for name in ("r0", "r1", "r2"):
        (line,) = by_gid(ax, f"robot-{name}")
        expected = errors[errors["robot"] == name].groupby("t")["error"].mean()
        np.testing.assert_allclose(line.get_ydata(), expected.to_numpy())
    assert legend_labels(ax.get_legend()) == ["r0", "r1", "r2"]
    # with the scenario each robot has its colour of the plan's figures
    scn = small_scenario(
        robots=[
            {"name": "a0", "start": [1, 1], "goal": [1, 1], "anchor": True},
            {"name": "a1", "start": [1, 3], "goal": [1, 3], "anchor": True},
            {"name": "a2", "start": [3, 1], "goal": [3, 1], "anchor": True},
            {"name": "r0", "start": [2, 2], "goal": [6, 2]},
            {"name": "r1", "start": [2, 3], "goal": [6, 3]},
            {"name": "r2", "start": [2, 4], "goal": [6, 4]},
        ]
    )
    keyed = figures.robot_error_plot(errors, scenario=scn)
    snap = figures.snapshots(scn, np.repeat(scn.starts[:, None], 2, axis=1), timesteps=[0])
    dots = by_gid(snap.axes[0], "robots")[0].get_facecolor()
    for name, dot in zip(("r0", "r1", "r2"), dots, strict=True):
        (line,) = by_gid(keyed.axes[0], f"robot-{name}")
        assert to_rgba(line.get_color()) == tuple(dot)
    with pytest.raises(InputError, match="error"):
        figures.robot_error_plot(errors.drop(columns="error"))


def test_animate_returns_an_animation_and_writes_nothing_without_a_path(tmp_path, monkeypatch):
    scn = small_scenario()
    traj = synthetic_plan(scn)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    anim = figures.animate(scn, traj, fps=10, hold_s=0)
    assert isinstance(anim, FuncAnimation)
    assert os.listdir(work) == []
    # the animation is usable as returned, e.g. saved by the caller
    out = tmp_path / "own.gif"
    anim.save(out, writer=PillowWriter(fps=10))
    with Image.open(out) as im:
        assert im.n_frames == traj.shape[1]


def test_animate_gif_colours_the_violating_frame_red(tmp_path):
    scn = small_scenario()
    traj = synthetic_plan(scn)
    steps = traj.shape[1]
    out = tmp_path / "plan.gif"
    anim = figures.animate(scn, traj, fps=10, path=out)
    assert isinstance(anim, FuncAnimation)
    assert out.read_bytes()[:6] == b"GIF89a" and out.stat().st_size < 2_000_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.gif"]
    fig = anim._fig
    (ax,) = fig.axes
    with Image.open(out) as im:
        assert im.n_frames >= steps > 1
        assert min(im.size) >= 720  # readable: at least 720 px high
        counts = []
        for t in range(steps):
            im.seek(t)
            counts.append(red_pixels(crop_to(im, fig, ax)))  # the map, not the key
    assert counts[BAD_T] > 20
    assert max(c for t, c in enumerate(counts) if t != BAD_T) == 0
    # the last frame drawn: the time stamp, the key outside the map, the map in metres
    assert f"t = {steps - 1} ({(steps - 1) * scn.dt:g} s)" in ax.get_title()
    labels = legend_labels(ax.get_legend())
    assert labels[:3] == ["r0", "r1", "anchors a0, a1, a2"] and "range (LC violated)" in labels
    assert outside(fig, ax.get_legend(), ax)
    assert ax.get_xlabel() == "x (m)" and by_gid(ax, "scale-bar")

    # explicit flags override the FIM check
    flags = np.ones(steps, bool)
    flags[1] = False
    out2 = tmp_path / "flags.gif"
    anim2 = figures.animate(scn, traj, lc_ok=flags, hold_s=0, path=out2)
    with Image.open(out2) as im:
        assert im.n_frames == steps
        im.seek(1)
        assert red_pixels(crop_to(im, anim2._fig, anim2._fig.axes[0])) > 20
        im.seek(BAD_T)
        assert red_pixels(crop_to(im, anim2._fig, anim2._fig.axes[0])) == 0
    with pytest.raises(InputError, match="gif"):
        figures.animate(scn, traj, path=tmp_path / "plan.mp4")
    with pytest.raises(InputError, match="fps"):
        figures.animate(scn, traj, fps=0)


def _sweep() -> tuple[pd.DataFrame, dict]:
    bounds = np.array([0.05, 0.1, 0.25, 0.5, 1.0, 2.0])
    ok = bounds < 1.0
    sweep = pd.DataFrame(
        {
            "bound": bounds,
            "success": ok,
            "mle_mean": np.where(ok, 1 / (1 + bounds), np.nan),
            "ad_mean": np.where(ok, 40 + 4 * bounds, np.nan),
        }
    )
    sweep["mle_ci95_low"] = 0.9 * sweep["mle_mean"]
    sweep["mle_ci95_high"] = 1.1 * sweep["mle_mean"]
    sweep["trials"] = np.where(ok, 20, 0)
    refs = {
        "astar": {"mle_mean": 3.0, "ad_mean": 38.0},
        "rrt": {"mle_mean": float("nan"), "ad_mean": 52.0},
    }
    return sweep, refs


def test_tradeoff_marks_failed_bounds(no_files):
    sweep, refs = _sweep()
    fig = figures.tradeoff(sweep, refs)
    ax_mle, ax_ad = fig.axes
    assert ax_mle.get_xscale() == "log"
    for ax in (ax_mle, ax_ad):  # the two failed bounds are the word "failed", no point
        words = by_gid(ax, "failed")
        assert [w.get_text() for w in words] == ["failed", "failed"]
        assert [w.get_position()[0] for w in words] == [1.0, 2.0]
        (lcgp,) = by_gid(ax, "lcgp-sweep")
        assert list(lcgp.get_xdata()) == [0.05, 0.1, 0.25, 0.5]
        assert "planning failed" not in [ln.get_label() for ln in ax.get_lines()]
        assert [t.get_text() for t in ax.get_xticklabels()] == [
            "0.05",
            "0.1",
            "0.25",
            "0.5",
            "1",
            "2",
        ]
        assert ax.get_xlabel() == "E-optimality bound β (1/m²)"
    assert ax_mle.get_ylabel().endswith("(m)") and ax_ad.get_ylabel().endswith("(m)")
    labels = legend_labels(fig.legends[0])
    assert labels[0] == "LCGP" and "A* (no LC)" in labels and "RRT (no LC)" in labels
    assert labels[-1] == "95% CI of the mean, N = 20 trials"
    assert all(outside(fig, fig.legends[0], ax) for ax in fig.axes)
    linear = sweep.assign(bound=np.linspace(0.5, 1.0, len(sweep)))
    assert figures.tradeoff(linear).axes[0].get_xscale() == "linear"
    with_zero = sweep.assign(bound=np.linspace(0.0, 1.0, len(sweep)))  # 0 on a symlog axis
    (ax, _) = figures.tradeoff(with_zero).axes
    assert ax.get_xscale() == "symlog" and ax.get_xlim()[0] < 0.0 < 1.0 < ax.get_xlim()[1]
    with pytest.raises(InputError, match="ad_mean"):
        figures.tradeoff(sweep.drop(columns="ad_mean"), refs)


def test_tradeoff_with_a_path_writes_png(tmp_path):
    sweep, refs = _sweep()
    out = tmp_path / "trade.png"
    assert isinstance(figures.tradeoff(sweep, refs, path=out), Figure) and is_png(out)


def test_scenario_figure_2d_is_one_top_view(no_files):
    scn = small_scenario()
    fig = drawing.scenario_figure(scn)
    (ax,) = fig.axes
    assert ax.get_title() == "tiny"
    assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
    with pytest.raises(InputError, match="3-D"):
        drawing.draw_world(ax, scn, "xz")


def test_scenario_figure_3d_adds_a_side_view_with_heights(tmp_path):
    scn = scenario_3d()
    out = tmp_path / "tiny3d.png"
    fig = drawing.scenario_figure(scn, build_roadmap(scn), path=out)
    assert is_png(out)
    top, side = fig.axes
    assert top.get_ylabel() == "y (m)" and side.get_ylabel() == "z (m)"
    assert "side view" in side.get_title()
    # starts at their height: the non-anchor r0 starts at x = 3, z = 1 in the side view
    starts = next(c for c in side.collections if c.get_label() == "start")
    np.testing.assert_allclose(starts.get_offsets(), [[3.0, 1.0]])
    anchors = next(c for c in side.collections if c.get_label() == "anchor start")
    np.testing.assert_allclose(anchors.get_offsets()[:, 1], [0.5, 3.5, 2.0, 1.0])
    # obstacles are full-height bands over their x extent: the disc [4, 6], the triangle
    assert drawing.obstacle_x_extents(scn) == [(4.0, 6.0), (7.5, 8.5)]
    (x0, x1), (y0, y1) = side.get_xlim(), side.get_ylim()
    assert (x0, x1) == (-1.0, 11.0) and (y0, y1) == (-1.0, 5.0)
    patch_sets = [c for c in side.collections if c.__class__.__name__ == "PatchCollection"]
    (obstacles,) = patch_sets
    extents = sorted(
        (round(float(p.vertices[:, 0].min()), 6), round(float(p.vertices[:, 0].max()), 6))
        for p in obstacles.get_paths()
    )
    heights = {
        (round(float(p.vertices[:, 1].min()), 6), round(float(p.vertices[:, 1].max()), 6))
        for p in obstacles.get_paths()
    }
    assert extents == [(4.0, 6.0), (7.5, 8.5)] and heights == {(0.0, 4.0)}


def test_obstacle_bands_merge_where_they_overlap():
    scn = small_scenario(
        obstacles=[
            {"circle": {"center": [3, 8], "radius": 1.0}},
            {"circle": {"center": [4.5, 6], "radius": 1.0}},
            {"polygon": {"points": [[8, 1], [9, 1], [9, 2]]}},
        ]
    )
    assert drawing.obstacle_x_extents(scn) == [(2.0, 5.5), (8.0, 9.0)]


def test_real_astar_plan_violations_match_lambda_min(case_files, tmp_path):
    from lcgp_gtsam.model.scenario import load_scenario
    from lcgp_gtsam.planning import plan

    scn = load_scenario(case_files[2])
    res = plan(scn, "astar")
    ok = figures.lc_status(scn, res.trajectories)
    assert np.array_equal(ok, res.lambda_min >= scn.constraints.e_bound)
    assert (~ok).any()  # A* ignores the LC and loses it on case 2
    bad = int(np.flatnonzero(~ok)[0])
    fig = figures.snapshots(scn, res.trajectories, timesteps=[bad], path=tmp_path / "case2.png")
    (edges,) = by_gid(fig.axes[0], "range-edges")
    assert tuple(edges.get_edgecolor()[0][:3]) == to_rgba(figures.LC_VIOLATED_COLOR)[:3]
    assert is_png(tmp_path / "case2.png")
