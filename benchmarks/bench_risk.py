"""Benchmark: risk-bounded planning (``--risk``) against plain LCGP and A* on the paper cases.

Target: planning with ``risk=0.01`` takes at most 3 x plain LCGP's time, with a mean path length
at most 1.15 x A*'s. Per case it prints plain LCGP's planning time and A*'s mean path length,
then LCGP with ``risk=DELTA`` for each executing team (``--teams``; docs/risk.md): the snapshot
estimator with the waypoint controller (the default), the snapshot estimator with the tracking
controller at its best gain, and iSAM2 (odometry 0.1 m) with the waypoint controller. Columns:
success, time, time / plain LCGP, mean path length / A*'s, the certified bound of the plan
returned, or of the best plan found when none was certified within delta, the searches' k (x:
the search failed), and where it does not plan, why. ``floor``
is the goal configuration's own bound at the motion noise alone: above delta no plan exists.
A small open scenario (``crossing``: two robots past a block) is timed too.

Run: python benchmarks/bench_risk.py [--risk 0.01] [--cases 1,2,3,4,5,crossing] [--min]
``--min`` also runs ``risk="min"`` (no distance budget) per case and team: slow.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from typing import Any

from lcgp_gtsam.model.scenario import Scenario, load_scenario
from lcgp_gtsam.model.world import World
from lcgp_gtsam.planning import plan
from lcgp_gtsam.planning.risk import point_clearance
from lcgp_gtsam.planning.risk_certificate import goal_floor_events


def crossing() -> Scenario:
    def box(x0: float, y0: float, x1: float, y1: float) -> dict:
        return {"polygon": {"points": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]}}

    return Scenario.from_dict(
        {
            "name": "crossing",
            "bounds": {"x": [0, 20], "y": [0, 10]},
            "robots": [
                {"name": "a0", "start": [2, 2], "goal": [2, 2], "anchor": True},
                {"name": "a1", "start": [2, 8], "goal": [2, 8], "anchor": True},
                {"name": "a2", "start": [18, 5], "goal": [18, 5], "anchor": True},
                {"name": "n0", "start": [5, 3], "goal": [15, 7]},
                {"name": "n1", "start": [5, 7], "goal": [15, 3]},
            ],
            "obstacles": [box(9, 3.5, 11, 6.5)],
            "sensing_radius": 20.0,
            "constraints": {"e_bound": 1.0},
            "roadmap": {"samples": 400, "max_edge": 2.0, "neighbors": 8},
        }
    )


def goal_floor(scn: Scenario, motion_noise: float) -> float:
    """The goal configuration's own events at the motion noise alone (``planning.feasibility``)."""
    clear = point_clearance(World.from_scenario(scn), scn.goals)
    return sum(e[2] for e in goal_floor_events(scn, scn.goals, clear, motion_noise))


TEAMS: dict[str, dict[str, Any]] = {
    "snapshot": {},
    "tracking": {"controller": "tracking"},
    "isam2": {"risk_estimator": "isam2", "odometry_sigma": 0.1},
}


def short(text: str | None, width: int = 1500) -> str:
    text = text or ""
    return text if len(text) <= width else text[: width - 3] + "..."


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--risk", type=float, default=0.01)
    ap.add_argument("--cases", default="1,2,3,4,5,crossing")
    ap.add_argument("--teams", default=",".join(TEAMS))
    ap.add_argument("--min", action="store_true", help="also run risk='min' per case and team")
    args = ap.parse_args()
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    print(f"machine: {platform.node()} ({os.cpu_count()} CPUs), load before {load}")
    print(f"risk {args.risk}, other options at their defaults")
    print(
        f"{'case':<9} {'team':<9} {'lcgp s':>7} {'astar AD':>8} {'ok':>5} {'risk s':>7} "
        f"{'ratio':>6} {'AD/A*':>6} {'bound':>9} {'floor':>9}  k tried"
    )
    names = [c.strip() for c in args.cases.split(",")]
    scenarios = [crossing() if c == "crossing" else load_scenario(f"case{c}") for c in names]
    for label, scn in zip(names, scenarios, strict=True):
        plain = plan(scn, "lcgp")
        astar = plan(scn, "astar")
        ad_ref = float(astar.path_lengths().mean())
        floor = goal_floor(scn, 0.05)
        for team in args.teams.split(","):
            opts: dict[str, Any] = {"risk": args.risk, **TEAMS[team]}
            res = plan(scn, "lcgp", **opts)
            ratio = res.timing["total"] / plain.timing["total"]
            ad = f"{res.path_lengths().mean() / ad_ref:.3f}" if res.success else "-"
            info = res.info.get("risk", {})
            cert = info.get("certificate", {}).get("bound", info.get("best_bound"))
            ks = ", ".join(
                f"{a['k']:.2f}{'' if a['success'] else 'x'}" for a in info.get("attempts", [])
            )
            print(
                f"{label:<9} {team:<9} {plain.timing['total']:>7.2f} {ad_ref:>8.2f} "
                f"{res.success!s:>5} {res.timing['total']:>7.2f} {ratio:>6.2f} {ad:>6} "
                f"{'-' if cert is None else f'{cert:.3g}':>9} {floor:>9.3g}  {ks}"
            )
            if not res.success:
                print(f"  why not: {short(res.reason)}")
            if args.min:
                t0 = time.perf_counter()
                mr = plan(scn, "lcgp", **{**opts, "risk": "min"}, distance_budget=None)
                mi = mr.info["min_risk"]
                print(
                    f"  risk min: {mr.success}, delta {mi['delta_reached']}, "
                    f"{len(mi['attempts'])} attempts, {mi['stop_reason']}, "
                    f"{time.perf_counter() - t0:.1f} s"
                    + (f", AD/A* {mr.path_lengths().mean() / ad_ref:.3f}" if mr.success else "")
                )
    print(f"load after {', '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
