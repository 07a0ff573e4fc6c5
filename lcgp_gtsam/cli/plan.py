"""``lcgp plan`` and ``lcgp check``: plan a scenario into a plan directory, verify one."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from lcgp_gtsam.cli.main import command
from lcgp_gtsam.errors import InputError

GRAPH_PLANNERS = ("lcgp", "astar")


def _plan_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument(
        "--planner", default="lcgp", help="lcgp (default), astar, rrt or potential-field"
    )
    p.add_argument("--out", required=True, help="plan directory to write")
    p.add_argument(
        "--max-orderings",
        type=int,
        default=10,
        help="prioritized planners: planning orders to try (default 10)",
    )
    p.add_argument(
        "--order",
        help="comma-separated robot names, or 'file' (default) or 'auto' "
        "(localizable_order); anchors always go first",
    )
    p.add_argument(
        "--anchor-release",
        default="0",
        help="lcgp: hold anchors at their start for k timesteps, or 'auto' "
        "(default 0: the paper's unconstrained anchors)",
    )
    p.add_argument(
        "--search",
        choices=("sweep", "sipp"),
        help="lcgp/astar: the (node, t) search, a vectorized time sweep or SIPP "
        "(defaults: sweep for lcgp, sipp for astar; the same optimal costs)",
    )
    p.add_argument("--seed", type=int, help="seed (default: the scenario's)")


@command(
    "plan", "plan trajectories and write DIR/{trajectories.csv,plan.json,scenario.yaml}", _plan_args
)
def cmd_plan(args: argparse.Namespace) -> int:
    from lcgp_gtsam.io.plan_dir import write_plan
    from lcgp_gtsam.model.schema import load_scenario
    from lcgp_gtsam.planning import plan

    scn = load_scenario(args.scenario)
    if args.max_orderings < 1:
        raise InputError("--max-orderings", f"must be at least 1, got {args.max_orderings}")
    options: dict = {"max_orderings": args.max_orderings}
    if args.seed is not None:
        options["seed"] = args.seed
    if args.anchor_release != "0":
        if args.planner != "lcgp":
            raise InputError("--anchor-release", "applies to --planner lcgp only")
        release = args.anchor_release
        if release != "auto":
            try:
                release = int(release)
            except ValueError:
                raise InputError(
                    "--anchor-release", f"expected an integer or 'auto', got {release!r}"
                ) from None
            if release < 0:
                raise InputError("--anchor-release", f"must be at least 0, got {release}")
        options["anchor_release"] = release
    if args.search is not None:
        if args.planner not in ("lcgp", "astar"):
            raise InputError("--search", "applies to --planner lcgp or astar only")
        options["search"] = args.search
    if args.order in ("file", "auto"):
        options["order"] = args.order
    elif args.order:
        names = [n.strip() for n in args.order.split(",") if n.strip()]
        unknown = [n for n in names if n not in scn.robot_names]
        if unknown or sorted(names) != sorted(scn.robot_names):
            raise InputError(
                "--order",
                f"must list every robot of {scn.name} exactly once"
                + (f" (unknown: {', '.join(unknown)})" if unknown else ""),
            )
        options["order"] = names
    result = plan(scn, args.planner, **options)
    out = write_plan(args.out, result, Path(args.scenario).read_text())
    print(result.summary())
    if result.success:
        lam = result.lambda_min
        if lam is not None and len(lam):
            print(
                f"min lambda_min {float(lam.min()):.4f} (bound "
                f"{scn.constraints.e_bound}); wrote {out}/"
            )
        return 0
    print(f"wrote the partial plan to {out}/")
    return 1


def _check_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("plan_dir", help="plan directory (scenario.yaml + trajectories.csv)")
    p.add_argument(
        "--motion",
        choices=["auto", "roadmap", "continuous"],
        default="auto",
        help="roadmap: every step must be a roadmap edge or a wait; continuous: "
        "any collision-free straight segment; auto: from plan.json's planner",
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")


@command("check", "independently verify a plan directory (geometry, collisions, LC)", _check_args)
def cmd_check(args: argparse.Namespace) -> int:
    from lcgp_gtsam.io.plan_dir import load_plan_dir
    from lcgp_gtsam.verify import check_trajectories

    scn, traj, meta = load_plan_dir(args.plan_dir)
    motion = args.motion
    if motion == "auto":
        motion = "roadmap" if meta.get("planner", "lcgp") in GRAPH_PLANNERS else "continuous"
    rep = check_trajectories(scn, traj, motion)
    if args.json:
        print(
            json.dumps(
                {
                    "scenario": rep.scenario,
                    "motion": rep.motion,
                    "timesteps": rep.timesteps,
                    "geometry_ok": rep.geometry_ok,
                    "lc_violating_timesteps": rep.lc_violating_timesteps,
                    "violating_timesteps": rep.violating_timesteps,
                    "counts": rep.counts,
                    "violations": [str(v) for v in rep.violations],
                },
                indent=2,
            )
        )
    else:
        print(rep.text())
    return 0 if rep.ok else 1
