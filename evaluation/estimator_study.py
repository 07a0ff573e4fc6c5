"""Does the localizability constraint still matter once odometry is fused? Estimator study.

For each of the five paper cases this script plans with LCGP, prioritized A* and RRT (the
defaults of ``plan``), and evaluates every successful plan with Monte Carlo localization by
three estimators on the same noisy ranges (trial k of every estimator draws the same ranges):

* ``snapshot``: per-timestep MAP from the ranges alone (the paper's evaluation);
* ``smoothing``: the whole team trajectory in one GTSAM graph with simulated odometry
  (batch Levenberg-Marquardt);
* ``isam2``: the same graph solved online with ISAM2, the estimate at t being the filtered one.

It prints a markdown table (MLE and availability per case, planner and estimator) and writes

    OUT/estimator_study.csv     one row per case, planner and estimator
    OUT/settings.json           the settings of the run

atomically (a temporary folder renamed at the end).

    python evaluation/estimator_study.py --out results/estimator_study --trials 20 --workers 2
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from lcgp_gtsam import __version__, evaluate, load_scenario, plan

CASES = ("case1", "case2", "case3", "case4", "case5")
PLANNERS = ("lcgp", "astar", "rrt")
ESTIMATORS = ("snapshot", "smoothing", "isam2")

COLUMNS = [
    "case",
    "planner",
    "estimator",
    "success",
    "timesteps",
    "lc_violating_timesteps",
    "trials",
    "ale_mean",
    "mle_mean",
    "mle_ci95_low",
    "mle_ci95_high",
    "availability_mean",
    "unlocalizable_timesteps",
    "elapsed_s",
]


def _row(case: str, planner: str, estimator: str, ev: Any, elapsed: float) -> dict[str, Any]:
    s = ev.summary
    return {
        "case": case,
        "planner": planner,
        "estimator": estimator,
        "success": True,
        "timesteps": s["timesteps"],
        "lc_violating_timesteps": s["lc_violating_timesteps"],
        "trials": s["trials"],
        "ale_mean": s["ale"]["mean"],
        "mle_mean": s["mle"]["mean"],
        "mle_ci95_low": s["mle"]["ci95_low"],
        "mle_ci95_high": s["mle"]["ci95_high"],
        "availability_mean": s["availability"]["mean"],
        "unlocalizable_timesteps": s["unlocalizable_timesteps"],
        "elapsed_s": round(elapsed, 2),
    }


def _cell(rows: list[dict[str, Any]], case: str, planner: str, estimator: str) -> str:
    for r in rows:
        if (r["case"], r["planner"], r["estimator"]) == (case, planner, estimator):
            if not r["success"]:
                return "plan failed"
            mle = r["mle_mean"]
            mle_text = "n/a" if not math.isfinite(mle) else f"{mle:.2f}"
            return f"{mle_text} / {100 * r['availability_mean']:.0f}%"
    return ""


def markdown_table(rows: list[dict[str, Any]], estimators: tuple[str, ...]) -> str:
    """MLE (m) / availability per case and planner (rows) and estimator (columns)."""
    head = "| case | planner | LC-violating timesteps | " + " | ".join(estimators) + " |"
    lines = [head, "|" + "---|" * (3 + len(estimators))]
    for case in CASES:
        for planner in PLANNERS:
            first = next((r for r in rows if r["case"] == case and r["planner"] == planner), None)
            if first is None:
                continue
            lc = first["lc_violating_timesteps"] if first["success"] else ""
            cells = [_cell(rows, case, planner, e) for e in estimators]
            lines.append(f"| {case} | {planner} | {lc} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="output folder (replaced atomically)")
    ap.add_argument("--trials", type=int, default=20, help="Monte Carlo trials (default 20)")
    ap.add_argument(
        "--isam2-trials",
        type=int,
        default=None,
        help="trials of the isam2 estimator (default: --trials; ISAM2 is the slowest)",
    )
    ap.add_argument("--workers", type=int, default=1, help="local worker processes")
    ap.add_argument("--seed", type=int, default=0, help="Monte Carlo seed (default 0)")
    ap.add_argument(
        "--odometry-sigma", type=float, default=0.1, help="odometry std (m) per axis per step"
    )
    ap.add_argument("--cases", nargs="*", default=list(CASES), help="subset of the cases")
    ap.add_argument(
        "--estimators", nargs="*", default=list(ESTIMATORS), help="subset of the estimators"
    )
    args = ap.parse_args(argv)
    estimators = tuple(e for e in ESTIMATORS if e in args.estimators)
    rows: list[dict[str, Any]] = []
    began = time.perf_counter()
    for case in args.cases:
        scenario = load_scenario(case)
        for planner in PLANNERS:
            result = plan(scenario, planner=planner)
            if not result.success:
                for estimator in estimators:
                    rows.append(
                        {c: "" for c in COLUMNS}
                        | {"case": case, "planner": planner, "estimator": estimator}
                        | {"success": False}
                    )
                print(f"{case} {planner}: plan failed", file=sys.stderr)
                continue
            for estimator in estimators:
                trials = args.trials
                if estimator == "isam2" and args.isam2_trials is not None:
                    trials = args.isam2_trials
                t0 = time.perf_counter()
                ev = evaluate(
                    scenario,
                    result.trajectories,
                    trials=trials,
                    seed=args.seed,
                    workers=args.workers,
                    estimator=estimator,
                    odometry_sigma=args.odometry_sigma,
                )
                rows.append(_row(case, planner, estimator, ev, time.perf_counter() - t0))
                print(
                    f"{case} {planner} {estimator}: MLE {ev.mle:.3f} m, "
                    f"availability {ev.availability:.3f} ({time.perf_counter() - t0:.1f} s)",
                    file=sys.stderr,
                )
    table = markdown_table(rows, estimators)
    print(table)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        with open(tmp / "estimator_study.csv", "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=COLUMNS)
            writer.writeheader()
            writer.writerows(rows)
        settings = {
            "cases": list(args.cases),
            "planners": list(PLANNERS),
            "estimators": list(estimators),
            "trials": args.trials,
            "isam2_trials": args.isam2_trials or args.trials,
            "seed": args.seed,
            "odometry_sigma": args.odometry_sigma,
            "lcgp_gtsam_version": __version__,
            "elapsed_s": round(time.perf_counter() - began, 1),
        }
        (tmp / "settings.json").write_text(json.dumps(settings, indent=2) + "\n")
        (tmp / "table.md").write_text(table + "\n")
        if out.exists():
            shutil.rmtree(out)
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
