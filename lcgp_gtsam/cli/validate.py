"""``lcgp validate``: load and check a scenario, print a summary, the roadmap reachability and
the feasibility analysis (``planning.feasibility``); exit 1 when a plan is proven impossible."""

from __future__ import annotations

import argparse
import logging
import math
from collections.abc import Sequence

from lcgp_gtsam.cli.main import SCENARIO_HELP, command

logger = logging.getLogger(__name__)


def _validate_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help=SCENARIO_HELP)


@command("validate", "load and check a scenario, print a summary", _validate_args)
def cmd_validate(args: argparse.Namespace) -> int:
    import networkx as nx

    from lcgp_gtsam.model.roadmap import build_roadmap
    from lcgp_gtsam.model.scenario import load_scenario
    from lcgp_gtsam.planning.feasibility import check_feasibility

    scn = load_scenario(args.scenario)
    logger.info("building the roadmap of %s", scn.name)
    rm = build_roadmap(scn)
    anchors = [r.name for r in scn.robots if r.anchor]
    n_disc = len(scn.circle_obstacles())
    n_poly = sum(len(ob.polygons()) for ob in scn.obstacles)
    c = scn.constraints
    bounds = " x ".join(f"[{lo:g}, {hi:g}]" for lo, hi in scn.bounds)
    print(f"scenario   {scn.name}  ({scn.dimension}-D, bounds {bounds})")
    if scn.description:
        print(f"           {scn.description}")
    print(f"robots     {len(scn.robots)} ({len(anchors)} anchors: {', '.join(anchors)})")
    print(f"obstacles  {len(scn.obstacles)} entries: {n_disc} discs, {n_poly} polygons")
    print(
        f"sensing    rho = {scn.sensing_radius:g} m, noise {scn.noise.model} "
        f"sigma = {scn.noise.sigma:g}, robot radius {scn.robot_radius:g} m"
    )
    e_txt = f">= {c.e_bound:g}" if c.e_active and c.e_bound is not None else "off"
    a_txt = f">= {c.a_bound:g}" if c.a_bound is not None else "off"
    print(f"LC         E-optimality {e_txt}, A-optimality {a_txt}")
    print(
        f"roadmap    {rm.num_nodes} nodes, {rm.num_edges} edges "
        f"({scn.roadmap.samples} Halton samples, edges < {scn.roadmap.max_edge:g} m, "
        f"up to {scn.roadmap.neighbors} neighbors)"
    )
    print("robot      anchor  start -> goal                 roadmap path")
    unreachable = 0
    for i, r in enumerate(scn.robots):
        s, g = rm.start_nodes[i], rm.goal_nodes[i]
        try:
            length = nx.dijkstra_path_length(rm.graph, s, g, weight="length")
            status = f"{length:7.2f} m"
        except nx.NetworkXNoPath:
            status = "  NO PATH"
            unreachable += 1
        se = f"{_pt(r.start)} -> {_pt(r.goal)}"
        print(f"{r.name:<10} {'yes' if r.anchor else 'no':<7} {se:<29} {status}")
    report = check_feasibility(scn, rm)
    walled = {why.robots[0] for why in report.reasons if why.kind == "free_space"}
    if unreachable > len(walled):  # more samples cannot help the robots walled in
        logger.warning(
            "%d robot(s) cannot reach their goal on the roadmap (raise roadmap.samples or "
            "max_edge)",
            unreachable - len(walled),
        )
    print(
        f"LC at the start configuration: lambda_min {_lam(report.lambda_min_start)}, "
        f"at the goal configuration: {_lam(report.lambda_min_goal)}"
    )
    if not report.reasons:
        print("feasibility no infeasibility found (necessary conditions only)")
        return 0
    for why in report.reasons:
        print(f"INFEASIBLE {why}")
    if all(why.scope == "lc" for why in report.reasons):
        print("           only LCGP is blocked: the baselines (astar, rrt, ...) ignore the LC")
    return 1


def _lam(v: float) -> str:
    return f"{max(v, 0.0):.4f}" if math.isfinite(v) else "inf (no non-anchors)"


def _pt(p: Sequence[float]) -> str:
    return "(" + ", ".join(f"{v:g}" for v in p) + ")"
