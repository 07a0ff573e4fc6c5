"""Estimates that refuse the impossible: ranges contradicting known anchor positions, kernel
constants and odometry sigmas that make the solve degenerate, and errors far below the CRLB."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pandas as pd
import pytest
import scipy.stats
from test_evaluation import make_scenario, straight_trajectories
from test_range_log import SCENARIO, T

from lcgp_gtsam.cli.main import main
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.anchor_ranges import contradicting_anchor_ranges
from lcgp_gtsam.estimation.log_localization import localize_log
from lcgp_gtsam.io.plan_dir import write_trajectories
from lcgp_gtsam.model.noise import RangeModel
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.montecarlo import evaluate
from lcgp_gtsam.montecarlo.metrics import below_crlb
from lcgp_gtsam.montecarlo.range_log_simulation import simulate_range_log


@pytest.fixture(scope="module")
def log():
    scn = Scenario.from_dict(SCENARIO)
    s = np.linspace(0.0, 1.0, T)[:, None, None]
    traj = scn.starts[None] * (1 - s) + scn.goals[None] * s
    ranges, anchors, truth = simulate_range_log(scn, traj, seed=1)
    return scn, ranges, anchors, truth


def _one_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


def test_contradicting_anchor_range_is_dropped_and_counted(log):
    """A 1e12 m range between two anchors 18 m apart is not used: the estimates are exactly
    those of the log without that row, and the summary and a warning count it."""
    scn, ranges, anchors, truth = log
    model = RangeModel(sigma=0.25, robust="huber")
    row = (ranges.t == 3) & (ranges.robot_a == "a0") & (ranges.robot_b == "a1")
    assert row.sum() == 1
    bad = ranges.copy()
    bad.loc[row, "range"] = 1e12
    with pytest.warns(UserWarning, match=r"1 range\(s\) between anchors .* t=3, a0-a1"):
        got = localize_log(scn, bad, anchors, range_model=model, truth=truth)
    assert got.summary["ranges_rejected_anchor_contradiction"] == 1
    clean = localize_log(scn, ranges[~row], anchors, range_model=model, truth=truth)
    assert clean.summary["ranges_rejected_anchor_contradiction"] == 0
    pd.testing.assert_frame_equal(got.estimates, clean.estimates)
    # an honest anchor-anchor range (the simulated one) is kept
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        kept = localize_log(scn, ranges, anchors, range_model=model, truth=truth)
    assert kept.summary["ranges_rejected_anchor_contradiction"] == 0


def test_contradiction_threshold_is_ten_sigmas_of_the_known_distance():
    anchors = np.array([True, True, False])
    apos = np.array([[0.0, 0.0], [3.0, 4.0]])  # 5 m apart
    pairs = np.array([[0, 1], [0, 1], [0, 1], [0, 2], [1, 0]])
    z = np.array([5.0 + 2.4, 5.0 - 2.6, np.inf, 1e12, 5.0 + 0.4])
    sig = np.array([np.nan, np.nan, np.nan, np.nan, 0.03])  # the last: the log's own sigma
    got = contradicting_anchor_ranges(anchors, apos, pairs, z, sig, RangeModel(sigma=0.25))
    # 2.4 m < 10 x 0.25 m is kept, 2.6 m is not; a robot-anchor range is never judged here;
    # 0.4 m against a logged sigma of 0.03 m is 13 sigmas
    assert got.tolist() == [False, True, True, False, True]
    # an estimated bias (prior 0.5 m) may explain 5 prior sigmas at each end: 2.5 + 5 m
    biased = RangeModel(sigma=0.25, estimate_bias="per_anchor", bias_prior_sigma=0.5)
    far = np.array([5.0 + 7.4, 5.0 + 7.6])
    got = contradicting_anchor_ranges(anchors, apos, pairs[:2], far, sig[:2], biased)
    assert got.tolist() == [False, True]


def test_cli_counts_the_rejected_anchor_ranges(tmp_path, log, capsys):
    scn, ranges, anchors, _ = log
    bad = ranges.copy()
    bad.loc[(ranges.robot_a == "a0") & (ranges.robot_b == "a1") & (ranges.t < 4), "range"] = 1e12
    (tmp_path / "s.yaml").write_text(scn.to_yaml())
    bad.to_csv(tmp_path / "ranges.csv", index=False)
    anchors.to_csv(tmp_path / "anchors.csv", index=False)
    out = tmp_path / "loc"
    argv = [
        "localize", "--scenario", str(tmp_path / "s.yaml"), "--ranges",
        str(tmp_path / "ranges.csv"), "--anchors", str(tmp_path / "anchors.csv"),
        "--out", str(out),
    ]  # fmt: skip
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "lcgp: warning: 4 range(s) between anchors" in captured.err
    assert "4 range(s) between anchors not used" in captured.out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ranges_rejected_anchor_contradiction"] == 4


@pytest.mark.parametrize(
    ("k", "text"),
    [("1e-300", "at least 0.1 sigma"), ("0.05", "at least 0.1 sigma"), ("1e7", "at most 1e+06")],
)
def test_kernel_constant_outside_the_sane_range_is_one_line(tmp_path, log, capsys, k, text):
    scn, ranges, _, _ = log
    (tmp_path / "s.yaml").write_text(scn.to_yaml())
    ranges.to_csv(tmp_path / "ranges.csv", index=False)
    argv = [
        "localize", "--scenario", str(tmp_path / "s.yaml"), "--ranges",
        str(tmp_path / "ranges.csv"), "--out", str(tmp_path / "loc"),
        "--robust", "tukey", "--robust-k", k,
    ]  # fmt: skip
    assert main(argv) == 2
    line = _one_error(capsys.readouterr().err)
    assert line.startswith("error: --robust-k: ") and text in line, line
    assert not (tmp_path / "loc").exists()
    # the same constant in a scenario's estimator block
    with pytest.raises(InputError) as info:
        RangeModel(robust="tukey", robust_k=float(k))
    assert info.value.field == "estimator.robust_k"
    # the limits themselves are accepted
    assert RangeModel(robust="tukey", robust_k=0.1).kernel_k == 0.1
    assert RangeModel(robust="huber", robust_k=1e6).kernel_k == 1e6


def _plan(tmp_path):
    scn = make_scenario()
    traj = straight_trajectories(scn, 5)
    d = tmp_path / "plan"
    d.mkdir()
    (d / "scenario.yaml").write_text(scn.to_yaml())
    write_trajectories(d / "trajectories.csv", scn.robot_names, traj)
    return scn, traj, d


def test_degenerate_odometry_sigma_is_refused(tmp_path, capsys):
    """An odometry sigma 1e-12 m beside 0.25 m ranges is refused (it made LM stop at its
    start, the truth, and report a zero error); 1e-4 x the range sigma is the floor."""
    scn, traj, d = _plan(tmp_path)
    for estimator in ("smoothing", "isam2"):
        argv = ["evaluate", str(d), "--trials", "1", "-q", "--estimator", estimator]
        assert main([*argv, "--odometry-sigma", "1e-12"]) == 2
        line = _one_error(capsys.readouterr().err)
        assert line.startswith("error: --odometry-sigma: 1e-12 m is below"), line
    with pytest.raises(InputError, match=r"use at least 2\.5e-05 m"):
        evaluate(scn, traj, trials=1, estimator="smoothing", odometry_sigma=2.4e-5)
    ok = evaluate(scn, traj, trials=1, estimator="smoothing", odometry_sigma=2.5e-5)
    assert ok.summary["odometry_sigma"] == 2.5e-5


def test_errors_far_below_the_crlb_are_flagged(tmp_path, capsys):
    """A Tukey kernel of 0.3 sigma started at the truth rejects nearly every range, so the
    solve stays at the truth: an RMS error a third of the CRLB is flagged, loudly; the honest
    least-squares evaluation of the same plan is not."""
    scn, traj, d = _plan(tmp_path)
    tiny_k = RangeModel(sigma=0.25, robust="tukey", robust_k=0.3)
    with pytest.warns(UserWarning, match="far below what any estimator reaches"):
        stuck = evaluate(scn, traj, trials=4, seed=7, range_model=tiny_k).summary
    assert stuck["below_crlb"] and stuck["rms_over_crlb"] < 0.5
    assert stuck["rms_over_crlb"] == pytest.approx(stuck["rms_error"] / stuck["crlb_rms"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        honest = evaluate(scn, traj, trials=4, seed=7).summary
    assert not honest["below_crlb"] and 0.7 < honest["rms_over_crlb"] < 1.4
    assert honest["crlb_kind"] == "snapshot"
    # the CLI prints the flag beside the ratio
    data = scn.to_dict()
    data["estimator"] = {"robust": "tukey", "robust_k": 0.3}
    (d / "scenario.yaml").write_text(Scenario.from_dict(data).to_yaml())
    assert (
        main(["evaluate", str(d), "--trials", "4", "--seed", "7", "--out", str(tmp_path / "e")])
        == 0
    )
    captured = capsys.readouterr()
    assert "FAR BELOW THE BOUND" in captured.out and "lcgp: warning: RMS error" in captured.err


def test_below_crlb_is_a_chi_square_tail():
    """The flag needs both a ratio under 0.5 and a chi-square probability under 1e-6."""
    # one 2-D estimate: a ratio of 0.4 has probability P(chi2_2 < 2 x 0.16) = 0.15, not flagged
    assert scipy.stats.chi2.cdf(2 * 0.4**2, 2) > 1e-6
    assert not below_crlb(0.4, 1.0, 1, 2)
    # 1000 of them: 0.4 is far in the tail, 0.9 is not (ratio too large), 0.49 is
    assert below_crlb(0.4, 1.0, 1000, 2) and below_crlb(0.49, 1.0, 1000, 2)
    assert not below_crlb(0.9, 1.0, 1000, 2) and not below_crlb(0.51, 1.0, 10**6, 2)
    # the probability rule decides for small counts
    n = 3
    edge = np.sqrt(scipy.stats.chi2.ppf(1e-6, 2 * n) / (2 * n))
    assert below_crlb(0.99 * edge, 1.0, n, 2) and not below_crlb(1.01 * edge, 1.0, n, 2)
    assert not below_crlb(float("nan"), 1.0, 10, 2) and not below_crlb(0.1, 0.0, 10, 2)


@pytest.mark.parametrize("estimator", ["smoothing", "isam2"])
def test_a_guess_that_puts_two_robots_together_is_no_refusal(estimator):
    """The coincidence check applies to the data, not to the initial guess: a moving anchor
    that ends where a non-anchor starts (its guess at every timestep without odometry) was
    refused with "robots 0 and 4 coincide at timestep 19"."""
    spec = json.loads(json.dumps(SCENARIO))
    spec["robots"][0]["goal"] = spec["robots"][4]["start"]  # a0 moves to r0's start
    scn = Scenario.from_dict(spec)
    s = np.linspace(0.0, 1.0, T)[:, None, None]
    traj = scn.starts[None] * (1 - s) + scn.goals[None] * s
    ranges, anchors, truth = simulate_range_log(scn, traj, seed=3)
    res = localize_log(scn, ranges, anchors, estimator=estimator, truth=truth)
    frame = res.estimates
    robots = frame[frame["status"] != "anchor"]
    assert len(robots) == T * 3 and robots["x"].notna().all()
    # every estimate within 5 of its own sigmas of the truth (noise 0.25 m, 4 anchors)
    assert (robots["nees"] < 25.0).all()


def test_a_scenario_with_a_tiny_kernel_constant_is_one_line(tmp_path, capsys):
    """``estimator: {robust: tukey, robust_k: 0.01}`` in a plan's scenario evaluated to "ALE
    0.0000 m" (the solve never left the truth start); it is refused with one line."""
    _, _, d = _plan(tmp_path)
    text = (d / "scenario.yaml").read_text()
    (d / "scenario.yaml").write_text(text + "estimator:\n  robust: tukey\n  robust_k: 0.01\n")
    assert main(["evaluate", str(d), "--trials", "1", "-q", "--out", str(tmp_path / "ev")]) == 2
    line = _one_error(capsys.readouterr().err)
    assert "estimator.robust_k" in line and "at least 0.1 sigma" in line, line
    assert not (tmp_path / "ev").exists()
