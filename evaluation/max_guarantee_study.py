"""Maximal-guarantee study: LCGP at the largest E bound within a distance budget, paper cases.

For each of the five paper cases this script plans

* LCGP at the paper's bound (beta = 0.25),
* LCGP at the maximal bound within a distance budget of 1.05 and of 1.10 times A*'s mean
  path length (``plan(..., e_bound="max", distance_budget=...)``),
* prioritized A*, RRT and the potential field,
* LCGP at a short sweep of fixed bounds (the trade-off curve),

checks every plan with the independent checker against the paper's bound, evaluates every
successful plan with Monte Carlo MAP localization and writes

    OUT/max_guarantee.csv              one row per case and variant
    OUT/max_guarantee_case{k}.png      MLE against mean distance, per case
    OUT/settings.json                  the settings of the run

The folder is written atomically: a temporary folder renamed at the end. It also prints the
total planning time at the paper's bound and at the maximal bound (budget 1.10), and their ratio.

    python evaluation/max_guarantee_study.py --out results/max_guarantee --trials 100 --workers 2
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from lcgp_gtsam import check_trajectories, evaluate, load_scenario, plan
from lcgp_gtsam.planning import get_planner

CASES = ("case1", "case2", "case3", "case4", "case5")
PAPER_BOUND = 0.25
BUDGETS = (1.05, 1.10)
SWEEP = (0.0, 0.5, 1.0)

COLUMNS = [
    "case",
    "variant",
    "planner",
    "success",
    "bound",
    "stop_reason",
    "attempts",
    "planning_time_s",
    "ad_mean",
    "ale_mean",
    "ale_ci95_low",
    "ale_ci95_high",
    "mle_mean",
    "mle_ci95_low",
    "mle_ci95_high",
    "availability_mean",
    "availability_ci95_low",
    "availability_ci95_high",
    "unlocalizable_timesteps",
    "lc_violating_timesteps",
]


def variants() -> list[tuple[str, str, dict[str, Any]]]:
    """(variant name, planner, options) of every plan made per case."""
    out: list[tuple[str, str, dict[str, Any]]] = [("lcgp@0.25", "lcgp", {})]
    out += [
        (f"lcgp max@{b:.2f}", "lcgp", {"e_bound": "max", "distance_budget": b}) for b in BUDGETS
    ]
    out += [("astar", "astar", {}), ("rrt", "rrt", {}), ("potential-field", "potential-field", {})]
    out += [(f"lcgp@{b:g}", "lcgp", {"e_bound": b}) for b in SWEEP]
    return out


def run_case(name: str, trials: int, workers: int) -> list[dict[str, Any]]:
    """Plan, check and evaluate every variant of one case; one row per variant."""
    scenario = load_scenario(name)
    rows = []
    for variant, planner, options in variants():
        t0 = time.perf_counter()
        result = plan(scenario, planner, **options)
        elapsed = time.perf_counter() - t0
        searched = result.info.get("max_guarantee")
        row: dict[str, Any] = {
            "case": name,
            "variant": variant,
            "planner": planner,
            "success": result.success,
            "bound": result.scenario.constraints.e_bound if planner == "lcgp" else None,
            "stop_reason": searched["stop_reason"] if searched else None,
            "attempts": len(searched["attempts"]) if searched else None,
            "planning_time_s": round(elapsed, 4),
        }
        if result.success:
            motion = get_planner(planner).motion
            # every variant is checked against the paper's bound, for a like-for-like count
            report = check_trajectories(scenario, result.trajectories, motion)
            ev = evaluate(scenario, result.trajectories, trials=trials, seed=0, workers=workers)
            s = ev.summary
            row.update(
                ad_mean=round(float(result.path_lengths().mean()), 3),
                ale_mean=s["ale"]["mean"],
                ale_ci95_low=s["ale"]["ci95_low"],
                ale_ci95_high=s["ale"]["ci95_high"],
                mle_mean=s["mle"]["mean"],
                mle_ci95_low=s["mle"]["ci95_low"],
                mle_ci95_high=s["mle"]["ci95_high"],
                availability_mean=s["availability"]["mean"],
                availability_ci95_low=s["availability"]["ci95_low"],
                availability_ci95_high=s["availability"]["ci95_high"],
                unlocalizable_timesteps=s["unlocalizable_timesteps"],
                lc_violating_timesteps=report.lc_violating_timesteps,
            )
        print(
            f"{name:6s} {variant:16s} success={result.success!s:5s} bound={row['bound']} "
            f"time={elapsed:.2f}s AD={row.get('ad_mean')} MLE={row.get('mle_mean')}"
        )
        rows.append(row)
    return rows


def figure(rows: list[dict[str, Any]], path: Path) -> None:
    """MLE (with 95% CI) against mean distance: every planner a point, the LCGP sweep a curve."""
    ok = [r for r in rows if r["success"]]
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    lcgp = sorted((r for r in ok if r["planner"] == "lcgp"), key=lambda r: r["bound"] or 0.0)
    if lcgp:
        ax.plot(
            [r["ad_mean"] for r in lcgp],
            [r["mle_mean"] for r in lcgp],
            "-",
            color="0.6",
            label="LCGP, bound increasing",
        )
    for r in ok:
        err = [[r["mle_mean"] - r["mle_ci95_low"]], [r["mle_ci95_high"] - r["mle_mean"]]]
        label = r["variant"] + (f" (beta {r['bound']:.3g})" if r["planner"] == "lcgp" else "")
        ax.errorbar([r["ad_mean"]], [r["mle_mean"]], yerr=err, fmt="o", capsize=3, label=label)
    ax.set_xlabel("mean distance AD (m)")
    ax.set_ylabel("MLE (m), mean and 95% CI")
    ax.set_title(f"{rows[0]['case']}: localization error against path length")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run_study(args: argparse.Namespace, tmp: Path) -> str:
    """Every case into ``tmp``: figures, the CSV and settings.json; returns the timing lines."""
    rows: list[dict[str, Any]] = []
    for name in args.cases.split(","):
        case_rows = run_case(name.strip(), args.trials, args.workers)
        figure(case_rows, tmp / f"max_guarantee_{name.strip()}.png")
        rows += case_rows

    with open(tmp / "max_guarantee.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)

    paper = sum(r["planning_time_s"] for r in rows if r["variant"] == "lcgp@0.25")
    maximal = sum(r["planning_time_s"] for r in rows if r["variant"] == "lcgp max@1.10")
    settings = {
        "cases": args.cases.split(","),
        "trials": args.trials,
        "workers": args.workers,
        "seed": 0,
        "paper_bound": PAPER_BOUND,
        "budgets": list(BUDGETS),
        "sweep": list(SWEEP),
        "planning_time_paper_s": round(paper, 3),
        "planning_time_max_1.10_s": round(maximal, 3),
    }
    (tmp / "settings.json").write_text(json.dumps(settings, indent=2) + "\n")
    return (
        f"planning time at the paper's bound, all cases: {paper:.2f} s\n"
        f"planning time at the maximal bound (budget 1.10), all cases: {maximal:.2f} s\n"
        f"ratio: {maximal / paper:.1f}x"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/max_guarantee", help="output folder")
    parser.add_argument("--trials", type=int, default=100, help="Monte Carlo trials per plan")
    parser.add_argument("--workers", type=int, default=1, help="local worker processes")
    parser.add_argument("--cases", default=",".join(CASES), help="comma-separated case names")
    args = parser.parse_args()

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=out.name + ".", dir=out.parent))
    try:
        summary = run_study(args, tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)  # leave no half-written folder behind
        raise
    print(summary)
    if out.exists():
        shutil.rmtree(out)
    tmp.rename(out)
    print(f"wrote {out}/")


if __name__ == "__main__":
    main()
