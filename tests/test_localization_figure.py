"""The localization figure: covariance ellipse geometry, the figure's artists, ``lcgp plot``."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from matplotlib.colors import to_rgba
from matplotlib.patches import Ellipse

from lcgp_gtsam.cli.main import main
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.model.scenario import load_scenario
from lcgp_gtsam.report.localization_figure import covariance_ellipse, localization_figure

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def rotated(theta_deg: float, a: float, b: float) -> np.ndarray:
    """R(theta) diag(a^2, b^2) R(theta)^T: semi-axes a (along theta) and b."""
    t = math.radians(theta_deg)
    r = np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])
    return r @ np.diag([a**2, b**2]) @ r.T


def boundary(ellipse: Ellipse) -> np.ndarray:
    """Points on an ellipse patch's outline in data coordinates (matplotlib's own geometry):
    the end points of its Bezier segments, which lie exactly on the ellipse."""
    path = ellipse.get_patch_transform().transform_path(ellipse.get_path())
    ends = [v[-2:] for v, code in path.iter_segments(simplify=False) if code != path.CLOSEPOLY]
    assert len(ends) >= 8
    return np.array(ends)


def mahalanobis(points: np.ndarray, centre: np.ndarray, cov: np.ndarray) -> np.ndarray:
    d = points - centre
    return np.sqrt(np.einsum("ki,ij,kj->k", d, np.linalg.inv(cov), d))


@pytest.mark.parametrize(
    ("theta", "a", "b", "angle"),
    [(30.0, 2.0, 0.5, 30.0), (120.0, 1.5, 0.2, -60.0), (90.0, 0.3, 0.1, 90.0), (0.0, 1.0, 1e-3, 0)],
)
def test_ellipse_axes_and_orientation_of_a_hand_made_covariance(theta, a, b, angle):
    width, height, got = covariance_ellipse(rotated(theta, a, b), n_sigma=2.0)
    assert width == pytest.approx(4 * a) and height == pytest.approx(4 * b)
    assert got == pytest.approx(angle)
    assert -90.0 < got <= 90.0
    cov = rotated(theta, a, b)
    patch = Ellipse((3.0, -1.0), width, height, angle=got)
    np.testing.assert_allclose(mahalanobis(boundary(patch), np.array([3.0, -1.0]), cov), 2.0)


def test_one_sigma_ellipse_of_uncorrelated_axes():
    width, height, angle = covariance_ellipse([[0.04, 0.0], [0.0, 0.01]], n_sigma=1.0)
    assert (width, height, angle) == pytest.approx((0.4, 0.2, 0.0))


@pytest.mark.parametrize(
    ("cov", "problem"),
    [
        ([[1.0, 2.0], [2.0, 1.0]], "not positive semi-definite"),
        ([[1.0, 0.1], [0.0, 1.0]], "not symmetric"),
        ([[1.0, np.nan], [np.nan, 1.0]], "finite 2x2"),
        ([[1.0, 0.0, 0.0]], "finite 2x2"),
    ],
)
def test_bad_covariances_are_input_errors(cov, problem):
    with pytest.raises(InputError, match=problem):
        covariance_ellipse(cov)


# -- the figure -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("case1")


def estimates_for(scenario, T: int = 9, seed: int = 3) -> pd.DataFrame:
    """Straight-line true paths from start to goal; estimates = truth + noise; covariances
    differ per robot and timestep; anchors exact without covariance."""
    rng = np.random.default_rng(seed)
    rows = []
    for k, r in enumerate(scenario.robots):
        start, goal = np.array(r.start), np.array(r.goal)
        for t in range(T):
            true = start + (goal - start) * t / (T - 1)
            row = {"robot": r.name, "t": t, "time": float(t), "true_x": true[0], "true_y": true[1]}
            if r.anchor:
                row |= {"x": true[0], "y": true[1], "status": "anchor"}
                row |= {"std_x": np.nan, "std_y": np.nan, "cov_xy": np.nan}
            else:
                cov = rotated(20.0 * k + 7 * t, 0.2 + 0.05 * t, 0.05 + 0.01 * k)
                est = true + rng.multivariate_normal([0, 0], cov)
                row |= {"x": est[0], "y": est[1], "status": "converged"}
                row |= {
                    "std_x": math.sqrt(cov[0, 0]),
                    "std_y": math.sqrt(cov[1, 1]),
                    "cov_xy": cov[0, 1],
                }
            rows.append(row)
    return pd.DataFrame(rows)


def test_figure_draws_one_ellipse_per_robot_and_step_with_the_rows_covariance(scenario):
    est = estimates_for(scenario)
    est.loc[(est["robot"] == "r4") & (est["t"] == 4), ["x", "y", "std_x", "std_y", "cov_xy"]] = (
        np.nan
    )
    steps = [0, 4, 8]
    fig = localization_figure(scenario, est, ellipse_steps=steps, n_sigma=3.0)
    ax = fig.axes[0]
    ellipses = [p for p in ax.patches if p.get_gid() == "covariance-ellipse"]
    movers = [r.name for r in scenario.robots if not r.anchor]
    assert len(ellipses) == len(movers) * len(steps) - 1  # r4 is not localized at t = 4
    by_centre = {tuple(np.round(e.center, 9)): e for e in ellipses}
    for robot in movers:
        for t in steps:
            row = est[(est["robot"] == robot) & (est["t"] == t)].iloc[0]
            if np.isnan(row["x"]):
                continue
            e = by_centre[(round(row["x"], 9), round(row["y"], 9))]
            cov = np.array([[row["std_x"] ** 2, row["cov_xy"]], [row["cov_xy"], row["std_y"] ** 2]])
            dist = mahalanobis(boundary(e), np.array([row["x"], row["y"]]), cov)
            np.testing.assert_allclose(dist, 3.0, rtol=1e-9)
    lines = {g: [ln for ln in ax.lines if ln.get_gid() == g] for g in ("estimate", "truth")}
    assert len(lines["estimate"]) == len(scenario.robots)
    assert len(lines["truth"]) == len(movers)  # true paths of the robots that are estimated
    r3 = lines["estimate"][scenario.robot_index("r3")]
    np.testing.assert_array_equal(r3.get_xdata(), est[est["robot"] == "r3"]["x"])
    assert "3-sigma" in ax.get_title() and "t = 0, 4, 8" in ax.get_title()
    # one colour per robot, named in a key outside the map; the anchors as one black square
    legend = ax.get_legend()
    key = dict(zip([t.get_text() for t in legend.get_texts()], legend.legend_handles, strict=True))
    anchors = [r.name for r in scenario.robots if r.anchor]
    assert set(movers) <= set(key)
    assert any(label.startswith("anchor") for label in key)
    for robot in movers:
        line = lines["estimate"][scenario.robot_index(robot)]
        assert to_rgba(line.get_color()) == to_rgba(key[robot].get_color())
    assert len({to_rgba(key[r].get_color()) for r in movers}) == len(movers)
    assert anchors and ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
    fig.canvas.draw()
    legend_box, map_box = ax.get_legend().get_window_extent(), ax.get_window_extent()
    assert legend_box.x0 >= map_box.x1 - 1
    # the error-over-time panel: each robot's distance from its true position
    err_ax = fig.axes[1]
    assert err_ax.get_ylabel() == "position error (m)" and err_ax.get_xlabel() == "timestep t"
    errs = [ln for ln in err_ax.lines if ln.get_gid() == "position-error"]
    assert len(errs) == len(movers)
    r3_rows = est[est["robot"] == "r3"]
    expected = np.hypot(r3_rows["x"] - r3_rows["true_x"], r3_rows["y"] - r3_rows["true_y"])
    np.testing.assert_allclose(errs[movers.index("r3")].get_ydata(), expected)


def test_figure_defaults_saves_only_with_a_path_and_rejects_bad_input(scenario, tmp_path):
    est = estimates_for(scenario)
    fig = localization_figure(scenario, est.drop(columns=["true_x", "true_y"]))
    assert not [ln for ln in fig.axes[0].lines if ln.get_gid() == "truth"]
    assert len(fig.axes) == 1  # no error panel without true positions
    assert "2-sigma" in fig.axes[0].get_title()
    truth = est[["robot", "t", "true_x", "true_y"]].rename(columns={"true_x": "x", "true_y": "y"})
    out = tmp_path / "loc.png"
    localization_figure(scenario, est.drop(columns=["true_x", "true_y"]), truth=truth, path=out)
    assert out.read_bytes()[:8] == PNG_MAGIC
    assert sorted(p.name for p in tmp_path.iterdir()) == ["loc.png"]
    with pytest.raises(InputError, match="robot 'ghost' is not in scenario"):
        localization_figure(scenario, est.assign(robot=est["robot"].replace("r5", "ghost")))
    with pytest.raises(InputError, match="ellipse_steps: 9 is outside"):
        localization_figure(scenario, est, ellipse_steps=[9])
    with pytest.raises(InputError, match="missing column"):
        localization_figure(scenario, est.drop(columns=["y"]))
    no_cov = localization_figure(scenario, est.drop(columns=["std_x", "std_y", "cov_xy"]))
    assert not [p for p in no_cov.axes[0].patches if p.get_gid() == "covariance-ellipse"]


def test_lcgp_plot_of_a_localize_result_folder(scenario, tmp_path, capsys):
    d = tmp_path / "localized"
    d.mkdir()
    estimates_for(scenario).to_csv(d / "estimates.csv", index=False)
    code = main(["plot", str(d)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith("error: ") and "--scenario" in err and "\n" not in err
    (d / "summary.json").write_text(json.dumps({"scenario": "case1"}))
    assert main(["plot", str(d)]) == 0
    out = d / "figures" / "localization.png"
    assert capsys.readouterr().out.strip() == f"wrote {out}"
    assert out.read_bytes()[:8] == PNG_MAGIC
    svg = tmp_path / "figs"
    assert main(["plot", str(d), "--scenario", "case1", "-o", str(svg), "--format", "svg"]) == 0
    assert b"<svg" in (svg / "localization.svg").read_bytes()[:2000]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figs", "localized"]
    (d / "estimates.csv").write_text("robot,t,x\nr0,0,1\n")
    code = main(["plot", str(d)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "estimates.csv: missing column(s) y" in err and "\n" not in err
