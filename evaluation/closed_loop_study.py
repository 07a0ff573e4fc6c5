"""Closed-loop study: the five paper cases planned, then executed from the team's own estimates.

    python evaluation/closed_loop_study.py [--runs 100] [--isam2-runs 20] [--replan-runs 10]
        [--controller tracking|waypoint] [--workers 2] [--cases 1 2 3 4 5]
        [--out docs/closed_loop.csv] [--figure docs/closed_loop.png] [--figure-only]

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
controller's gain, the mean run length in timesteps, replans per run, failed replans and their
mean planning time.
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
#: The executing team's odometry (iSAM2) and motion noise, per axis per step (m).
ODOMETRY_SIGMA = 0.1
MOTION_NOISE = 0.05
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


def team(controller: str, estimator: str) -> dict[str, Any]:
    """The risk options describing the team that executes the plan (docs/risk.md): its
    controller (at the gain the planner chooses), estimator, odometry and motion noise."""
    return {
        "controller": controller,
        "risk_estimator": estimator,
        "odometry_sigma": ODOMETRY_SIGMA,
        "motion_noise": MOTION_NOISE,
    }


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
    row["replans"] = int(ex.runs["replans"].sum()) if "replans" in ex.runs else 0
    row["replans_per_run"] = float(ex.runs["replans"].mean())
    row["replans_failed"] = int(ex.runs["replans_failed"].sum())
    times = ex.replans["planning_time_s"]
    row["replan_time_s"] = round(float(times.mean()), 3) if len(times) else None
    return row


#: The figure's panels: (column prefix, axis label, scale of the values).
PANELS = (
    ("safe", "safe runs (%)", 100.0),
    ("lc_violating_fraction", "true-LC-violating timesteps (%)", 100.0),
    ("collisions", "collisions per run", 1.0),
    ("intrusions", "intrusions per run", 1.0),
)


def figure(table: pd.DataFrame, path: Path) -> None:
    """Bars of the figures of ``PANELS`` per case, one colour per configuration, one row of
    panels per estimator, with 95% CI error bars; a configuration that did not plan is
    written as "failed" at its bar."""
    from matplotlib.patches import Patch

    from lcgp_gtsam.report import style

    estimators = [e for e in ("snapshot", "isam2") if e in set(table["estimator"])]
    configs = [c for c in CONFIGS if c in set(table["config"])]
    cases = sorted(set(table["case"]))
    colors = dict(zip(configs, style.ROBOT_PALETTE, strict=False))
    fig = style.new_styled_figure(16, 3.4 * len(estimators), wide=True)
    axes = fig.subplots(len(estimators), len(PANELS), squeeze=False)
    width = 0.8 / max(1, len(configs))
    for i, estimator in enumerate(estimators):
        rows = table[table["estimator"] == estimator]
        for j, (key, label, scale) in enumerate(PANELS):
            ax = axes[i][j]
            for k, config in enumerate(configs):
                for x, case in enumerate(cases):
                    pos = x - 0.4 + (k + 0.5) * width
                    row = rows[(rows["config"] == config) & (rows["case"] == case)]
                    if row.empty:
                        continue
                    r = row.iloc[0]
                    mean = r.get(f"{key}_mean")
                    if not r["success"] or mean is None or pd.isna(mean):
                        ax.text(
                            pos,
                            0,
                            "failed",
                            rotation=90,
                            ha="center",
                            va="bottom",
                            fontsize="x-small",
                            color=colors[config],
                        )
                        continue
                    low, high = r[f"{key}_ci95_low"], r[f"{key}_ci95_high"]
                    err = [[scale * (mean - low)], [scale * (high - mean)]]
                    ax.bar(
                        pos,
                        scale * mean,
                        width,
                        color=colors[config],
                        yerr=err,
                        error_kw={"elinewidth": 0.8, "capsize": 1.5},
                    )
            ax.set_ylim(bottom=0)
            ax.set_xticks(range(len(cases)), [f"case {c}" for c in cases])
            ax.set_ylabel(label)
            runs = sorted({int(n) for n in rows["runs"] if n > 0})
            n = f"{runs[0]}-{runs[-1]}" if len(runs) > 1 else (runs[0] if runs else None)
            ax.set_title(f"{estimator}: {style.ci_label(n)}", fontsize="small")
    handles = [Patch(color=colors[c], label=c) for c in configs]
    style.legend_outside(fig, handles, where="below", ncol=len(configs))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)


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
    ap.add_argument("--figure", type=Path, default=Path("docs/closed_loop.png"))
    ap.add_argument(
        "--figure-only", action="store_true", help="draw the figure of an existing --out table"
    )
    args = ap.parse_args()
    if args.figure_only:
        figure(pd.read_csv(args.out), args.figure)
        print(f"wrote {args.figure}")
        return
    rows: list[dict] = []
    for case in args.cases:
        scenario = load_scenario(f"case{case}")
        plans: dict[tuple, Any] = {}
        for config in args.configs:
            planner, options, replan_every = CONFIGS[config]
            for estimator, runs in (("snapshot", args.runs), ("isam2", args.isam2_runs)):
                asked = dict(options)
                if "risk" in asked:  # margins for the team that executes the plan
                    asked.update(team(args.controller, estimator))
                key = (planner, tuple(sorted(asked.items())))
                if key not in plans:
                    plans[key] = plan(scenario, planner, **asked)
                res = plans[key]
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
                        odometry_sigma=ODOMETRY_SIGMA,
                        motion_noise=MOTION_NOISE,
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
    figure(pd.DataFrame(rows), args.figure)
    print(f"wrote {args.out} and {args.figure}")


if __name__ == "__main__":
    main()
