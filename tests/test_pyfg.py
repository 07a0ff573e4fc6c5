"""PyFactorGraph .pyfg files: reading, writing, localizing, exporting, hostile input."""

from __future__ import annotations

import json
import math
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from lcgp_gtsam.cli.main import main
from lcgp_gtsam.datasets.pyfg_localization import aligned_rmse, localize_pyfg, range_inliers
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.pose_range_smoother import (
    PoseRangeSettings,
    ranges_have_outliers,
    smooth_pose_ranges,
    vertices_are_dead_reckoning,
)
from lcgp_gtsam.io.localization_dir import read_localization
from lcgp_gtsam.io.plan_dir import write_trajectories
from lcgp_gtsam.io.pyfg import parse_pyfg, pyfg_text, read_pyfg, write_pyfg
from lcgp_gtsam.io.pyfg_export import range_log_folder_pose_log
from lcgp_gtsam.io.tum import read_localization_positions
from lcgp_gtsam.model.pose_range_log import covariance_matrices
from lcgp_gtsam.model.scenario import load_scenario

SE2 = """\
VERTEX_SE2 0.5 A0 0.0 0.0 0.0
VERTEX_SE2 1.5 A1 1.0 0.0 0.5
VERTEX_SE2 2.5 A2 1.9 0.4 1.0
VERTEX_SE2 0.5 B0 5.0 5.0 -1.0
VERTEX_SE2 1.5 B1 5.2 4.1 -1.2
VERTEX_XY L0 10.0 0.0
VERTEX_XY L1 0.0 10.0
VERTEX_SE2:PRIOR 0.5 A0 0.0 0.0 0.0 0.01 0.0 0.0 0.01 0.0 0.001
VERTEX_XY:PRIOR 0.0 L1 0.0 10.0 0.04 0.01 0.09
EDGE_SE2 1.0 A0 A1 1.0 0.0 0.5 0.0004 0.0 0.0 0.0009 0.0 0.000004
EDGE_SE2 2.0 A1 A2 0.95 0.2 0.5 0.0004 0.0001 0.0 0.0004 0.0 0.000004
EDGE_SE2 1.0 B0 B1 0.9 0.2 -0.2 0.0004 0.0 0.0 0.0004 0.0 0.000004
EDGE_SE2 3.0 A2 A0 -1.5 1.2 -1.0 0.01 0.0 0.0 0.01 0.0 0.001
EDGE_SE2_XY 1.5 A1 L0 8.5 -4.0 0.25 0.0 0.25
EDGE_RANGE 0.5 A0 L0 10.0 0.25
EDGE_RANGE 1.5 A1 B1 6.1 0.0025
EDGE_RANGE 2.5 L1 A2 9.8 0.25
"""

SE3 = """\
VERTEX_SE3:QUAT 0.0 A0 0.0 0.0 0.0 0.0 0.0 0.0 1.0
VERTEX_SE3:QUAT 1.0 A1 1.0 0.1 -0.2 0.0 0.0 0.2588190 0.9659258
VERTEX_XYZ L0 2.5 0.5 1.0
VERTEX_SE3:QUAT:PRIOR 0.0 A0 0.0 0.0 0.0 0.0 0.0 0.0 1.0 0.01 0.0 0.0 0.0 0.0 0.0 0.01 0.0 0.0 0.0 0.0 0.01 0.0 0.0 0.0 0.04 0.0 0.0 0.04 0.0 0.04
VERTEX_XYZ:PRIOR 0.0 L0 2.5 0.5 1.0 0.01 0.0 0.0 0.01 0.0 0.01
EDGE_SE3:QUAT 0.5 A0 A1 1.0 0.1 -0.2 0.0 0.0 0.2588190 0.9659258 0.01 0.0 0.0 0.0 0.0 0.0 0.02 0.0 0.0 0.0 0.0 0.03 0.0 0.0 0.0 0.04 0.0 0.0 0.05 0.0 0.06
EDGE_SE3_XYZ 1.0 A1 L0 1.4 0.5 1.2 0.1 0.0 0.0 0.1 0.0 0.1
EDGE_RANGE 1.0 A1 L0 1.92 0.01
"""  # noqa: E501


def _records(text: str) -> list[tuple[str, ...]]:
    """Each record as its type, names and numbers rounded to 12 significant digits."""
    out = []
    for line in text.splitlines():
        parts = line.split()
        fields: list[str] = []
        for p in parts:
            try:
                fields.append(f"{float(p):.12g}")
            except ValueError:
                fields.append(p)
        out.append(tuple(fields))
    return sorted(out)


def _goats(name: str) -> Path:
    return Path(str(resources.files("gtsam") / "Data" / name))


@pytest.mark.parametrize("text", [SE2, SE3], ids=["se2", "se3"])
def test_round_trip_keeps_every_record(text):
    log = parse_pyfg(text)
    written = pyfg_text(log)
    assert _records(written) == _records(text)
    again = parse_pyfg(written)
    for name in log.counts():
        pd.testing.assert_frame_equal(getattr(again, name), getattr(log, name), rtol=1e-12)


def test_fields_mean_what_pyfactorgraph_says():
    log = parse_pyfg(SE2)
    assert log.dimension == 2 and log.robots == ["A", "B"] and log.beacon_names == ["L0", "L1"]
    assert log.counts() == {
        "poses": 5, "beacons": 2, "odometry": 4, "ranges": 3, "pose_priors": 1,
        "beacon_priors": 1, "relative_positions": 1,
    }  # fmt: skip
    r = log.ranges
    # the last field of EDGE_RANGE is a variance: sigma is its square root
    np.testing.assert_allclose(r["sigma"], [0.5, 0.05, 0.5])
    assert r[["t", "robot_a", "robot_b", "t_b"]].values.tolist() == [
        [0, "A", "L0", -1], [1, "A", "B", 1], [-1, "L1", "A", 2],
    ]  # fmt: skip
    cov = covariance_matrices(log.odometry, 2)[1]  # upper triangle, row by row
    np.testing.assert_allclose(cov, [[4e-4, 1e-4, 0], [1e-4, 4e-4, 0], [0, 0, 4e-6]])
    prior = covariance_matrices(log.beacon_priors, 2, pose=False)[0]
    np.testing.assert_allclose(prior, [[0.04, 0.01], [0.01, 0.09]])
    log3 = parse_pyfg(SE3)
    assert log3.dimension == 3
    np.testing.assert_allclose(
        np.diag(covariance_matrices(log3.odometry, 3)[0]), [0.01, 0.02, 0.03, 0.04, 0.05, 0.06]
    )


@pytest.mark.parametrize("name", ["goats_15.pyfg", "goats_16.pyfg"])
def test_goats_round_trip(tmp_path, name):
    path = _goats(name)
    text = path.read_text()
    log = read_pyfg(path)
    kinds = [line.split()[0] for line in text.splitlines() if line.strip()]
    assert log.counts()["poses"] == kinds.count("VERTEX_SE2")
    assert log.counts()["ranges"] == kinds.count("EDGE_RANGE")
    assert log.counts()["odometry"] == kinds.count("EDGE_SE2")
    assert log.counts()["beacons"] == kinds.count("VERTEX_XY")
    out = write_pyfg(log, tmp_path / "back.pyfg")
    assert _records(out.read_text()) == _records(text)
    # the vertices of these files are the odometry's dead reckoning: no ground truth
    assert vertices_are_dead_reckoning(log)


def _exact_problem(origin_known: bool) -> str:
    """A robot driving a curve past three beacons; exact odometry and ranges. With
    ``origin_known`` False the vertices are the dead reckoning from the origin instead."""
    import gtsam

    rng = np.random.default_rng(3)
    beacons = np.array([[20.0, 0.0], [0.0, 25.0], [-15.0, -10.0]])
    true = [gtsam.Pose2(3.0, -2.0, 0.7)]
    steps = []
    for _ in range(30):
        step = gtsam.Pose2(1.0, 0.0, float(rng.uniform(-0.2, 0.2)))
        steps.append(step)
        true.append(true[-1].compose(step))
    vertices = true if origin_known else [gtsam.Pose2()]
    if not origin_known:
        for step in steps:
            vertices.append(vertices[-1].compose(step))
    lines = [
        f"VERTEX_SE2 {t}.0 A{t} {p.x()!r} {p.y()!r} {p.theta()!r}" for t, p in enumerate(vertices)
    ]
    lines += [f"VERTEX_XY L{k} {b[0]} {b[1]}" for k, b in enumerate(beacons)]
    for t, s in enumerate(steps):
        lines.append(
            f"EDGE_SE2 {t}.0 A{t} A{t + 1} {s.x()!r} {s.y()!r} {s.theta()!r} "
            "0.0004 0.0 0.0 0.0004 0.0 0.0001"
        )
    for t, p in enumerate(true):
        for k, b in enumerate(beacons):
            z = float(np.hypot(p.x() - b[0], p.y() - b[1]))
            lines.append(f"EDGE_RANGE {t}.0 A{t} L{k} {z!r} 0.01")
    truth = np.array([[p.x(), p.y()] for p in true])
    return "\n".join(lines) + "\n", truth  # type: ignore[return-value]


@pytest.mark.parametrize("method", ["batch", "isam2"])
def test_exact_data_give_the_truth(method):
    text, truth = _exact_problem(origin_known=True)
    log = parse_pyfg(text)
    # exact odometry makes the vertices equal their dead reckoning: say the start is known
    est = smooth_pose_ranges(log, PoseRangeSettings(method=method, start="file"))
    assert est.starts == {"A": "file"}
    np.testing.assert_allclose(est.positions, truth, atol=1e-4)
    np.testing.assert_allclose(est.range_residuals, 0.0, atol=1e-4)
    assert np.isfinite(est.covariances).all()


def test_unknown_start_is_found_from_the_ranges():
    text, truth = _exact_problem(origin_known=False)
    log = parse_pyfg(text)
    assert vertices_are_dead_reckoning(log)
    est = smooth_pose_ranges(log)
    assert est.starts == {"A": "ranges"}
    np.testing.assert_allclose(est.positions, truth, atol=1e-3)
    # the plain LM from the dead reckoning at the wrong origin: only as good as where it starts
    assert np.max(np.abs(est.dead_reckoning - truth)) > 1.0


def _noisy_ranges(text: str, seed: int, outlier: float = 0.0) -> str:
    """``text`` with N(0, 0.1^2) added to every range (the file's sigma) and ``outlier`` m
    more on the fifth."""
    rng = np.random.default_rng(seed)
    lines, k = [], 0
    for line in text.splitlines():
        parts = line.split()
        if parts[0] == "EDGE_RANGE":
            parts[4] = repr(float(parts[4]) + rng.normal(0.0, 0.1) + (outlier if k == 4 else 0.0))
            k += 1
        lines.append(" ".join(parts))
    return "\n".join(lines) + "\n"


def test_outlier_test_is_the_bonferroni_bound_of_gaussian_residuals():
    from statistics import NormalDist

    sig = np.full(1000, 0.5)
    # 999 finite residuals (the NaN is not counted): the bound is about 4.06 sigmas
    bound = NormalDist().inv_cdf(1 - 0.05 / (2 * 999))
    inliers = np.r_[np.full(999, 0.5 * 4.0), np.nan]
    assert ranges_have_outliers(inliers, sig) == (False, pytest.approx(bound))
    one = inliers.copy()
    one[3] = -0.5 * 4.1
    assert ranges_have_outliers(one, sig)[0]
    assert ranges_have_outliers(np.array([np.nan]), np.array([1.0])) == (False, math.inf)


def test_without_outliers_the_estimate_is_the_least_squares_one():
    text, truth = _exact_problem(origin_known=True)
    log = parse_pyfg(_noisy_ranges(text, 8))
    plain = smooth_pose_ranges(log, PoseRangeSettings(start="file", robust="none"))
    ours = smooth_pose_ranges(log, PoseRangeSettings(start="file"))
    # Gaussian ranges at the file's sigma: least squares is the maximum-likelihood estimate
    np.testing.assert_allclose(ours.positions, plain.positions, atol=1e-9)
    np.testing.assert_allclose(ours.covariances, plain.covariances, atol=1e-12)
    assert any("least-squares estimate" in note for note in ours.notes)
    # the kernel alone moves the estimate off it
    kernel = smooth_pose_ranges(log, PoseRangeSettings(start="file", outlier_test=False))
    assert np.max(np.abs(kernel.positions - plain.positions)) > 1e-6
    # one range 3 m (30 sigma) long: the test finds it and the robust estimate is kept
    bad = parse_pyfg(_noisy_ranges(text, 8, outlier=3.0))
    plain = smooth_pose_ranges(bad, PoseRangeSettings(start="file", robust="none"))
    ours = smooth_pose_ranges(bad, PoseRangeSettings(start="file"))
    assert not any("least-squares estimate" in note for note in ours.notes)

    def rmse(p: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.sum((p - truth) ** 2, axis=1))))

    assert rmse(ours.positions) < rmse(plain.positions)


def test_aligned_rmse_removes_a_rigid_motion():
    rng = np.random.default_rng(0)
    truth = rng.normal(size=(20, 2))
    c, s = math.cos(0.3), math.sin(0.3)
    moved = truth @ np.array([[c, -s], [s, c]]).T + [4.0, -1.0]
    assert aligned_rmse(moved, truth) < 1e-9
    assert np.sqrt(np.mean(np.sum((moved - truth) ** 2, axis=1))) > 1.0


def test_range_inliers_are_the_residuals_within_three_sigmas():
    res = np.array([0.1, -0.2, 5.0, -0.31, np.nan])
    sig = np.array([0.1, 0.1, 1.0, 0.1, 1.0])
    got = range_inliers(res, sig)
    assert got["range_outliers"] == 2  # 5.0 > 3 * 1.0 and 0.31 > 3 * 0.1; NaN is neither
    assert got["range_residual_inlier_rms_m"] == pytest.approx(math.sqrt((0.01 + 0.04) / 2))
    assert got["range_outlier_sigmas"] == 3.0


def test_goats15_through_the_python_api(tmp_path):
    _, summary, est = localize_pyfg(_goats("goats_15.pyfg"), tmp_path / "g15")
    written = json.loads((tmp_path / "g15" / "summary.json").read_text())
    assert written["kind"] == "lcgp-localize" and written["source"] == "dataset"
    assert summary["starts"] == {"A": "ranges"}
    assert "rmse_m" not in summary  # no ground truth in the file
    assert summary["status"] == {"converged": 473}
    # half the ranges are explained to within 3 sigma (0.75 m), with the file's own odometry
    assert summary["range_residual_median_abs_m"] < 3 * 0.75
    res = est.range_residuals
    assert summary["range_residual_rms_m"] == pytest.approx(float(np.sqrt(np.mean(res**2))))
    inlier = np.abs(res) <= 3 * 0.75
    assert summary["range_outliers"] == int((~inlier).sum())
    assert summary["range_residual_inlier_rms_m"] == pytest.approx(
        float(np.sqrt(np.mean(res[inlier] ** 2)))
    )
    # the dead reckoning from the file's origin is hundreds of metres from the ranges
    log = read_pyfg(_goats("goats_15.pyfg"))
    from lcgp_gtsam.estimation.pose_range_smoother import range_residuals

    assert np.median(np.abs(range_residuals(log, est.dead_reckoning))) > 100
    positions = read_localization_positions(tmp_path / "g15")
    assert positions.robots == ["A"] and len(positions.frame) == 473
    folder = read_localization(tmp_path / "g15")
    assert folder.scenario.robot_names == ["L0", "L1", "L2", "A"]
    np.testing.assert_allclose(folder.estimates[["x", "y"]].to_numpy(), est.positions)


def test_cli_localize_dataset_goats16(tmp_path, capsys):
    out = tmp_path / "g16"
    assert main(["localize", "--dataset", "goats16", "--out", str(out), "-q"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["dataset"] == "goats16" and summary["records"]["ranges"] == 572
    est = pd.read_csv(out / "estimates.csv")
    assert len(est) == 201 and np.isfinite(est[["x", "y", "std_x"]].to_numpy()).all()


_V = "VERTEX_SE2 0 A0 0 0 0\n"
_L = "VERTEX_XY L0 1 1\n"
HOSTILE = [
    (_V + "VERTEX_FOO 1 2\n", "line 2: record: unknown record 'VERTEX_FOO'"),
    ("VERTEX_SE2 0 A0 0 zero 0\n", "line 1: y: not a number: 'zero'"),
    ("VERTEX_SE2 0 A0 0 0\n", "line 1: VERTEX_SE2: expected 6 fields, got 5"),
    (_V + _L + "EDGE_RANGE 0 A0 L0 nan 1\n", "line 3: range: must be finite"),
    (_V + _L + "EDGE_RANGE 0 A0 L0 2 0\n", "line 3: variance: must be positive"),
    (_V + "EDGE_SE2 0 A0 A1 1 0 0 1 0 0 1 0 1\n", "line 2: to: names 'A1', which has no vertex"),
    (
        _V + "VERTEX_SE2 1 A1 1 0 0\nEDGE_SE2 0 A0 A1 1 0 0 1 2 0 1 0 1\n",
        "line 3: covariance: is not positive definite",
    ),
    (_V + "VERTEX_XYZ L0 1 1 1\n", "line 2: record: VERTEX_XYZ is a 3-D record in a 2-D file"),
    ("VERTEX_SE2 0 L0 0 0 0\n", "line 1: name: not a pose name"),
]


@pytest.mark.parametrize(("text", "message"), HOSTILE)
def test_hostile_files_are_one_line_errors(tmp_path, capsys, text, message):
    path = tmp_path / "bad.pyfg"
    path.write_text(text)
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        read_pyfg(path)
    code = main(["localize", "--pyfg", str(path), "--out", str(tmp_path / "o"), "-q"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith(f"error: {path} line")


def test_missing_file_is_a_one_line_error(tmp_path, capsys):
    code = main(["localize", "--pyfg", str(tmp_path / "none.pyfg"), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and err == [f"error: {tmp_path / 'none.pyfg'}: no such .pyfg file"]


def _plan(tmp: Path, case_file: Path, steps: int) -> Path:
    scn = load_scenario(case_file)
    s = np.linspace(0.0, 1.0, steps)[:, None, None]
    bend = np.sin(np.pi * s) * np.array([0.0, 3.0])
    traj = scn.starts[None] * (1 - s) + scn.goals[None] * s + bend
    traj[:, scn.anchors] = scn.starts[scn.anchors]  # beacons stand still
    d = tmp / "plan"
    d.mkdir()
    (d / "scenario.yaml").write_text(scn.to_yaml())
    write_trajectories(d / "trajectories.csv", scn.robot_names, np.transpose(traj, (1, 0, 2)))
    return d


def test_simulated_log_exported_to_pyfg_localizes_the_same(tmp_path, case_files, capsys):
    plan = _plan(tmp_path, case_files[1], 12)
    log_dir = tmp_path / "log"
    argv = [
        "simulate-ranges", str(plan), "--out", str(log_dir), "--odometry-sigma", "0.05",
        "--odometry-form", "unicycle", "--odometry-heading-sigma", "0.02", "--seed", "4",
    ]  # fmt: skip
    assert main(argv) == 0
    file = tmp_path / "team.pyfg"
    assert main(["export", str(log_dir), "--format", "pyfg", "--out", str(file)]) == 0
    in_memory = range_log_folder_pose_log(log_dir)
    from_file = read_pyfg(file)
    assert from_file.counts() == in_memory.counts()
    ranges = pd.read_csv(log_dir / "ranges.csv")
    assert from_file.counts()["ranges"] == len(ranges)
    out = tmp_path / "est"
    assert main(["localize", "--pyfg", str(file), "--out", str(out), "-q"]) == 0
    _, _, direct = localize_pyfg(in_memory)
    est = pd.read_csv(out / "estimates.csv")
    rank = {r: i for i, r in enumerate(in_memory.robots)}
    order = np.lexsort((in_memory.poses["t"], in_memory.poses["robot"].map(rank)))
    np.testing.assert_allclose(est[["x", "y"]].to_numpy(), direct.positions[order], atol=1e-6)
    summary = json.loads((out / "summary.json").read_text())
    # the truth of the plan is in the vertices: the estimate beats the dead reckoning
    assert summary["rmse_m"] < summary["dead_reckoning_rmse_m"]
    capsys.readouterr()
    # world-frame odometry has no .pyfg record
    world = tmp_path / "world"
    assert main([*argv[:3], str(world), "--odometry-sigma", "0.05"]) == 0
    code = main(["export", str(world), "--format", "pyfg", "--out", str(tmp_path / "w.pyfg")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "unicycle" in err[0]


def test_beacon_offsets_are_estimated():
    text, truth = _exact_problem(origin_known=True)
    offset = {"L0": 0.0, "L1": 2.0, "L2": -1.0}
    lines = []
    for line in text.splitlines():
        parts = line.split()
        if parts[0] == "EDGE_RANGE":
            parts[4] = repr(float(parts[4]) + offset[parts[3]])
        lines.append(" ".join(parts))
    log = parse_pyfg("\n".join(lines) + "\n")
    plain = smooth_pose_ranges(log, PoseRangeSettings(start="file"))
    assert np.max(np.abs(plain.positions - truth)) > 0.1
    for method in ("batch", "isam2"):
        settings = PoseRangeSettings(start="file", beacon_bias=True, method=method)
        est = smooth_pose_ranges(log, settings)
        np.testing.assert_allclose(est.positions, truth, atol=1e-3)
        assert est.beacon_biases == pytest.approx(offset, abs=1e-3)
        np.testing.assert_allclose(est.range_residuals, 0.0, atol=1e-3)


def _scaled_ranges(text: str, scale: float, offset: dict[str, float]) -> str:
    lines = []
    for line in text.splitlines():
        parts = line.split()
        if parts[0] == "EDGE_RANGE":
            parts[4] = repr(scale * float(parts[4]) + offset.get(parts[3], 0.0))
        lines.append(" ".join(parts))
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("method", ["batch", "isam2"])
def test_a_shared_range_scale_is_estimated(method):
    text, truth = _exact_problem(origin_known=True)
    offset = {"L0": 0.0, "L1": 0.5, "L2": -0.3}
    log = parse_pyfg(_scaled_ranges(text, 1.05, offset))
    # ranges 5% long: the offsets alone cannot take them up
    biased = smooth_pose_ranges(log, PoseRangeSettings(start="file", beacon_bias=True))
    assert np.max(np.abs(biased.positions - truth)) > 0.1
    assert math.isnan(biased.range_scale)
    settings = PoseRangeSettings(start="file", beacon_bias=True, range_scale=True, method=method)
    est = smooth_pose_ranges(log, settings)
    # the filtered (ISAM2) estimate of an early pose has seen few ranges, so the zero-mean
    # priors on the scale and the offsets still pull it by millimetres
    tol = 1e-3 if method == "batch" else 5e-3
    np.testing.assert_allclose(est.positions, truth, atol=tol)
    assert est.range_scale == pytest.approx(1.05, abs=1e-4)
    assert est.beacon_biases == pytest.approx(offset, abs=3e-3)
    # the residuals are measured less the scaled distance and the offset
    np.testing.assert_allclose(est.range_residuals, 0.0, atol=tol)
    # a scale without offsets, on ranges with none
    only = parse_pyfg(_scaled_ranges(text, 0.97, {}))
    est = smooth_pose_ranges(only, PoseRangeSettings(start="file", range_scale=True))
    np.testing.assert_allclose(est.positions, truth, atol=1e-3)
    assert est.range_scale == pytest.approx(0.97, abs=1e-4) and est.beacon_biases == {}


def test_cli_estimates_the_range_scale(tmp_path, capsys):
    text, _ = _exact_problem(origin_known=True)
    path = tmp_path / "scaled.pyfg"
    path.write_text(_scaled_ranges(text, 1.04, {"L1": 0.2}))
    out = tmp_path / "o"
    argv = ["localize", "--pyfg", str(path), "--out", str(out), "--start", "file", "-q"]
    assert main([*argv, "--estimate-scale", "--estimate-bias", "per_anchor"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["range_scale"] == pytest.approx(1.04, abs=1e-4)
    assert summary["beacon_biases_m"]["L1"] == pytest.approx(0.2, abs=3e-3)
    assert summary["estimator"]["range_scale"] is True
    assert summary["range_residual_rms_m"] < 1e-3  # residuals of the calibrated ranges
    capsys.readouterr()


def test_beacons_closer_than_a_robot_are_localized(tmp_path, capsys):
    # two beacons 0.196 m apart, as in MR.CLAM 5a: the problem is no scenario with a 0.2 m robot
    text, truth = _exact_problem(origin_known=True)
    near = np.array([20.0, 0.196])
    lines = [f"VERTEX_XY L3 {near[0]} {near[1]}"]
    for t, p in enumerate(truth):
        lines.append(f"EDGE_RANGE {t}.0 A{t} L3 {float(np.linalg.norm(p - near))!r} 0.01")
    path = tmp_path / "near.pyfg"
    path.write_text(text + "\n".join(lines) + "\n")
    out = tmp_path / "o"
    assert main(["localize", "--pyfg", str(path), "--out", str(out), "--start", "file", "-q"]) == 0
    capsys.readouterr()
    est = pd.read_csv(out / "estimates.csv")
    np.testing.assert_allclose(est[["x", "y"]].to_numpy(), truth, atol=1e-3)
    scenario = load_scenario(out / "scenario.yaml")
    assert 0 < scenario.robot_radius < 0.196 / 2


@pytest.mark.parametrize(
    ("source", "flags", "message"),
    [
        ("dataset", ["--estimate-scale"], "--estimate-scale: not taken with --dataset"),
        ("dataset", ["--robust", "cauchy"], "--robust: not taken with --dataset"),
        ("dataset", ["--robust-k", "2"], "--robust-k: not taken with --dataset"),
        ("dataset", ["--start", "file"], "--start: not taken with --dataset"),
        ("dataset", ["--sigma", "0.5"], "--sigma: not taken with --dataset"),
        ("dataset", ["--bias", "0.3"], "--bias: not taken with --dataset"),
        ("pyfg", ["--sigma", "0.5"], "--sigma: not taken with --pyfg"),
        ("pyfg", ["--odometry-sigma", "0.5"], "--odometry-sigma: not taken with --pyfg"),
        ("pyfg", ["--init", "starts"], "--init: not taken with --pyfg"),
        ("pyfg", ["--truth", "t.csv"], "--truth: not taken with --pyfg"),
        ("log", ["--estimate-scale"], "--estimate-scale: only with --pyfg"),
        ("log", ["--start", "ranges"], "--start: only with --pyfg"),
    ],
)
def test_flags_a_source_does_not_take_are_refused(tmp_path, capsys, source, flags, message):
    out = tmp_path / "o"
    if source == "dataset":
        argv = ["localize", "--dataset", "goats15", "--out", str(out), *flags]
    elif source == "pyfg":
        argv = ["localize", "--pyfg", str(_goats("goats_15.pyfg")), "--out", str(out), *flags]
    else:
        argv = ["localize", "--scenario", "s.yaml", "--ranges", "r.csv", "--out", str(out), *flags]
    code = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith(f"error: {message}")
    assert not out.exists()  # refused before any work


def test_prior_sigmas_must_be_positive():
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(InputError, match="scale_prior_sigma"):
            PoseRangeSettings(scale_prior_sigma=bad)
        with pytest.raises(InputError, match="bias_prior_sigma"):
            PoseRangeSettings(bias_prior_sigma=bad)


def _relative_problem() -> tuple[str, np.ndarray]:
    """The exact problem with a heading drift in its odometry and, instead of its ranges, the
    exact relative position of every beacon from every pose (``EDGE_SE2_XY``)."""
    import gtsam

    text, truth = _exact_problem(origin_known=True)
    beacons = {"L0": (20.0, 0.0), "L1": (0.0, 25.0), "L2": (-15.0, -10.0)}
    log0 = parse_pyfg(text)
    poses = log0.poses[["x", "y", "theta"]].to_numpy()
    lines = []
    for line in text.splitlines():
        parts = line.split()
        if parts[0] == "EDGE_SE2":  # a heading drift of 0.02 rad per step
            parts[6] = repr(float(parts[6]) + 0.02)
        if parts[0] != "EDGE_RANGE":
            lines.append(" ".join(parts))
    for t, (x, y, th) in enumerate(poses):
        for name, b in beacons.items():
            rel = gtsam.Pose2(x, y, th).transformTo(np.array(b))
            x_rel, y_rel = float(rel[0]), float(rel[1])
            lines.append(f"EDGE_SE2_XY {t}.0 A{t} {name} {x_rel!r} {y_rel!r} 1e-4 0 1e-4")
    return "\n".join(lines) + "\n", truth


def test_relative_positions_of_beacons_correct_a_drifting_odometry():
    text, truth = _relative_problem()
    log = parse_pyfg(text)
    poses = log.poses
    assert log.counts()["relative_positions"] == 3 * len(poses) and log.counts()["ranges"] == 0
    used = smooth_pose_ranges(log, PoseRangeSettings(start="file"))
    unused = smooth_pose_ranges(log, PoseRangeSettings(start="file", relative_positions=False))
    np.testing.assert_allclose(used.positions, truth, atol=1e-3)
    assert np.max(np.abs(unused.positions - truth)) > 0.5


def test_cli_says_how_many_relative_positions_it_used(tmp_path, capsys):
    text, _ = _relative_problem()
    path = tmp_path / "rel.pyfg"
    path.write_text(text + "EDGE_SE2_XY 0.0 A0 L0 0.0 0.0 1e-4 0 1e-4\n")
    assert main(["localize", "--pyfg", str(path), "--out", str(tmp_path / "o"), "-q"]) == 0
    # the zero relative position has no bearing: the one record not used
    assert "94 EDGE_SE2_XY/SE3_XYZ records: 93 used, 1 not used" in capsys.readouterr().out
