"""Benchmark of closed-loop execution: speed, and the executed-safety table of the paper cases.

    python benchmarks/bench_execute.py [--plans DIR] [--runs 100] [--isam2-runs 4] [--table]
        [--table-runs 10]

Plans what is missing under ``--plans`` (``caseN-PLANNER`` folders, as ``lcgp plan caseN
--planner PLANNER --out DIR`` writes them), then prints, after the machine (CPUs, load
average):

1. speed: ``--runs`` runs of the case 5 LCGP plan with the snapshot estimator (the compiled
   solver), wall time with workers=1 and workers=2; and ``--isam2-runs`` runs with isam2
   (0.1 m odometry, workers=1) twice in the same process, the estimator keeping its whole
   history (``isam2_window=None``, the former estimator) and the default window, with the
   largest difference between their estimates;
2. with ``--table``: cases 1-5 x {lcgp, astar}, ``--table-runs`` runs per plan at the default
   settings (snapshot, motion noise 0.05 m, seed 0): the fraction of true timesteps that
   violate the LC, collisions and intrusions per run, the mean estimation error (ALE) and the
   fraction of safe runs, as a Markdown table.

It is a benchmark, not a test: the times depend on the machine and on what else runs on it.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from lcgp_gtsam.execution import execute  # noqa: E402
from lcgp_gtsam.execution.online_isam2 import DEFAULT_ISAM2_WINDOW  # noqa: E402
from lcgp_gtsam.io.plan_dir import load_plan_dir, write_plan  # noqa: E402


def machine() -> str:
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    return f"machine: {os.cpu_count()} CPUs, load average {load}"


def load_or_plan(plans: Path, case: int, planner: str) -> tuple[Any, Any]:
    """(scenario, trajectories) of ``caseN-PLANNER`` under ``plans``; planned if missing."""
    from lcgp_gtsam.model.scenario import load_scenario
    from lcgp_gtsam.planning import plan

    d = plans / f"case{case}-{planner}"
    if not (d / "trajectories.csv").is_file():
        t = time.perf_counter()
        result = plan(load_scenario(f"case{case}"), planner)
        write_plan(d, result)
        print(f"planned case {case} with {planner} in {time.perf_counter() - t:.1f} s")
    scenario, traj, _ = load_plan_dir(d)
    return scenario, traj


def speed(plans: Path, runs: int, isam2_runs: int) -> None:
    scenario, traj = load_or_plan(plans, 5, "lcgp")
    execute(scenario, traj, runs=2)  # compile (or load) the kernels outside the clock
    print(f"\ncase 5 (lcgp plan, {traj.shape[0]} robots, {traj.shape[1]} timesteps):")
    for workers in (1, 2):
        t, cpu = time.perf_counter(), time.process_time()
        res = execute(scenario, traj, runs=runs, workers=workers)
        wall, cpu = time.perf_counter() - t, time.process_time() - cpu
        busy = f", {cpu:.2f} s CPU" if workers == 1 else ""
        print(
            f"  snapshot, {runs} runs, workers={workers}: {wall:.2f} s wall{busy} "
            f"({res.summary['settings']['solver']} solver; {machine()})"
        )
    print(f"\n  isam2, {isam2_runs} runs, workers=1 (same seeds):")
    print("  | estimator keeps | wall (s) | CPU (s) | CPU per run (s) | mean ALE (m) | machine |")
    print("  |---|---|---|---|---|---|")
    beliefs = {}
    for window in (None, DEFAULT_ISAM2_WINDOW):
        t, cpu = time.perf_counter(), time.process_time()
        res = execute(
            scenario,
            traj,
            runs=isam2_runs,
            estimator="isam2",
            odometry_sigma=0.1,
            isam2_window=window,
        )
        wall, cpu = time.perf_counter() - t, time.process_time() - cpu
        beliefs[window] = np.stack([rec.belief for rec in res.records])
        label = "the whole history" if window is None else f"{window} timesteps"
        print(
            f"  | {label} | {wall:.2f} | {cpu:.2f} | {cpu / isam2_runs:.2f} | "
            f"{res.runs['ale'].mean():.4f} | {machine()} |"
        )
    diff = float(np.max(np.abs(beliefs[None] - beliefs[DEFAULT_ISAM2_WINDOW])))
    print(f"  largest difference between the two estimators' estimates: {diff:.2e} m")


def table(plans: Path, runs: int) -> None:
    print(f"\n{runs} runs per plan, default settings (snapshot, motion noise 0.05 m, seed 0)\n")
    print(
        "| case | planner | true-LC-violating timesteps | collisions per run | "
        "obstacle intrusions per run | mean estimation error (m) | safe runs |"
    )
    print("|---|---|---|---|---|---|---|")
    for case in range(1, 6):
        for planner in ("lcgp", "astar"):
            scenario, traj = load_or_plan(plans, case, planner)
            res = execute(scenario, traj, runs=runs, workers=2)
            r = res.runs
            print(
                f"| {case} | {planner} | {100 * r['lc_violating_fraction'].mean():.1f}% | "
                f"{r['collisions'].mean():.1f} | {r['intrusions'].mean():.1f} | "
                f"{r['ale'].mean():.2f} | {100 * r['safe'].mean():.0f}% |"
            )
    print(f"\n{machine()}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plans", type=Path, help="folder of the plans (default: temporary)")
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--isam2-runs", type=int, default=4)
    parser.add_argument("--table", action="store_true")
    parser.add_argument("--table-runs", type=int, default=10)
    args = parser.parse_args()
    print(machine())
    with tempfile.TemporaryDirectory() as tmp:
        plans = args.plans or Path(tmp)
        speed(plans, args.runs, args.isam2_runs)
        if args.table:
            table(plans, args.table_runs)


if __name__ == "__main__":
    main()
