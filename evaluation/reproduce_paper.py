"""Reproduce the paper's Table I with the public Python API, step by step.

For each of the paper's five cases and each planner: plan, verify the plan independently,
and run Monte Carlo localization; print one row per (case, planner). This is what
``lcgp reproduce`` does (``lcgp_gtsam.report.reproduce.reproduce`` also writes the files,
the paper's numbers beside ours, the trade-off sweep and the figures).

Run from the repository root:  python evaluation/reproduce_paper.py [--trials 20] [--workers 1]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lcgp_gtsam import check_trajectories, evaluate, load_scenario, plan

CASES = sorted((Path(__file__).resolve().parent.parent / "data" / "scenarios").glob("case*.yaml"))
PLANNERS = ("lcgp", "astar", "rrt", "potential-field")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args()

    print(
        f"{'scenario':<30} {'planner':<16} {'time s':>7} {'ord':>3} {'ALE m':>7} "
        f"{'MLE m [95% CI]':>22} {'AD m':>7} {'LC viol':>7}"
    )
    for path in CASES:
        scenario = load_scenario(path)
        for planner in PLANNERS:
            options = {"order": "auto"}
            if planner == "lcgp":
                options["anchor_release"] = "auto"  # anchors wait for the network to form
            if planner == "potential-field":
                options = {}
            result = plan(scenario, planner, **options)
            motion = "roadmap" if planner in ("lcgp", "astar") else "continuous"
            report = check_trajectories(scenario, result.trajectories, motion)
            line = (
                f"{scenario.name:<30} {planner:<16} {result.timing['total']:>7.2f} "
                f"{result.orderings_tried:>3}"
            )
            if not result.success:
                print(f"{line}  failed: {result.reason[:60]}")
                continue
            ev = evaluate(
                scenario, result.trajectories, trials=args.trials, seed=0, workers=args.workers
            )
            mle = ev.summary["mle"]
            print(
                f"{line} {ev.summary['ale']['mean']:>7.3f} {mle['mean']:>8.3f} "
                f"[{mle['ci95_low']:.3f}, {mle['ci95_high']:.3f}] "
                f"{result.path_lengths().mean():>7.2f} {report.lc_violating_timesteps:>7}"
            )


if __name__ == "__main__":
    main()
