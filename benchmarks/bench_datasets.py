"""Benchmark: real range data sets in the PyFactorGraph format, ours against two baselines.

Data sets: GOATS 15 and 16 from the gtsam wheel, always; with ``--cora DIR`` also every
``.pyfg`` file found under DIR (for example the files of MarineRoboticsGroup/cora's
``examples/data/``: tiers, mrclam3b, mrclam5a, mrclam6, single_drone, plaza1, plaza2); with
``--plaza`` also GTSAM's Plaza 1 and 2 through the Plaza estimator (``lcgp localize --dataset``).

Per data set, one row per estimator:

- ``dead reckoning``: the odometry composed from each robot's first vertex;
- ``plain LM``: GTSAM Levenberg-Marquardt on the file's own sigmas (no robust kernel), started
  from the dead reckoning, with the same priors as ours;
- ``ours, batch`` and ``ours, isam2``: :func:`smooth_pose_ranges` (Huber ranges, in batch
  behind the outlier test that keeps the least-squares solution when no range is an outlier; a
  robot whose start the file does not know is started from a fit of its dead reckoning to its
  ranges; on GOATS also one range offset per beacon, the data set's settings). ISAM2 is
  skipped on files of more than ``--isam2-max-poses`` poses.

Columns: RMSE against the ground truth (where the file's vertices are one), the same after a
rigid alignment (evo's ``-a``), the RMS and median of the range residuals at the estimate (less
the estimated beacon offsets, where estimated), the RMS of the residuals within 3 sigmas of
their range and the count of the others (outliers), the ranges' RMS sigma, and the seconds of
the solve. Prints the machine and the load first.

Run: ``python benchmarks/bench_datasets.py [--cora /tmp/cora_data] [--plaza] [--no-isam2]``
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import tempfile
import time
from dataclasses import replace
from importlib import resources
from pathlib import Path

import numpy as np

from lcgp_gtsam.datasets.goats import SETTINGS as GOATS_SETTINGS
from lcgp_gtsam.datasets.pyfg_localization import aligned_rmse, range_inliers
from lcgp_gtsam.estimation.pose_range_smoother import (
    PoseRangeSettings,
    range_residuals,
    smooth_pose_ranges,
    vertices_are_dead_reckoning,
)
from lcgp_gtsam.io.pyfg import read_pyfg
from lcgp_gtsam.model.pose_range_log import PoseRangeLog


def _rmse(err: np.ndarray) -> float:
    return float(np.sqrt(np.mean(err**2))) if err.size else math.nan


def _row(
    name: str,
    est: str,
    log: PoseRangeLog,
    pos: np.ndarray,
    res: np.ndarray,
    truth: bool,
    seconds: float,
) -> str:
    sigmas = log.range_sigmas()
    sig = float(np.sqrt(np.mean(sigmas**2)))
    inl = range_inliers(res, sigmas)
    if truth:
        rmse = _rmse(np.linalg.norm(pos - log.positions(), axis=1))
        ali = aligned_rmse(pos, log.positions())
        acc = f"{rmse:8.3f} {ali:8.3f}"
    else:
        acc = f"{'-':>8} {'-':>8}"
    return (
        f"| {name:<14} | {est:<14} | {acc} | {_rmse(res):8.3f} | {np.median(np.abs(res)):7.3f} "
        f"| {inl['range_residual_inlier_rms_m']:7.3f} | {inl['range_outliers']:5d} "
        f"| {sig:6.3f} | {seconds:7.1f} |"
    )


def bench_file(
    name: str, path: Path, isam2: bool, ours: PoseRangeSettings | None = None
) -> list[str]:
    log = read_pyfg(path)
    truth = not vertices_are_dead_reckoning(log)
    rows = []
    mine = replace(ours or PoseRangeSettings(), marginals=False)
    runs = [
        ("plain LM", PoseRangeSettings(robust="none", init="odometry", marginals=False)),
        ("ours, batch", mine),
    ]
    if isam2:
        runs.append(("ours, isam2", replace(mine, method="isam2")))
    dr_done = False
    for label, settings in runs:
        start = time.perf_counter()
        est = smooth_pose_ranges(log, settings)
        seconds = time.perf_counter() - start
        if not dr_done:
            dr = est.dead_reckoning
            rows.append(_row(name, "dead reckoning", log, dr, range_residuals(log, dr), truth, 0.0))
            dr_done = True
        if not np.isfinite(est.positions).all():
            rows.append(f"| {name:<14} | {label:<14} | failed: {est.notes} |")
            continue
        res = est.range_residuals
        rows.append(_row(name, label, log, est.positions, res, truth, seconds))
        print(rows[-1], flush=True)
    return rows


def bench_plaza() -> list[str]:
    from lcgp_gtsam.datasets import localize_dataset

    rows = []
    for name in ("plaza1", "plaza2"):
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            s = localize_dataset(name, Path(tmp) / "out")
            seconds = time.perf_counter() - start
        rows.append(
            f"| {name + ' (.mat)':<14} | {'Plaza, batch':<14} | {s['rmse_m']:8.3f} {'-':>8} | "
            f"{'-':>8} | {'-':>7} | {'-':>7} | {'-':>5} | {'-':>6} | {seconds:7.1f} |"
        )
        print(rows[-1], flush=True)
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cora", type=Path, help="folder with .pyfg files (searched recursively)")
    p.add_argument("--plaza", action="store_true", help="also Plaza 1/2 via the Plaza estimator")
    p.add_argument("--no-isam2", action="store_true", help="skip the ISAM2 runs")
    p.add_argument("--isam2-max-poses", type=int, default=3000, help="skip ISAM2 on larger files")
    p.add_argument("--only", help="comma-separated data set names to run (default: all)")
    args = p.parse_args()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPUs, "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    data = Path(str(resources.files("gtsam") / "Data"))
    files = [("goats15", data / "goats_15.pyfg"), ("goats16", data / "goats_16.pyfg")]
    if args.cora is not None:
        files += [(f.stem, f) for f in sorted(args.cora.rglob("*.pyfg")) if f.stat().st_size]
    if args.only:
        keep = set(args.only.split(","))
        files = [(name, path) for name, path in files if name in keep]
    header = (
        "| data set | estimator | RMSE m | aligned m | range res RMS m | median abs m "
        "| inlier RMS m | outliers | sigma m | seconds |\n|---|---|---|---|---|---|---|---|---|---|"
    )
    print(header)
    rows: list[str] = []
    for name, path in files:
        ours = GOATS_SETTINGS if name.startswith("goats") else None
        small = path.read_text().count("VERTEX_SE") <= args.isam2_max_poses
        rows += bench_file(name, path, small and not args.no_isam2, ours)
    if args.plaza:
        rows += bench_plaza()
    print()
    print(header)
    print("\n".join(rows))
    print(f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
