"""Benchmark: risk-bounded planning (``--risk``) against plain LCGP and A* on the paper cases.

Target: planning with ``risk=0.01`` takes at most 3 x plain LCGP's time. Per case it prints
plain LCGP's and A*'s planning time and mean path length, then LCGP with ``risk=DELTA``:
success, time, its mean path length against A*'s, and where it does not plan, why (the
margins that fail: the feasibility report or the failing robot's rejections). ``goal floor``
is the smallest delta the goal configuration admits even with the whole team's CRLB (the
least sigma any planning order can predict there) at k_1: below it no plan exists.
A small open scenario that every planner plans with margins (``crossing``: two robots past a
block) is timed too, so the time ratio is measured on searches that succeed.

Run: python benchmarks/bench_risk.py [--risk 0.01] [--pair-margin rss|sum] [--min]
``--min`` also runs ``risk="min"`` (no distance budget) per case: slow.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from typing import Any

import numpy as np
from scipy.stats import chi2

from lcgp_gtsam.estimation.predicted_covariance import block_sigma, crlb_blocks
from lcgp_gtsam.model.bundled import PAPER_CASES
from lcgp_gtsam.model.scenario import Scenario, load_scenario
from lcgp_gtsam.model.world import World
from lcgp_gtsam.planning import plan
from lcgp_gtsam.planning.risk import RiskSettings, point_clearance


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


def goal_floor(scn: Scenario, settings: RiskSettings) -> float:
    """The smallest delta whose k_1 margins the goal configuration meets (whole-team CRLB)."""
    pts, anchors, r = scn.goals, scn.anchors, scn.robot_radius
    sigma = np.where(
        anchors, 0.0, block_sigma(crlb_blocks(pts, anchors, scn.sensing_radius, scn.noise))
    )
    world = World.from_scenario(scn)
    clear = point_clearance(world, pts) - r
    k_max = math.inf
    for i in np.flatnonzero(~anchors):
        k_max = min(k_max, clear[i] / sigma[i])
    dist = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    for i in range(len(pts)):
        for j in range(i + 1, len(pts)):
            if anchors[i] and anchors[j]:
                continue
            unit = float(settings.pair_radius(1.0, sigma[i], sigma[j]))
            k_max = min(k_max, (dist[i, j] - 2 * r) / unit)
    events = settings.events(int((~anchors).sum()))
    share = float(chi2.sf(max(k_max, 0.0) ** 2, scn.dimension))
    return share * events * math.pi**2 * 4 / 6  # delta_1 = delta 6 / (4 pi^2)


def short(text: str | None, width: int = 600) -> str:
    text = text or ""
    return text if len(text) <= width else text[: width - 3] + "..."


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--risk", type=float, default=0.01)
    ap.add_argument("--pair-margin", default="rss", choices=("rss", "sum"))
    ap.add_argument("--min", action="store_true", help="also run risk='min' per case")
    args = ap.parse_args()
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    print(f"machine: {platform.node()} ({os.cpu_count()} CPUs), load before {load}")
    print(f"risk {args.risk}, pair_margin {args.pair_margin}, other options at their defaults")
    settings = RiskSettings(args.risk, pair_margin=args.pair_margin)
    header = (
        f"{'case':<9} {'lcgp s':>7} {'astar AD':>8} {'risk ok':>7} {'risk s':>7} "
        f"{'ratio':>6} {'AD/A*':>6} {'goal floor':>10}"
    )
    print(header)
    scenarios = [load_scenario(f"case{k}") for k in PAPER_CASES] + [crossing()]
    opts: dict[str, Any] = {"risk": args.risk, "pair_margin": args.pair_margin}
    for scn in scenarios:
        plain = plan(scn, "lcgp")
        astar = plan(scn, "astar")
        t0 = time.perf_counter()
        res = plan(scn, "lcgp", **opts)
        wall = time.perf_counter() - t0
        ad_ref = float(astar.path_lengths().mean())
        ratio = res.timing["total"] / plain.timing["total"]
        ad = f"{res.path_lengths().mean() / ad_ref:.3f}" if res.success else "-"
        why = "" if res.success else short(res.reason)
        rej = res.info.get("search", {}).get("risk_rejections")
        if rej and not res.success:
            why += f" [rejections {rej}]"
        label = scn.name.split("-")[0]
        print(
            f"{label:<9} {plain.timing['total']:>7.2f} {ad_ref:>8.2f} "
            f"{res.success!s:>7} {res.timing['total']:>7.2f} {ratio:>6.2f} {ad:>6} "
            f"{goal_floor(scn, settings):>10.3g}  (wall {wall:.2f} s)"
        )
        if why:
            print(f"  why not: {why}")
        if args.min:
            t0 = time.perf_counter()
            mr = plan(scn, "lcgp", risk="min", distance_budget=None, pair_margin=args.pair_margin)
            info = mr.info["min_risk"]
            print(
                f"  risk min: {mr.success}, delta {info['delta_reached']}, "
                f"{len(info['attempts'])} attempts, {info['stop_reason']}, "
                f"{time.perf_counter() - t0:.1f} s"
                + (f", AD/A* {mr.path_lengths().mean() / ad_ref:.3f}" if mr.success else "")
            )
    print(f"load after {', '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
