"""Result figures: each writes a real PNG/GIF, handles missing data, and colours the LC state."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.planning.api import lambda_min_profile
from lcgp_gtsam.report import figures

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


def synthetic_plan(scn: Scenario, steps: int = 9) -> np.ndarray:
    """Everyone moves 0.5 m right per step; at BAD_T robot r1 is far out of range of all."""
    shift = np.zeros((1, steps, 2))
    shift[0, :, 0] = 0.5 * np.arange(steps)
    traj = scn.starts[:, None, :] + shift
    traj[4, BAD_T] = [9.5, 9.5]
    return traj


def red_pixels(frame: Image.Image) -> int:
    rgb = np.asarray(frame.convert("RGB"), dtype=int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return int(np.sum((r > 150) & (r - g > 60) & (r - b > 60)))


def is_png(path: Path) -> bool:
    return path.stat().st_size > 1000 and path.read_bytes()[:8] == PNG_MAGIC


def test_lc_status_and_edge_colors_flag_the_violating_timestep():
    scn = small_scenario()
    traj = synthetic_plan(scn)
    ok = figures.lc_status(scn, traj)
    assert ok.tolist() == [t != BAD_T for t in range(traj.shape[1])]
    # the same answer as the planners' own lambda_min profile against the bound
    lam = lambda_min_profile(scn, traj)
    assert np.array_equal(ok, lam >= 0.25)

    good = figures.edge_colors(scn, traj[:, 0])
    bad = figures.edge_colors(scn, traj[:, BAD_T])
    assert len(good) == len(figures.range_pairs(traj[:, 0], scn.sensing_radius)) > 0
    assert set(good) == {figures.LC_OK_COLOR}
    assert len(bad) == len(figures.range_pairs(traj[:, BAD_T], scn.sensing_radius)) > 0
    assert set(bad) == {figures.LC_VIOLATED_COLOR}
    assert set(figures.edge_colors(scn, traj[:, 0], lc_ok=False)) == {figures.LC_VIOLATED_COLOR}


def test_lc_status_edge_cases():
    scn = small_scenario()
    traj = synthetic_plan(scn)
    trivial = small_scenario(constraints={"e_optimality": 0.0})
    assert figures.lc_status(trivial, traj).all()
    coincident = traj.copy()
    coincident[3, 2] = coincident[0, 2]  # FIM undefined: counted as violated, others unchanged
    ok = figures.lc_status(scn, coincident)
    assert not ok[2] and not ok[BAD_T] and ok.sum() == traj.shape[1] - 2
    with pytest.raises(InputError, match="trajectories"):
        figures.lc_status(scn, traj[:3])


def test_snapshot_figure_writes_png(tmp_path):
    scn = small_scenario()
    traj = synthetic_plan(scn)
    assert figures.default_timesteps(9) == [0, 2, 4, 6, 8]
    assert figures.default_timesteps(3) == [0, 1, 2]
    out = figures.snapshot_figure(scn, traj, tmp_path / "sub" / "snap.png", title="tiny")
    assert out == tmp_path / "sub" / "snap.png" and is_png(out)
    out2 = figures.snapshot_figure(
        scn, traj, tmp_path / "snap2.png", timesteps=[0, BAD_T, 8], lc_ok=np.ones(9, bool)
    )
    assert is_png(out2)
    with pytest.raises(InputError, match="timesteps"):
        figures.snapshot_figure(scn, traj, tmp_path / "x.png", timesteps=[0, 9])
    with pytest.raises(InputError, match="lc_ok"):
        figures.snapshot_figure(scn, traj, tmp_path / "x.png", lc_ok=[True])


def _mle_table() -> pd.DataFrame:
    rows = []
    for case in (1, 2, 3):
        for planner, m in (("lcgp", 0.4), ("astar", 2.0), ("rrt", 9.0), ("potential-field", 1.1)):
            v = m * (1 + 0.1 * case)
            rows.append(
                {
                    "case": case,
                    "planner": planner,
                    "mle_mean": v,
                    "mle_ci_low": 0.8 * v,
                    "mle_ci_high": 1.2 * v,
                }
            )
    df = pd.DataFrame(rows)
    failed = (df["case"] == 2) & (df["planner"] == "rrt")
    df.loc[failed, ["mle_mean", "mle_ci_low", "mle_ci_high"]] = np.nan
    # no row at all for (3, potential-field), and a CI missing for (1, astar)
    df = df[~((df["case"] == 3) & (df["planner"] == "potential-field"))]
    df.loc[(df["case"] == 1) & (df["planner"] == "astar"), ["mle_ci_low", "mle_ci_high"]] = np.nan
    return df


@pytest.mark.parametrize("log", [None, False])
def test_mle_bar_chart_handles_failed_planners(tmp_path, log):
    out = figures.mle_bar_chart(_mle_table(), tmp_path / "mle.png", log=log)
    assert is_png(out)


def test_mle_bar_chart_all_failed_and_bad_input(tmp_path):
    df = pd.DataFrame(
        {
            "case": [1, 1],
            "planner": ["lcgp", "custom"],
            "mle_mean": np.nan,
            "mle_ci_low": np.nan,
            "mle_ci_high": np.nan,
        }
    )
    assert is_png(figures.mle_bar_chart(df, tmp_path / "none.png"))
    with pytest.raises(InputError, match="mle_ci_high"):
        figures.mle_bar_chart(df.drop(columns="mle_ci_high"), tmp_path / "x.png")
    with pytest.raises(InputError, match="twice"):
        figures.mle_bar_chart(pd.concat([df, df]), tmp_path / "x.png")


def test_lambda_min_figure_clips_singular_and_skips_inf(tmp_path):
    profiles = {
        "lcgp": np.array([np.inf, 2.0, 1.0, 0.5, 0.3, 1.5]),
        "astar": np.array([np.inf, 2.0, 0.0, -1e-12, 0.01, 1.0]),
        "my-planner": [1.0, 1.0, 1.0],
    }
    assert is_png(figures.lambda_min_figure("tiny", profiles, 0.25, tmp_path / "lam.png"))
    only_inf = {"lcgp": np.full(4, np.inf)}
    assert is_png(figures.lambda_min_figure("anchors", only_inf, None, tmp_path / "lam2.png"))


def test_animate_plan_gif_colours_the_violating_frame_red(tmp_path):
    scn = small_scenario()
    traj = synthetic_plan(scn)
    steps = traj.shape[1]
    out = figures.animate_plan(scn, traj, tmp_path / "plan.gif", fps=10)
    assert out.read_bytes()[:6] == b"GIF89a" and out.stat().st_size < 2_000_000
    with Image.open(out) as im:
        assert im.n_frames >= steps > 1
        counts = []
        for t in range(steps):
            im.seek(t)
            counts.append(red_pixels(im))
    assert counts[BAD_T] > 20
    assert max(c for t, c in enumerate(counts) if t != BAD_T) == 0

    # explicit flags override the FIM check
    flags = np.ones(steps, bool)
    flags[1] = False
    out2 = figures.animate_plan(scn, traj, tmp_path / "flags.gif", lc_ok=flags, hold_s=0)
    with Image.open(out2) as im:
        im.seek(1)
        assert red_pixels(im) > 20
        im.seek(BAD_T)
        assert red_pixels(im) == 0
    with pytest.raises(InputError, match="gif"):
        figures.animate_plan(scn, traj, tmp_path / "plan.mp4")


def test_tradeoff_figure_marks_failed_bounds(tmp_path):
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
    sweep["mle_ci_low"] = 0.9 * sweep["mle_mean"]
    sweep["mle_ci_high"] = 1.1 * sweep["mle_mean"]
    refs = {
        "astar": {"mle_mean": 3.0, "ad_mean": 38.0},
        "rrt": {"mle_mean": float("nan"), "ad_mean": 52.0},
    }
    assert is_png(figures.tradeoff_figure(sweep, refs, tmp_path / "trade.png"))
    linear = sweep.assign(bound=np.linspace(0.0, 1.0, len(bounds)))
    assert is_png(figures.tradeoff_figure(linear, {}, tmp_path / "trade2.png"))
    with pytest.raises(InputError, match="ad_mean"):
        figures.tradeoff_figure(sweep.drop(columns="ad_mean"), refs, tmp_path / "x.png")


def test_real_astar_plan_violations_match_lambda_min(case_files, tmp_path):
    from lcgp_gtsam.model.schema import load_scenario
    from lcgp_gtsam.planning import plan

    scn = load_scenario(case_files[2])
    res = plan(scn, "astar")
    ok = figures.lc_status(scn, res.trajectories)
    assert np.array_equal(ok, res.lambda_min >= scn.constraints.e_bound)
    assert (~ok).any()  # A* ignores the LC and loses it on case 2
    bad = int(np.flatnonzero(~ok)[0])
    assert set(figures.edge_colors(scn, res.trajectories[:, bad])) == {figures.LC_VIOLATED_COLOR}
    assert is_png(figures.snapshot_figure(scn, res.trajectories, tmp_path / "case2.png"))
