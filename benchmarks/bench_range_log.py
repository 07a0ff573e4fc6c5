"""Range logs end to end: a plan -> simulated range logs -> ``lcgp localize`` -> RMSE vs CRLB.

    python benchmarks/bench_range_log.py [--cases 3 1] [--plan DIR] [--seeds 10] [--out DIR]

Plans each paper case with LCGP (or reuses the plan directory ``--plan``, for one case), then
for each seed writes two range logs with ``lcgp simulate-ranges``: Gaussian noise of the
scenario, and the same with 5 % outliers of +3 to +8 m; both with odometry of 0.05 m noise per
axis and step. Each log is localized with ``lcgp localize`` (the truth file is passed only so
that the summary compares with it):

- ``snapshot``: one MAP solve per timestep (previous-timestep start), robust kernel none or
  huber, or ``--robust gnc`` (graduated non-convexity from several hypotheses), compared with
  the snapshot CRLB;
- ``smoothing``: the batch smoother over the whole trajectory with the log's odometry, robust
  kernel none or huber, compared with the CRLB of the smoothing problem (the
  same range information plus the odometry's, ``crlb_kind: smoothing``); the last column gives
  its ratio to the snapshot CRLB as well;
- ``isam2``: the online smoother (one ISAM2 update per timestep; the estimate at t uses the
  measurements up to t), compared with the filtering CRLB (``crlb_kind: filtering``).

Prints, after the machine (CPUs, load average), per case one row per (estimator, noise,
kernel): the ratio RMSE / CRLB per seed, its median, and the pooled ratio over the seeds
``sqrt(mean RMSE^2) / sqrt(mean CRLB^2)``, with

- RMSE: the RMS Euclidean error over every localized (non-anchor robot, timestep);
- CRLB: ``sqrt(mean over timesteps of trace(C_t) / non-anchors)`` (``summary.json``:
  ``crlb_rms_m``), C_t the bound's block of timestep t: ``F_t^-1`` for the snapshot, the
  timestep's block of the inverse trajectory information for the smoother.

and the done-when targets (Gaussian within 1.6x, the robust choice with outliers within 2x and
better than no kernel) checked on the median and the pooled ratio. Beside them the consistency
of the estimates' own covariances: the mean NEES / d over every estimate of the seeds (1 for a
consistent estimator), the fraction inside the 95 % chi-square bounds, and the counts of
``converged`` and ``ambiguous`` estimates and of converged ones more than ``FAR`` of their own
sigmas off (NEES > 25; should be 0). ``--runs short`` runs the snapshot rows and the Gaussian
smoothing and isam2 rows only; ``--out DIR`` keeps the logs and estimates and reuses them.
It is a benchmark, not a test: numbers depend on the seeds and the machine.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from lcgp_gtsam.cli.main import main  # noqa: E402

CASES = {
    1: "case1-rectangle-6robots",
    2: "case2-curve-maze-8robots",
    3: "case3-adversarial1-8robots",
    4: "case4-adversarial1-12robots",
    5: "case5-adversarial1-20robots",
}
ODOMETRY_SIGMA = "0.05"
#: an estimate this many of its own marginal sigmas off (NEES > FAR^2) must not be converged
FAR = 5.0
#: noise label -> simulate-ranges options
LOGS = {"gaussian": [], "outliers 5%": ["--outlier-rate", "0.05"]}
#: (estimator, noise label, robust kernel)
RUNS = [
    ("snapshot", "gaussian", "none"),
    ("snapshot", "outliers 5%", "none"),
    ("snapshot", "outliers 5%", "huber"),
    ("snapshot", "outliers 5%", "gnc"),
    ("smoothing", "gaussian", "none"),
    ("smoothing", "outliers 5%", "none"),
    ("smoothing", "outliers 5%", "huber"),
    ("isam2", "gaussian", "none"),
    ("isam2", "outliers 5%", "huber"),
]
#: --runs short: the rows of the robust snapshot and the NEES of the three estimators only
SHORT = {0, 1, 2, 3, 4, 7}
#: done-when: (estimator, noise, kernel) -> the largest allowed ratio
TARGETS = {
    ("snapshot", "gaussian", "none"): 1.6,
    ("snapshot", "outliers 5%", "gnc"): 2.0,
    ("smoothing", "gaussian", "none"): 1.6,
    ("smoothing", "outliers 5%", "huber"): 2.0,
}


def _run(argv: list[str]) -> None:
    with contextlib.redirect_stdout(io.StringIO()):
        code = main([*argv, "-q"])
    if code != 0:
        raise SystemExit(f"command failed ({code}): lcgp {' '.join(argv)}")


def _localize(log: Path, out: Path, estimator: str, kernel: str) -> dict:
    if not (out / "summary.json").is_file():
        _localize_run(log, out, estimator, kernel)
    summary = dict(json.loads((out / "summary.json").read_text()))
    frame = pd.read_csv(out / "estimates.csv")
    converged = frame["status"] == "converged"
    summary["converged_far"] = int((converged & (frame["nees"] > FAR**2)).sum())
    summary["converged_count"] = int(converged.sum())
    summary["ambiguous_count"] = int((frame["status"] == "ambiguous").sum())
    return summary


def _localize_run(log: Path, out: Path, estimator: str, kernel: str) -> None:
    argv = [
        "localize",
        "--scenario", str(log / "scenario.yaml"),
        "--ranges", str(log / "ranges.csv"),
        "--anchors", str(log / "anchors.csv"),
        "--truth", str(log / "truth.csv"),
        "--out", str(out),
        "--robust", kernel,
        "--estimator", estimator,
    ]  # fmt: skip
    if estimator != "snapshot":
        argv += ["--odometry", str(log / "odometry.csv"), "--odometry-sigma", ODOMETRY_SIGMA]
    _run(argv)


def _bench_case(
    case: int, plan: Path | None, seeds: int, work: Path, runs: list[tuple[str, str, str]]
) -> None:
    work.mkdir(parents=True, exist_ok=True)
    if plan is None:
        plan = work / "plan"
        if not (plan / "trajectories.csv").is_file():
            _run(["plan", CASES[case], "--out", str(plan)])
    rows: dict[tuple[str, str, str], list[dict]] = {run: [] for run in runs}
    seconds = dict.fromkeys(runs, 0.0)
    for seed in range(1, seeds + 1):
        for label, sim in LOGS.items():
            log = work / f"log-{label.split()[0]}-{seed}"
            if not (log / "ranges.csv").is_file():
                _run(
                    ["simulate-ranges", str(plan), "--out", str(log), "--seed", str(seed), *sim]
                    + ["--odometry-sigma", ODOMETRY_SIGMA]
                )
        for run in runs:
            estimator, label, kernel = run
            log = work / f"log-{label.split()[0]}-{seed}"
            out = work / f"loc-{estimator}-{label.split()[0]}-{kernel}-{seed}"
            start = time.perf_counter()
            rows[run].append(_localize(log, out, estimator, kernel))
            seconds[run] += time.perf_counter() - start
    first = rows[runs[0]][0]
    print(
        f"\ncase {case} ({CASES[case]}): {first['robots']} robots, {first['timesteps']} "
        f"timesteps, {first['ranges']} ranges; seeds 1..{seeds}; logs in {work}"
    )
    print("RMSE / CRLB: median, pooled = sqrt(mean RMSE^2) / sqrt(mean CRLB^2), per seed")
    head = f"{'estimator':10} {'noise':12} {'robust':7} {'bound':9} {'median':>6} {'pooled':>6}"
    print(
        f"{head} {'target':>7} {'s/log':>6} {'vs snap':>7} {'NEES/d':>6} {'in95':>5} "
        f"{'conv':>5} {'amb':>5} {'far':>4}  per seed"
    )
    for run, summaries in rows.items():
        ratio = np.array([s["rmse_over_crlb"] for s in summaries], dtype=float)
        rmse = np.array([s["rmse_m"] for s in summaries], dtype=float)
        bound = np.array([s["crlb_rms_m"] for s in summaries], dtype=float)
        pooled = float(np.sqrt(np.mean(rmse**2)) / np.sqrt(np.mean(bound**2)))
        median = float(np.median(ratio))
        target = TARGETS.get(run)
        verdict = ""
        if target is not None:
            met = median <= target and pooled <= target
            verdict = f"{'<=' if met else '>'}{target:.1f}"
        snap = [s.get("rmse_over_snapshot_crlb", float("nan")) for s in summaries]
        versus = f"{np.median(snap):7.2f}" if run[0] != "snapshot" else " " * 7
        per = " ".join(f"{v:.2f}" for v in ratio)
        # pooled NEES: the mean over every estimate of the seeds
        n_all = sum(s["nees"]["n"] for s in summaries)
        nees_d = sum(s["nees"]["over_d"] * s["nees"]["n"] for s in summaries) / max(n_all, 1)
        inside = sum(s["nees"]["inside_95"] * s["nees"]["n"] for s in summaries) / max(n_all, 1)
        conv = sum(s["converged_count"] for s in summaries)
        amb = sum(s["ambiguous_count"] for s in summaries)
        far = sum(s["converged_far"] for s in summaries)
        print(
            f"{run[0]:10} {run[1]:12} {run[2]:7} {summaries[0]['crlb_kind']:9} {median:6.2f} "
            f"{pooled:6.2f} {verdict:>7} {seconds[run] / seeds:6.2f} {versus} {nees_d:6.2f} "
            f"{inside:5.2f} {conv:5d} {amb:5d} {far:4d}  {per}"
        )
    for estimator, kernel in (("snapshot", "huber"), ("snapshot", "gnc"), ("smoothing", "huber")):
        if (estimator, "outliers 5%", kernel) not in rows:
            continue
        robust = [s["rmse_m"] for s in rows[(estimator, "outliers 5%", kernel)]]
        if (estimator, "outliers 5%", "none") not in rows:
            continue
        plain = [s["rmse_m"] for s in rows[(estimator, "outliers 5%", "none")]]
        wins = sum(h < p for h, p in zip(robust, plain, strict=True))
        print(f"{estimator}: {kernel} better than none on {wins} of {seeds} outlier logs")


def main_bench() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, nargs="+", default=[3, 1], choices=sorted(CASES))
    ap.add_argument("--plan", type=Path, help="reuse this plan directory (one case only)")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--out", type=Path, help="keep the logs and estimates here (and reuse them)")
    ap.add_argument("--runs", choices=["all", "short"], default="all")
    args = ap.parse_args()
    if args.plan is not None and len(args.cases) != 1:
        ap.error("--plan needs exactly one case")
    work = args.out or Path(tempfile.mkdtemp(prefix="bench_range_log-"))
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    for case in args.cases:
        runs = RUNS if args.runs == "all" else [r for i, r in enumerate(RUNS) if i in SHORT]
        _bench_case(case, args.plan, args.seeds, work / f"case{case}", runs)
    print(f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main_bench()
