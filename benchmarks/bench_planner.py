"""Benchmark: planning time of every planner on the paper's five cases and the scaling family.

Targets: LCGP plans all five cases, the time of the five together (roadmap and all orderings
included) at most 1.5 s on a 2-core machine, and 100 robots with one ordering in under 20 s
(``benchmarks/bench_scaling.py`` adds 200 robots and the comparison with A* per team size).
Run: python benchmarks/bench_planner.py [--planners lcgp,astar,...] [--scale] [--scale-only]
  [--paper-rules] [--order file|auto] [--anchor-release 0|auto|K] [--scale-anchor-release K]
  [--time-limit S]
The planners (default: every registered one) and their defaults come from the planner
registry: order "auto" and anchor_release "auto" unless given; ``--paper-rules`` plans with the
paper's rules (file order, unconstrained anchors). The settings are printed in the header so
results are reported with the settings used. The scenarios are the bundled ones, so this runs
from any folder.
"""

from __future__ import annotations

import argparse
from typing import Any

from lcgp_gtsam.model.bundled import PAPER_CASES
from lcgp_gtsam.model.scenario import load_scenario
from lcgp_gtsam.planning import get_planner, plan, planners
from lcgp_gtsam.planning.trajectory_check import check_trajectories

CASES = [f"case{k}" for k in PAPER_CASES]
SCALE = [f"scale-{n}robots" for n in (20, 50, 100)]


SCALE_ROWS: list[tuple[int, str, float]] = []


def run(
    names: list[str],
    planner_names: list[str],
    options: dict[str, Any] | None = None,
    repeat: int = 1,
    rows: list[tuple[int, str, float]] | None = None,
) -> dict[str, float]:
    """One row per (scenario, planner); times are the best of ``repeat`` identical runs
    (planning is deterministic, so only the timing differs between repeats). Each planner
    gets the ``options`` it takes (``rules`` goes to every one)."""
    print(
        f"{'scenario':<30} {'planner':<16} {'ok':<3} {'order':>5} {'steps':>5} "
        f"{'setup s':>9} {'search s':>9} {'total s':>8} {'AD m':>7} {'LC viol':>7}"
    )
    totals: dict[str, float] = {}
    for scenario_name in names:
        scn = load_scenario(scenario_name)
        for name in planner_names:
            spec = get_planner(name, field="--planners")
            opts = {k: v for k, v in (options or {}).items() if k == "rules" or spec.has_option(k)}
            runs = [plan(scn, name, **opts) for _ in range(max(1, repeat))]
            res = min(runs, key=lambda r: r.timing["total"])
            rep = check_trajectories(scn, res.trajectories, spec.motion)
            t = res.timing
            totals[name] = totals.get(name, 0.0) + t["total"]
            if rows is not None:
                rows.append((len(scn.robots), name, t["total"]))
            print(
                f"{scn.name:<30} {name:<16} {'yes' if res.success else 'NO':<3} "
                f"{res.orderings_tried:>5} {res.num_timesteps - 1:>5} {t['setup']:>9.3f} "
                f"{t['search']:>9.3f} {t['total']:>8.3f} {res.path_lengths().mean():>7.2f} "
                f"{rep.lc_violating_timesteps:>7}"
            )
    return totals


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--planners", help="comma-separated (default: every registered planner)")
    parser.add_argument("--scale", action="store_true", help="also the 20/50/100-robot family")
    parser.add_argument(
        "--paper-rules", action="store_true", help="file order, unconstrained anchors"
    )
    parser.add_argument("--order", help="file or auto (default: the planners' own, auto)")
    parser.add_argument(
        "--anchor-release", help="LCGP: 0 (paper), auto or K (default: the planner's, auto)"
    )
    parser.add_argument("--time-limit", type=float, help="planning budget per plan() call (s)")
    parser.add_argument("--repeat", type=int, default=1, help="best of N runs per row")
    parser.add_argument("--scale-only", action="store_true", help="only the scaling family")
    parser.add_argument(
        "--scale-anchor-release",
        default=None,
        help="LCGP anchor release for the scaling family (default: as above)",
    )
    args = parser.parse_args()
    names = (
        [p.strip() for p in args.planners.split(",") if p.strip()]
        if args.planners
        else list(planners())
    )
    options: dict[str, Any] = {"rules": "paper" if args.paper_rules else "default"}
    if args.order is not None:
        options["order"] = args.order
    if args.anchor_release is not None:
        options["anchor_release"] = parse_release(args.anchor_release)
    if args.time_limit is not None:
        options["time_limit"] = args.time_limit
    lcgp = get_planner("lcgp")
    shown = {k: v for k, v in options.items() if k != "rules"}
    print(f"settings: rules={options['rules']} {shown or ''} (defaults: {lcgp.defaults()})")
    if not args.scale_only:
        totals = run(CASES, names, options, args.repeat)
        print()
        for name, total in totals.items():
            extra = f"  (target 1.5 s: {total / 1.5:.2f}x)" if name == "lcgp" else ""
            print(f"five cases, {name:<16} {total:8.3f} s{extra}")
    if args.scale or args.scale_only:
        scale_options = dict(options)
        if args.scale_anchor_release is not None:
            scale_options["anchor_release"] = parse_release(args.scale_anchor_release)
        print(f"\nscaling family: {scale_options}")
        run(
            SCALE,
            [p for p in names if get_planner(p).motion == "roadmap"],
            scale_options,
            rows=SCALE_ROWS,
        )
        previous: dict[str, tuple[int, float]] = {}
        for n, name, seconds in sorted(SCALE_ROWS, key=lambda row: (row[1], row[0])):
            last = previous.get(name)
            ratio = f"  ({seconds / last[1]:.1f}x the {last[0]}-robot time)" if last else ""
            target = f"  (target 20 s: {seconds / 20:.2f}x)" if n == 100 else ""
            print(f"{n:>4} robots, {name:<8} {seconds:8.2f} s{ratio}{target}")
            previous[name] = (n, seconds)


def parse_release(value: str) -> int | str:
    """An anchor release from the command line, parsed by LCGP's own option."""
    release: int | str = get_planner("lcgp").option("anchor_release").parse(value)
    return release


if __name__ == "__main__":
    main()
