"""``lcgp check``: independently verify a plan directory (geometry, collisions, the LC).

A failed plan (plan.json ``success: false``) is PARTIAL: only the robots it planned are checked
(the others wait at their starts and are listed apart), and the exit code is 1 whatever the
check finds, since a partial plan is not a plan.

The motion model to check against (``--motion auto``) is the one the plan's planner declares
in the registry (``PlannerSpec.motion``), so a third-party planner's plans are checked right,
and every step is bounded by that planner's own step (its ``step`` option, or the roadmap's
longest edge). plan.json's ``planner`` is trusted only when the folder's fingerprint verifies
it; otherwise the motion model is read from the trajectories themselves (roadmap when every
position is a roadmap node) and steps are bounded by the roadmap's longest edge
(:func:`lcgp_gtsam.planning.trajectory_check.motion_to_check`).
"""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING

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
        "collision-free straight segment up to the planner's step; auto (default): the motion "
        "model of the planner that made the plan, when the folder's fingerprint verifies "
        "plan.json, else roadmap if every position is a roadmap node, continuous otherwise",
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")


@command("check", "independently verify a plan directory (geometry, collisions, LC)", _check_args)
def cmd_check(args: argparse.Namespace) -> int:
    from lcgp_gtsam.io.plan_dir import fingerprint_verified, load_plan_dir
    from lcgp_gtsam.planning.trajectory_check import check_trajectories, motion_to_check

    scn, traj, meta = load_plan_dir(args.plan_dir)
    verified = fingerprint_verified(args.plan_dir, scn, meta)
    planned = planned_mask(meta, scn.robot_names)
    options = meta.get("options") if isinstance(meta.get("options"), dict) else None
    motion, max_step = motion_to_check(
        scn, traj, meta.get("planner"), options, verified=verified, planned=planned
    )
    if args.motion != "auto":
        motion = "roadmap" if args.motion == "roadmap" else "continuous"
    rep = check_trajectories(scn, traj, motion, planned, max_step=max_step)
    failed = meta.get("success") is False
    if args.json:
        print(
            json.dumps(
                {
                    "scenario": rep.scenario,
                    "motion": rep.motion,
                    "max_step": rep.max_step,
                    "planner_verified": verified,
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
        if meta and not verified:
            print(
                f"  note: plan.json's fingerprint does not match the files, so its planner "
                f"{meta.get('planner')!r} is not trusted (motion model from the trajectories)"
            )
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
