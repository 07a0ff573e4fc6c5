"""Closed-loop study: the five paper cases planned, then executed from the team's own estimates.

    python evaluation/closed_loop_study.py [--runs 100] [--isam2-runs 20] [--replan-runs 10]
        [--controller tracking|waypoint] [--workers 2] [--cases 1 2 3 4 5]
        [--out docs/closed_loop.csv]

Every (case, planner configuration) is planned once with the public API (``plan``), then
executed with ``execute`` on the same seeds for every configuration: ``--runs`` runs with the
snapshot estimator, ``--isam2-runs`` with iSAM2 fused with 0.1 m odometry (``--replan-runs``
at most for the replanning configurations), every non-anchor following its plan with
``--controller`` (default ``tracking`` at its default gain: the best gain for the plan's
typical CRLB sigma with the snapshot estimator, 1 with iSAM2). Configurations:

    lcgp              LCGP, default options
    lcgp-risk         LCGP with risk 0.01 (chance-constrained margins, docs/risk.md)
    lcgp-risk-replan  the same, replanning every 5 timesteps during execution
    lcgp-replan       plain LCGP replanning every 5 timesteps (what replanning alone gives)
    astar, rrt        the baselines

A configuration that does not plan gets one row saying why (no execution). Every number is
measured at the true positions of the executed runs (mean over runs with its 95% CI in the
``*_ci95_low`` / ``*_ci95_high`` columns): safe runs (no collision, no intrusion, no bounds exit),
collisions and intrusions per run, the fraction of timesteps whose true network violates the
LC, the goal error, MLE and availability of the estimates, the path length; and the
controller's gain, the mean run length in timesteps, replans per run and their mean planning
time.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from lcgp_gtsam import execute, load_scenario, plan

CONFIGS: dict[str, tuple[str, dict[str, Any], int | None]] = {
    "lcgp": ("lcgp", {}, None),
    "lcgp-risk": ("lcgp", {"risk": 0.01}, None),
    "lcgp-risk-replan": ("lcgp", {"risk": 0.01}, 5),
    "lcgp-replan": ("lcgp", {}, 5),
    "astar": ("astar", {}, None),
    "rrt": ("rrt", {}, None),
}
METRICS = (
    "safe",
    "collisions",
    "intrusions",
    "lc_violating_fraction",
    "goal_error_mean",
    "mle",
    "availability",
    "path_length",
)


def _row(case: int, config: str, estimator: str, runs: int, res: Any, ex: Any) -> dict:
    row: dict[str, Any] = {
        "case": case,
        "config": config,
        "estimator": estimator,
        "runs": runs,
        "success": bool(res.success),
        "planning_time_s": round(res.timing["total"], 3),
        "reason": "" if res.success else str(res.reason),
    }
    if ex is None:
        return row
    for key in METRICS:
        stats = ex.summary["statistics"].get(key)
        if isinstance(stats, dict):
            row[f"{key}_mean"] = stats["mean"]
            row[f"{key}_ci95_low"] = stats["ci95_low"]
            row[f"{key}_ci95_high"] = stats["ci95_high"]
    cfg = ex.summary["settings"]
    row["controller"] = cfg["controller"]
    row["gain"] = cfg["gain"]
    row["timesteps_mean"] = float(np.mean([rec.timesteps for rec in ex.records]))
    row["replans_per_run"] = float(ex.runs["replans"].mean())
    times = ex.replans["planning_time_s"]
    row["replan_time_s"] = round(float(times.mean()), 3) if len(times) else None
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--isam2-runs", type=int, default=20)
    ap.add_argument("--replan-runs", type=int, default=10)
    ap.add_argument("--controller", default="tracking", choices=["tracking", "waypoint"])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("docs/closed_loop.csv"))
    args = ap.parse_args()
    rows: list[dict] = []
    for case in args.cases:
        scenario = load_scenario(f"case{case}")
        for config in args.configs:
            planner, options, replan_every = CONFIGS[config]
            res = plan(scenario, planner, **options)
            for estimator, runs in (("snapshot", args.runs), ("isam2", args.isam2_runs)):
                if replan_every is not None:
                    runs = min(runs, args.replan_runs)
                ex = None
                t0 = time.perf_counter()
                if res.success and runs > 0:
                    ex = execute(
                        scenario,
                        res,
                        runs=runs,
                        seed=args.seed,
                        estimator=estimator,
                        odometry_sigma=0.1,
                        controller=args.controller,
                        workers=args.workers,
                        replan_every=replan_every,  # replans use the plan's planner and options
                    )
                rows.append(_row(case, config, estimator, runs, res, ex))
                r = rows[-1]
                print(
                    f"case {case} {config:<17} {estimator:<8} "
                    + (
                        f"safe {r['safe_mean']:.2f} coll {r['collisions_mean']:.1f} "
                        f"intr {r['intrusions_mean']:.1f} LC {r['lc_violating_fraction_mean']:.3f} "
                        f"({time.perf_counter() - t0:.0f} s)"
                        if ex is not None
                        else f"not planned: {r['reason']}"
                    ),
                    flush=True,
                )
                args.out.parent.mkdir(parents=True, exist_ok=True)
                pd.DataFrame(rows).to_csv(args.out, index=False)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
