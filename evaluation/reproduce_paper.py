"""Reproduce the paper's Table I with the public Python API, step by step.

For each of the paper's five cases and each registered planner: plan (with the planner's
defaults), verify the plan independently against the planner's motion model, and run Monte
Carlo localization; print one row per (case, planner). This is what ``lcgp reproduce`` does
(``lcgp_gtsam.report.paper_reproduction.reproduce`` also writes the files, the paper's
numbers beside ours, the trade-off study and the figures).

Run from any folder:  python evaluation/reproduce_paper.py [--trials 20] [--workers 1]
  [--paper-rules]
"""

from __future__ import annotations

import argparse

from lcgp_gtsam import check_trajectories, evaluate, load_scenario, plan
from lcgp_gtsam.model.bundled import PAPER_CASES
from lcgp_gtsam.planning import planners


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument(
        "--paper-rules",
        action="store_true",
        help="the paper's rules (file order, unconstrained anchors) instead of the defaults",
    )
    args = parser.parse_args()
    rules = "paper" if args.paper_rules else "default"

    print(
        f"{'scenario':<30} {'planner':<16} {'time s':>7} {'ord':>3} {'ALE m':>7} "
        f"{'MLE m [95% CI]':>22} {'AD m':>7} {'LC viol':>7}"
    )
    for case in PAPER_CASES:
        scenario = load_scenario(f"case{case}")  # the bundled file of the paper's case
        for name, spec in planners().items():
            # defaults: order "auto" (localizable_order) for the prioritized planners, anchors
            # held back ("auto") for LCGP; rules="paper" gives the paper's settings instead
            result = plan(scenario, name, rules=rules)
            report = check_trajectories(scenario, result.trajectories, spec.motion)
            line = (
                f"{scenario.name:<30} {name:<16} {result.timing['total']:>7.2f} "
                f"{result.orderings_tried:>3}"
            )
            if not result.success:
                print(f"{line}  failed: {(result.reason or '')[:60]}")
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
