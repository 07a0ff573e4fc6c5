"""``lcgp check``: independently verify a plan directory (geometry, collisions, the LC).

A failed plan (plan.json ``success: false``) is PARTIAL: only the robots it planned are checked
(the others wait at their starts and are listed apart), and the exit code is 1 whatever the
check finds, since a partial plan is not a plan.

The motion model to check against (``--motion auto``) is the one the plan's planner declares
in the registry (``PlannerSpec.motion``), so a third-party planner's plans are checked right.
"""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING, Literal

from lcgp_gtsam.cli.main import command

if TYPE_CHECKING:
    import numpy as np


def _check_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("plan_dir", help="plan directory (scenario.yaml + trajectories.csv)")
    p.add_argument(
        "--motion",
        choices=["auto", "roadmap", "continuous"],
        default="auto",
        help="roadmap: every step must be a roadmap edge or a wait; continuous: any "
        "collision-free straight segment; auto (default): the motion model of plan.json's "
        "planner (roadmap without a plan.json, continuous for a planner not installed)",
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")


def plan_motion(planner: str | None) -> Literal["roadmap", "continuous"]:
    """The motion model of the planner that wrote a plan (``None``: no plan.json)."""
    from lcgp_gtsam.planning.registry import planners

    spec = planners().get(planner or "lcgp")
    return spec.motion if spec is not None else "continuous"


@command("check", "independently verify a plan directory (geometry, collisions, LC)", _check_args)
def cmd_check(args: argparse.Namespace) -> int:
    from lcgp_gtsam.io.plan_dir import load_plan_dir
    from lcgp_gtsam.planning.trajectory_check import check_trajectories

    scn, traj, meta = load_plan_dir(args.plan_dir)
    motion: Literal["roadmap", "continuous"]
    if args.motion == "auto":
        motion = plan_motion(meta.get("planner"))
    else:
        motion = "roadmap" if args.motion == "roadmap" else "continuous"
    planned = planned_mask(meta, scn.robot_names)
    rep = check_trajectories(scn, traj, motion, planned)
    failed = meta.get("success") is False
    if args.json:
        print(
            json.dumps(
                {
                    "scenario": rep.scenario,
                    "motion": rep.motion,
                    "plan_success": not failed,
                    "partial": rep.partial,
                    "unplanned": list(rep.unplanned),
                    "timesteps": rep.timesteps,
                    "geometry_ok": rep.geometry_ok,
                    "lc_violating_timesteps": rep.lc_violating_timesteps,
                    "violating_timesteps": rep.violating_timesteps,
                    "counts": rep.counts,
                    "speed_use": rep.speed_use,
                    "accel_use": rep.accel_use,
                    "violations": [str(v) for v in rep.violations],
                },
                indent=2,
            )
        )
    else:
        if failed and not rep.partial:  # every robot moved, yet the planner reported failure
            print(f"FAILED plan (plan.json: success false): {meta.get('reason')}")
        print(rep.text())
        for why in meta.get("infeasible") or []:
            print(f"  proven infeasible: {why.get('evidence')}")
    return 0 if rep.ok and not failed else 1


def planned_mask(meta: dict, names: list[str]) -> np.ndarray | None:
    """Which robots a failed plan planned (plan.json's ``robots[].planned``); None: all."""
    import numpy as np

    if meta.get("success") is not False:
        return None
    flags = {r.get("name"): bool(r.get("planned", True)) for r in meta.get("robots", [])}
    return np.array([flags.get(n, True) for n in names], dtype=bool)
