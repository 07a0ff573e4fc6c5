"""Benchmark: how planning time and memory grow with the team, LCGP against prioritized A*.

Plans the scaling family (``scale-<n>robots``: the same S-corridor world grown at case 5's
density, every seventh robot an anchor; ``benchmarks/make_scale_scenarios.py``) with the
default settings of ``plan()``. Sizes with a bundled file (20, 50, 100, 200) read it; any
other size (400, 1000, ...) is made by the same generator (``scaled_file(n)``), which rebuilds
the bundled files byte for byte. Every (size, planner) runs in its own process, so that its
peak resident memory (``ru_maxrss``) is its own, and every plan is verified with
``check_trajectories`` (LC from the GTSAM FIM; its time is printed apart). Printed: one row per
(size, planner) with plan, wall and CPU time, peak RSS, orderings and LC violations; the
LCGP / A* ratio of the same run; the growth exponents of time and memory (overall and between
consecutive sizes); and the machine with its load before and after each run. The times are
drawn on log-log axes.
Run: python benchmarks/bench_scaling.py [--robots 20,50,100,200,400] [--planners lcgp,astar]
  [--out benchmarks/scaling.png] [--time-limit S] [--no-check]
The machine may be shared: CPU time (``time.process_time``, the planning process only) is
printed beside the wall time, and the ratio of two planners in one run is what compares
across runs.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
SCENARIOS = HERE.parent / "data" / "scenarios"


def machine() -> str:
    """The machine, CPU count and current load, for the header of every table."""
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    return f"{platform.node()} ({platform.machine()}, {os.cpu_count()} CPUs), load {load}"


def scenario_of(n: int):
    """The bundled ``scale-<n>robots.yaml`` when there is one, else the generator's."""
    from lcgp_gtsam.model.scenario import Scenario, load_scenario

    path = SCENARIOS / f"scale-{n}robots.yaml"
    if path.exists():
        return load_scenario(path)
    sys.path.insert(0, str(HERE))
    from make_scale_scenarios import scaled_file

    return Scenario.from_dict(scaled_file(n)[1], source=f"scaled_file({n})")


def run_one(n: int, planner: str, time_limit: float | None, check: bool) -> dict[str, Any]:
    """Plan (and check) one size in this process; the row of the table."""
    import resource

    from lcgp_gtsam.planning import plan
    from lcgp_gtsam.planning.trajectory_check import check_trajectories
    from lcgp_gtsam.planning.warmup import warm_up

    scenario = scenario_of(n)
    warm_up()  # compile or load the kernels before the clocks start, as plan() does
    options: dict[str, Any] = {} if time_limit is None else {"time_limit": time_limit}
    load_before = os.getloadavg()[0]
    wall, cpu = time.perf_counter(), time.process_time()
    result = plan(scenario, planner, **options)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 1e9  # KiB -> GB
    row: dict[str, Any] = {
        "robots": n,
        "planner": planner,
        "ok": result.success,
        "orderings": result.orderings_tried,
        "timesteps": result.num_timesteps - 1,
        "wall_s": wall,
        "cpu_s": cpu,
        "plan_s": result.timing["total"],
        "peak_gb": rss,
        "min_lambda": float(np.min(result.lambda_min)) if result.success else float("nan"),
        "lc_violations": -1,
        "geometry_ok": None,
        "check_s": float("nan"),
        "load": (load_before + os.getloadavg()[0]) / 2,
    }
    if check and result.success:
        start = time.perf_counter()
        report = check_trajectories(scenario, result.trajectories, "roadmap")
        row["check_s"] = time.perf_counter() - start
        row["lc_violations"] = report.lc_violating_timesteps
        row["geometry_ok"] = report.geometry_ok
    return row


def run_child(n: int, planner: str, time_limit: float | None, check: bool) -> dict[str, Any]:
    """``run_one`` in a fresh process (its own peak RSS), the row read back as JSON."""
    cmd = [sys.executable, __file__, "--child", f"{n}:{planner}"]
    if time_limit is not None:
        cmd += ["--time-limit", str(time_limit)]
    if not check:
        cmd.append("--no-check")
    out = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def fit_exponent(robots: np.ndarray, values: np.ndarray) -> float:
    """Slope of log(value) against log(robots): value ~ robots ** slope."""
    if len(robots) < 2:
        return float("nan")
    return float(np.polyfit(np.log(robots), np.log(values), 1)[0])


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10.0, 4.0))
    for planner in dict.fromkeys(r["planner"] for r in rows):
        mine = [r for r in rows if r["planner"] == planner and r["ok"]]
        if not mine:
            continue
        n = np.array([r["robots"] for r in mine], dtype=float)
        t = np.array([r["plan_s"] for r in mine])
        cpu = np.array([r["cpu_s"] for r in mine])
        gb = np.array([r["peak_gb"] for r in mine])
        (line,) = ax.loglog(n, t, "o-", label=f"{planner} planning (~ n^{fit_exponent(n, t):.2f})")
        ax.loglog(
            n,
            cpu,
            "s--",
            color=line.get_color(),
            label=f"{planner} CPU (~ n^{fit_exponent(n, cpu):.2f})",
        )
        bx.loglog(n, gb, "o-", label=f"{planner} (~ n^{fit_exponent(n, gb):.2f})")
    ax.set_xlabel("robots")
    ax.set_ylabel("time (s)")
    ax.set_title("Planning time, scale-* scenarios")
    bx.set_xlabel("robots")
    bx.set_ylabel("peak RSS (GB)")
    bx.set_title("Peak memory of the planning process")
    for a in (ax, bx):
        a.grid(True, which="both", alpha=0.3)
        a.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def print_growth(rows: list[dict[str, Any]], planners: list[str]) -> None:
    for planner in planners:
        mine = [r for r in rows if r["planner"] == planner and r["ok"]]
        if not mine:
            continue
        n = np.array([r["robots"] for r in mine], dtype=float)
        for key, what in (("plan_s", "time"), ("cpu_s", "CPU time"), ("peak_gb", "peak RSS")):
            v = np.array([r[key] for r in mine])
            steps = ", ".join(
                f"{int(n[k])}->{int(n[k + 1])}: {fit_exponent(n[k : k + 2], v[k : k + 2]):.2f}"
                for k in range(len(n) - 1)
            )
            print(
                f"{planner}: {what} ~ robots^{fit_exponent(n, v):.2f} over {len(mine)} sizes"
                + (f" (between sizes {steps})" if steps else "")
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "--robots", default="20,50,100,200,400", help="team sizes (comma-separated)"
    )
    parser.add_argument("--planners", default="lcgp,astar", help="comma-separated")
    parser.add_argument("--out", default=str(HERE / "scaling.png"), help="the log-log plot")
    parser.add_argument("--time-limit", type=float, default=None, help="per plan() call (s)")
    parser.add_argument("--no-check", action="store_true", help="skip check_trajectories")
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:  # one run, in its own process: print its row
        size, planner = args.child.split(":")
        print(json.dumps(run_one(int(size), planner, args.time_limit, not args.no_check)))
        return
    sizes = [int(v) for v in args.robots.split(",") if v.strip()]
    planners = [p.strip() for p in args.planners.split(",") if p.strip()]
    print(f"machine: {machine()}")
    header = (
        f"{'robots':>6} {'planner':<8} {'ok':<3} {'order':>5} {'steps':>5} {'plan s':>8} "
        f"{'wall s':>8} {'cpu s':>8} {'peak GB':>7} {'min lam':>7} {'LC viol':>7} {'geom':<4} "
        f"{'check s':>7} {'load':>5}"
    )
    print(header)
    rows: list[dict[str, Any]] = []
    for n in sizes:
        for planner in planners:
            r = run_child(n, planner, args.time_limit, not args.no_check)
            rows.append(r)
            geom = "-" if r["geometry_ok"] is None else ("ok" if r["geometry_ok"] else "BAD")
            print(
                f"{n:>6} {planner:<8} {'yes' if r['ok'] else 'NO':<3} {r['orderings']:>5} "
                f"{r['timesteps']:>5} {r['plan_s']:>8.2f} {r['wall_s']:>8.2f} {r['cpu_s']:>8.2f} "
                f"{r['peak_gb']:>7.2f} {r['min_lambda']:>7.4f} {r['lc_violations']:>7} "
                f"{geom:<4} {r['check_s']:>7.1f} {r['load']:>5.2f}",
                flush=True,
            )
    if "lcgp" in planners and "astar" in planners:
        print("\nLCGP / A* (same run):")
        for n in sizes:
            pair = {r["planner"]: r for r in rows if r["robots"] == n}
            ratio = pair["lcgp"]["plan_s"] / pair["astar"]["plan_s"]
            cpu = pair["lcgp"]["cpu_s"] / pair["astar"]["cpu_s"]
            print(f"{n:>6} robots: {ratio:5.2f}x planning time, {cpu:5.2f}x CPU time")
    print_growth(rows, planners)
    plot(rows, Path(args.out))
    print(f"plot: {args.out}   machine at the end: {machine()}")


if __name__ == "__main__":
    main()
