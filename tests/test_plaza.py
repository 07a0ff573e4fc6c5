"""Plaza datasets: loading, the range-SLAM estimator on a synthetic problem, one real run."""

from __future__ import annotations

import csv
import hashlib
import json
import math

import gtsam
import numpy as np
import pytest
import scipy.io

from lcgp_gtsam.datasets import dataset_settings, load_plaza, localize_dataset
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.range_slam import RangeSlamSettings, solve_range_slam
from lcgp_gtsam.model.noise import RangeModel

# ---------------------------------------------------------------------------------------------
# Loading


@pytest.mark.parametrize("name", ["plaza1", "Plaza2"])
def test_load_plaza_shapes_and_order(name: str) -> None:
    data = load_plaza(name)
    raw = scipy.io.loadmat(data.files[f"{name.capitalize()}_.mat"])
    n = len(raw["GT"])
    assert data.times.shape == (n,) and data.truth.shape == (n, 3)
    assert data.distance.shape == data.heading_change.shape == (n - 1,)
    assert np.all(np.diff(data.times) > 0)
    np.testing.assert_array_equal(data.times[1:], raw["DR"][:, 0])
    np.testing.assert_array_equal(data.initial_pose, raw["GT"][0, 1:4])
    # Four beacons; the ranges are the file's rows sorted by time, none lost.
    assert data.beacons.shape == (4, 2) and len(set(data.beacon_ids.tolist())) == 4
    assert len(data.ranges) == len(raw["TD"]) and np.all(np.diff(data.range_times) >= 0)
    assert sorted(data.ranges.tolist()) == sorted(raw["TD"][:, 3].tolist())
    np.testing.assert_array_equal(data.beacon_ids[data.range_beacon_index], data.range_beacon_ids)
    for bid, xy in zip(raw["TL"][:, 0], raw["TL"][:, 1:3], strict=True):
        np.testing.assert_array_equal(data.beacons[data.beacon_ids == int(bid)][0], xy)


def test_load_plaza_rejects_unknown_name() -> None:
    with pytest.raises(InputError) as err:
        load_plaza("plaza3")
    assert err.value.field == "dataset"


def test_dataset_settings_map_names_and_reject_unknown() -> None:
    s = dataset_settings(robust="cauchy", estimate_bias="per_beacon", odometry_sigmas=[1, 2, 3])
    assert s.range_model.robust == "cauchy" and s.range_model.estimate_bias == "per_anchor"
    assert s.odometry_sigmas == (1.0, 2.0, 3.0)
    with pytest.raises(InputError) as err:
        dataset_settings(no_such_setting=1)
    assert err.value.field == "no_such_setting"
    with pytest.raises(InputError):
        dataset_settings(method="magic")


# ---------------------------------------------------------------------------------------------
# Synthetic range SLAM with a known scale and per-beacon offsets

TRUE_SCALE = 1.05
TRUE_BIASES = np.array([0.6, -0.4, 0.9, 0.2])
RANGE_SIGMA = 0.1


def _synthetic(seed: int = 3, n: int = 241) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """A figure-eight drive at about 1 m/s past four beacons: odometry with 1 % distance noise
    and a drifting gyro, ranges 5 % too long plus an offset per beacon."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.5
    w = 2 * math.pi / t[-1]
    x, y = 12 * np.sin(w * t), 8 * np.sin(2 * w * t)
    truth = np.column_stack([x, y, np.unwrap(np.arctan2(np.gradient(y), np.gradient(x)))])
    dist, dh = np.empty(n - 1), np.empty(n - 1)
    for i in range(n - 1):
        rel = gtsam.Pose2(*truth[i]).between(gtsam.Pose2(*truth[i + 1]))
        dist[i], dh[i] = math.hypot(rel.x(), rel.y()), rel.theta()
    dist *= 1 + 0.01 * rng.standard_normal(n - 1)
    dh += 0.002 + 0.004 * rng.standard_normal(n - 1)
    beacons = np.array([[-15.0, -12.0], [16.0, -10.0], [14.0, 12.0], [-13.0, 11.0]])
    rt = np.sort(rng.uniform(t[0], t[-1], 4 * n))
    rb = rng.integers(0, 4, len(rt))
    d = np.hypot(np.interp(rt, t, x) - beacons[rb, 0], np.interp(rt, t, y) - beacons[rb, 1])
    z = TRUE_SCALE * d + TRUE_BIASES[rb] + RANGE_SIGMA * rng.standard_normal(len(rt))
    inputs = {
        "times": t,
        "distance": dist,
        "heading_change": dh,
        "start": truth[0],
        "beacons_xy": beacons,
        "range_times": rt,
        "range_beacon": rb,
        "ranges": z,
    }
    return inputs, truth


def _rmse(poses: np.ndarray, truth: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((poses[:, :2] - truth[:, :2]) ** 2, axis=1))))


@pytest.fixture(scope="module")
def synthetic() -> tuple[dict[str, np.ndarray], np.ndarray]:
    return _synthetic()


def test_batch_recovers_scale_offsets_and_path(synthetic) -> None:
    inputs, truth = synthetic
    result = solve_range_slam(**inputs, settings=RangeSlamSettings(method="batch"))
    # ~240 ranges of sigma 0.1 m per beacon: each offset alone would be known to < 0.01 m; the
    # scale, the offsets and the path are correlated (each beacon is seen over 5-30 m only), so
    # the tolerances are several of those standard errors, yet far below the quantities
    # themselves (offsets 0.2-0.9 m, scale error 5 %) that an estimator without them leaves.
    assert result.scale == pytest.approx(TRUE_SCALE, abs=0.01)
    np.testing.assert_allclose(result.biases, TRUE_BIASES, atol=0.15)
    assert result.range_sigma == pytest.approx(RANGE_SIGMA, rel=0.5)
    assert _rmse(result.poses, truth) < 0.15
    assert _rmse(result.dead_reckoning, truth) > 1.0
    assert result.iterations >= 1 and math.isfinite(result.final_error)


def test_isam2_filtered_estimate_follows_the_path(synthetic) -> None:
    inputs, truth = synthetic
    result = solve_range_slam(**inputs, settings=RangeSlamSettings(method="isam2"))
    assert _rmse(result.poses, truth) < 0.15
    # Online estimates lag the smoothed ones but stay well within the dead-reckoning error.
    assert _rmse(result.filtered, truth) < 0.5
    assert result.filtered.shape == truth.shape


def test_ignoring_the_range_errors_costs_accuracy(synthetic) -> None:
    inputs, truth = synthetic
    plain = RangeSlamSettings(
        estimate_scale=False, range_model=RangeModel(sigma=1.0, robust="huber")
    )
    result = solve_range_slam(**inputs, settings=plain)
    assert np.all(result.biases == 0.0) and result.scale == 1.0
    assert _rmse(result.poses, truth) > 0.5


def test_solve_rejects_inconsistent_inputs(synthetic) -> None:
    inputs, _ = synthetic
    with pytest.raises(InputError) as err:
        solve_range_slam(**{**inputs, "distance": inputs["distance"][:-1]})
    assert err.value.field == "odometry"
    with pytest.raises(InputError) as err:
        solve_range_slam(**{**inputs, "range_beacon": inputs["range_beacon"] + 4})
    assert err.value.field == "ranges"


# ---------------------------------------------------------------------------------------------
# The real dataset, end to end


@pytest.mark.slow
def test_plaza1_end_to_end(tmp_path) -> None:
    out = tmp_path / "plaza1"
    summary = localize_dataset("plaza1", out)
    data = load_plaza("plaza1")
    assert summary["rmse_m"] < 1.5
    assert summary["rmse_m"] < summary["dead_reckoning_rmse_m"]
    # The RMSE in the summary is the one of the written estimates against GT.
    with open(out / "estimates.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["robot", "t", "time", "x", "y", "true_x", "true_y"]
    assert {r[0] for r in rows[1:]} == {"vehicle"}
    est = np.array([r[1:] for r in rows[1:]], dtype=float)
    np.testing.assert_array_equal(est[:, 0], np.arange(len(data.times)))
    np.testing.assert_allclose(est[:, 1], data.times, atol=1e-6)
    np.testing.assert_allclose(est[:, 4:], data.truth[:, :2], atol=1e-6)
    rmse = math.sqrt(np.mean(np.sum((est[:, 2:4] - data.truth[:, :2]) ** 2, axis=1)))
    assert rmse == pytest.approx(summary["rmse_m"], abs=1e-4)
    on_disk = json.loads((out / "summary.json").read_text())
    mat = data.files["Plaza1_.mat"]
    assert on_disk["files"]["Plaza1_.mat"]["sha256"] == hashlib.sha256(mat.read_bytes()).hexdigest()
    assert set(on_disk["beacon_bias_m"]) == {str(i) for i in data.beacon_ids}
    assert (out / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
