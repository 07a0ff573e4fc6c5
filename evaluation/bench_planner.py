"""Benchmark: planning time of every planner on the paper's five cases and the scaling family.

Targets (issue 4): LCGP plans all five cases, the time of the five together (roadmap and all
orderings included) at most 3 s on a 2-core machine, and 100 robots in under 60 s.
Run: python evaluation/bench_planner.py [--planners lcgp,astar,rrt,potential-field] [--scale]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lcgp_gtsam.check import check_trajectories
from lcgp_gtsam.planning import plan
from lcgp_gtsam.scenario import load_scenario

DATA = Path(__file__).resolve().parent.parent / "data" / "scenarios"
CASES = sorted(DATA.glob("case*.yaml"))
SCALE = [DATA / f"scale-{n}robots.yaml" for n in (20, 50, 100)]


def run(paths: list[Path], planners: list[str]) -> dict[str, float]:
    print(f"{'scenario':<30} {'planner':<16} {'ok':<3} {'order':>5} {'steps':>5} "
          f"{'roadmap s':>9} {'search s':>9} {'total s':>8} {'AD m':>7} {'LC viol':>7}")
    totals: dict[str, float] = {}
    for path in paths:
        scn = load_scenario(path)
        for name in planners:
            res = plan(scn, name)
            motion = "roadmap" if name in ("lcgp", "astar") else "continuous"
            rep = check_trajectories(scn, res.trajectories, motion)
            t = res.timing
            totals[name] = totals.get(name, 0.0) + t["total"]
            print(f"{scn.name:<30} {name:<16} {'yes' if res.success else 'NO':<3} "
                  f"{res.orderings_tried:>5} {res.num_timesteps - 1:>5} {t['roadmap']:>9.3f} "
                  f"{t['search']:>9.3f} {t['total']:>8.3f} {res.path_lengths().mean():>7.2f} "
                  f"{rep.lc_violating_timesteps:>7}")
    return totals


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--planners", default="lcgp,astar,rrt,potential-field")
    parser.add_argument("--scale", action="store_true", help="also the 20/50/100-robot family")
    args = parser.parse_args()
    planners = [p.strip() for p in args.planners.split(",") if p.strip()]
    totals = run(CASES, planners)
    print()
    for name, total in totals.items():
        extra = f"  (target 3 s: {total / 3.0:.2f}x)" if name == "lcgp" else ""
        print(f"five cases, {name:<16} {total:8.3f} s{extra}")
    if args.scale:
        print()
        run(SCALE, [p for p in planners if p in ("lcgp", "astar")])


if __name__ == "__main__":
    main()
