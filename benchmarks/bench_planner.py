"""Benchmark: planning time of every planner on the paper's five cases and the scaling family.

Targets (issue 4): LCGP plans all five cases, the time of the five together (roadmap and all
orderings included) at most 3 s on a 2-core machine, and 100 robots in under 60 s.
Run: python evaluation/bench_planner.py [--planners lcgp,astar,rrt,potential-field] [--scale]
  [--scale-only] [--order file|auto] [--anchor-release 0|auto|K] [--scale-anchor-release K]
Defaults are the paper's rules (file order, unconstrained anchors); ``--order auto
--anchor-release auto`` are LCGP's documented heuristics (planning.prioritized.resolve_order,
planning.graph), printed in the header so results are reported with the settings used.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lcgp_gtsam.model.schema import load_scenario
from lcgp_gtsam.planning import plan
from lcgp_gtsam.verify import check_trajectories

DATA = Path(__file__).resolve().parent.parent / "data" / "scenarios"
CASES = sorted(DATA.glob("case*.yaml"))
SCALE = [DATA / f"scale-{n}robots.yaml" for n in (20, 50, 100)]


SCALE_ROWS: list[tuple[int, str, float]] = []


def run(
    paths: list[Path],
    planners: list[str],
    options: dict | None = None,
    repeat: int = 1,
    rows: list[tuple[int, str, float]] | None = None,
) -> dict[str, float]:
    """One row per (scenario, planner); times are the best of ``repeat`` identical runs
    (planning is deterministic, so only the timing differs between repeats)."""
    print(
        f"{'scenario':<30} {'planner':<16} {'ok':<3} {'order':>5} {'steps':>5} "
        f"{'roadmap s':>9} {'search s':>9} {'total s':>8} {'AD m':>7} {'LC viol':>7}"
    )
    totals: dict[str, float] = {}
    for path in paths:
        scn = load_scenario(path)
        for name in planners:
            opts = dict(options or {})
            if name != "lcgp":
                opts.pop("anchor_release", None)
            runs = [plan(scn, name, **opts) for _ in range(max(1, repeat))]
            res = min(runs, key=lambda r: r.timing["total"])
            motion = "roadmap" if name in ("lcgp", "astar") else "continuous"
            rep = check_trajectories(scn, res.trajectories, motion)
            t = res.timing
            totals[name] = totals.get(name, 0.0) + t["total"]
            if rows is not None:
                rows.append((len(scn.robots), name, t["total"]))
            print(
                f"{scn.name:<30} {name:<16} {'yes' if res.success else 'NO':<3} "
                f"{res.orderings_tried:>5} {res.num_timesteps - 1:>5} {t['roadmap']:>9.3f} "
                f"{t['search']:>9.3f} {t['total']:>8.3f} {res.path_lengths().mean():>7.2f} "
                f"{rep.lc_violating_timesteps:>7}"
            )
    return totals


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--planners", default="lcgp,astar,rrt,potential-field")
    parser.add_argument("--scale", action="store_true", help="also the 20/50/100-robot family")
    parser.add_argument("--order", default="file", help="file (paper) or auto")
    parser.add_argument("--anchor-release", default="0", help="LCGP: 0 (paper), auto or K")
    parser.add_argument("--repeat", type=int, default=1, help="best of N runs per row")
    parser.add_argument("--scale-only", action="store_true", help="only the scaling family")
    parser.add_argument(
        "--scale-anchor-release",
        default=None,
        help="LCGP anchor release for the scaling family (default: as above)",
    )
    args = parser.parse_args()
    planners = [p.strip() for p in args.planners.split(",") if p.strip()]
    release = parse_release(args.anchor_release)
    options = {"order": args.order, "anchor_release": release}
    print(f"settings: order={args.order} anchor_release={args.anchor_release} (lcgp)")
    if not args.scale_only:
        totals = run(CASES, planners, options, args.repeat)
        print()
        for name, total in totals.items():
            extra = f"  (target 3 s: {total / 3.0:.2f}x)" if name == "lcgp" else ""
            print(f"five cases, {name:<16} {total:8.3f} s{extra}")
    if args.scale or args.scale_only:
        scale_release = args.scale_anchor_release or args.anchor_release
        print(f"\nscaling family: order={args.order} anchor_release={scale_release} (lcgp)")
        run(
            SCALE,
            [p for p in planners if p in ("lcgp", "astar")],
            {**options, "anchor_release": parse_release(scale_release)},
            rows=SCALE_ROWS,
        )
        previous: dict[str, tuple[int, float]] = {}
        for n, name, seconds in sorted(SCALE_ROWS, key=lambda row: (row[1], row[0])):
            last = previous.get(name)
            ratio = f"  ({seconds / last[1]:.1f}x the {last[0]}-robot time)" if last else ""
            target = f"  (target 60 s: {seconds / 60:.2f}x)" if n == 100 else ""
            print(f"{n:>4} robots, {name:<8} {seconds:8.2f} s{ratio}{target}")
            previous[name] = (n, seconds)


def parse_release(value: str) -> int | str:
    return value if value == "auto" else int(value)


if __name__ == "__main__":
    main()
