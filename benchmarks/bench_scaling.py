"""Benchmark: how planning time grows with the team, LCGP against prioritized A*, one run.

Plans the scaling family (``scale-{20,50,100,200}robots``: the same S-corridor world grown at
case 5's density, every seventh robot an anchor; ``benchmarks/make_scale_scenarios.py``) with
the default settings of ``plan()``, verifies every plan with ``check_trajectories`` (LC from
the GTSAM FIM), prints one row per (team, planner) with wall and CPU time, orderings and LC
violations, the LCGP / A* ratio measured in the same run, the machine and its load, and draws
the times on log-log axes with the fitted growth exponent.
Run: python benchmarks/bench_scaling.py [--robots 20,50,100,200] [--planners lcgp,astar]
  [--out benchmarks/scaling.png] [--time-limit S]
The machine may be shared: CPU time (``time.process_time``, this process only) is printed
beside the wall time, and the ratio of two planners in one run is what compares across runs.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from lcgp_gtsam.model.scenario import load_scenario
from lcgp_gtsam.planning import plan
from lcgp_gtsam.planning.trajectory_check import check_trajectories

HERE = Path(__file__).resolve().parent
SCENARIOS = HERE.parent / "data" / "scenarios"


def machine() -> str:
    """The machine, CPU count and current load, for the header of every table."""
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    return f"{platform.node()} ({platform.machine()}, {os.cpu_count()} CPUs), load {load}"


def run_one(n: int, planner: str, time_limit: float | None) -> dict[str, Any]:
    scenario = load_scenario(SCENARIOS / f"scale-{n}robots.yaml")
    options: dict[str, Any] = {} if time_limit is None else {"time_limit": time_limit}
    wall, cpu = time.perf_counter(), time.process_time()
    result = plan(scenario, planner, **options)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    report = check_trajectories(scenario, result.trajectories, "roadmap")
    return {
        "robots": n,
        "planner": planner,
        "ok": result.success,
        "orderings": result.orderings_tried,
        "timesteps": result.num_timesteps - 1,
        "wall_s": wall,
        "cpu_s": cpu,
        "plan_s": result.timing["total"],
        "lc_violations": report.lc_violating_timesteps,
        "geometry_ok": report.geometry_ok,
        "load": os.getloadavg()[0],
    }


def fit_exponent(robots: np.ndarray, seconds: np.ndarray) -> float:
    """Slope of log(time) against log(robots): time ~ robots ** slope."""
    if len(robots) < 2:
        return float("nan")
    return float(np.polyfit(np.log(robots), np.log(seconds), 1)[0])


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4.0))
    for planner in dict.fromkeys(r["planner"] for r in rows):
        mine = [r for r in rows if r["planner"] == planner and r["ok"]]
        if not mine:
            continue
        n = np.array([r["robots"] for r in mine], dtype=float)
        t = np.array([r["plan_s"] for r in mine])
        cpu = np.array([r["cpu_s"] for r in mine])
        (line,) = ax.loglog(n, t, "o-", label=f"{planner} planning (~ n^{fit_exponent(n, t):.2f})")
        ax.loglog(
            n,
            cpu,
            "s--",
            color=line.get_color(),
            label=f"{planner} CPU (~ n^{fit_exponent(n, cpu):.2f})",
        )
    ax.set_xlabel("robots")
    ax.set_ylabel("time (s)")
    ax.set_title("Planner scaling, scale-* scenarios, default settings")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--robots", default="20,50,100,200", help="team sizes (comma-separated)")
    parser.add_argument("--planners", default="lcgp,astar", help="comma-separated")
    parser.add_argument("--out", default=str(HERE / "scaling.png"), help="the log-log plot")
    parser.add_argument("--time-limit", type=float, default=None, help="per plan() call (s)")
    args = parser.parse_args()
    sizes = [int(v) for v in args.robots.split(",") if v.strip()]
    planners = [p.strip() for p in args.planners.split(",") if p.strip()]
    print(f"machine: {machine()}")
    header = (
        f"{'robots':>6} {'planner':<8} {'ok':<3} {'order':>5} {'steps':>5} {'plan s':>8} "
        f"{'wall s':>8} {'cpu s':>8} {'LC viol':>7} {'geom':<4} {'load':>5}"
    )
    print(header)
    rows: list[dict[str, Any]] = []
    for n in sizes:
        for planner in planners:
            r = run_one(n, planner, args.time_limit)
            rows.append(r)
            print(
                f"{n:>6} {planner:<8} {'yes' if r['ok'] else 'NO':<3} {r['orderings']:>5} "
                f"{r['timesteps']:>5} {r['plan_s']:>8.2f} {r['wall_s']:>8.2f} {r['cpu_s']:>8.2f} "
                f"{r['lc_violations']:>7} {'ok' if r['geometry_ok'] else 'BAD':<4} "
                f"{r['load']:>5.2f}",
                flush=True,
            )
    if "lcgp" in planners and "astar" in planners:
        print("\nLCGP / A* (same run):")
        for n in sizes:
            pair = {r["planner"]: r for r in rows if r["robots"] == n}
            ratio = pair["lcgp"]["plan_s"] / pair["astar"]["plan_s"]
            cpu = pair["lcgp"]["cpu_s"] / pair["astar"]["cpu_s"]
            print(f"{n:>6} robots: {ratio:5.2f}x planning time, {cpu:5.2f}x CPU time")
    for planner in planners:
        mine = [r for r in rows if r["planner"] == planner and r["ok"]]
        n = np.array([r["robots"] for r in mine], dtype=float)
        t = np.array([r["plan_s"] for r in mine])
        print(f"{planner}: time ~ robots^{fit_exponent(n, t):.2f} over {len(mine)} sizes")
    plot(rows, Path(args.out))
    print(f"plot: {args.out}   machine at the end: {machine()}")


if __name__ == "__main__":
    main()
