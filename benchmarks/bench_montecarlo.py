"""Benchmark of the Monte Carlo evaluation (issue 6): throughput, overhead, parallel speed-up.

    PYTHONPATH=. python evaluation/bench_montecarlo.py [--plans DIR] [--trials 100]

Plans the five paper cases with LCGP (or reuses the plan directories under ``--plans``), then
prints one table:

- per case, serial: solves per second per core of ``evaluate`` (CPU time, so that other load on
  the machine distorts it less; wall time next to it), and of a bare GTSAM LM loop over graphs
  built in advance (the floor: what is left is the evaluation's own overhead);
- speed-up of ``workers=2`` over ``workers=1`` (wall time, same trials);
- the full run: ``--trials`` trials over every timestep of all five plans with workers=2
  (target: 100 trials, about 27,000 solves, under 15 s).

It is a benchmark, not a test: numbers depend on the machine and on what else runs on it (the
load average is printed with the table).
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import gtsam
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from lcgp_gtsam.io.plan_dir import load_plan_dir, write_plan  # noqa: E402
from lcgp_gtsam.montecarlo import evaluate  # noqa: E402
from lcgp_gtsam.montecarlo.trials import _Solver, make_setup  # noqa: E402

CASES = {
    1: "case1-rectangle-6robots",
    2: "case2-curve-maze-8robots",
    3: "case3-adversarial1-8robots",
    4: "case4-adversarial1-12robots",
    5: "case5-adversarial1-20robots",
}


def load_or_plan(plans: Path) -> dict[int, tuple]:
    """(scenario, trajectories) per case; plans with LCGP what is not in ``plans`` yet."""
    from lcgp_gtsam.model.schema import load_scenario
    from lcgp_gtsam.planning import plan

    out = {}
    for case, name in CASES.items():
        d = plans / name
        if not (d / "trajectories.csv").is_file():
            t = time.perf_counter()
            result = plan(load_scenario(ROOT / "data" / "scenarios" / f"{name}.yaml"), "lcgp")
            write_plan(d, result)
            print(f"planned case {case} in {time.perf_counter() - t:.1f} s", file=sys.stderr)
        scn, traj, _ = load_plan_dir(d)
        out[case] = (scn, traj)
    return out


def bare_lm_rate(scn, traj, solves: int = 400) -> float:
    """Solves per CPU second of plain LM runs on graphs built before the clock starts."""
    setup, _ = make_setup(
        traj,
        scn.anchors,
        scn.sensing_radius,
        scn.noise,
        init="truth",
        init_sigma=0.5,
        paper_metrics=False,
    )
    solver = _Solver(setup)
    rng = np.random.default_rng(0)
    T = traj.shape[1]
    ts = [t for t in range(T) if not setup.singular[t]]
    jobs = []
    for k in range(solves):
        t = ts[k % len(ts)]
        a, b = setup.offsets[t], setup.offsets[t + 1]
        z = scn.noise.sample(setup.lengths[a:b], rng)
        graph = gtsam.NonlinearFactorGraph()
        for (ki, kj), zz, m in zip(solver.keypairs[t], z.tolist(), solver.models[t], strict=True):
            graph.add(solver.factor(ki, kj, zz, m))
        for p in solver.priors[t]:
            graph.add(p)
        jobs.append((graph, solver.truth_values[t]))
    c = time.process_time()
    for graph, values in jobs:
        gtsam.LevenbergMarquardtOptimizer(graph, values, solver.params).optimize()
    return solves / (time.process_time() - c)


def cpu_seconds() -> float:
    """CPU time of this process plus its finished children (the pool workers, once joined)."""
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def timed(fn, *args, **kwargs):
    """(result, wall seconds, CPU seconds incl. worker processes)."""
    c, w = cpu_seconds(), time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - w, cpu_seconds() - c


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--plans",
        type=Path,
        default=None,
        help="folder of plan directories to reuse (planned there if missing)",
    )
    ap.add_argument("--trials", type=int, default=100, help="trials of the full run")
    ap.add_argument(
        "--probe-trials", type=int, default=20, help="trials per case for the per-case rates"
    )
    args = ap.parse_args(argv)
    plans = args.plans or Path(tempfile.mkdtemp(prefix="lcgp-bench-"))
    cases = load_or_plan(plans)

    print(
        f"load average before: {', '.join(f'{v:.2f}' for v in os.getloadavg())}; "
        f"{os.cpu_count()} CPUs"
    )
    print(
        "rates are solves per CPU-second of one core; 'overhead' = evaluate's CPU per solve "
        "over the bare LM loop's; 2-worker columns: wall-time speed-up and CPU cost ratio"
    )
    header = (
        f"{'case':<5}{'robots':>7}{'T':>5}{'pairs/t':>9}{'bare LM/s':>11}"
        f"{'evaluate/s':>12}{'overhead':>10}{'2w speed-up':>13}{'2w CPU':>8}"
    )
    print(header)
    print("-" * len(header))
    for case, (scn, traj) in cases.items():
        n, T, _ = traj.shape
        setup, _ = make_setup(
            traj,
            scn.anchors,
            scn.sensing_radius,
            scn.noise,
            init="truth",
            init_sigma=0.5,
            paper_metrics=False,
        )
        pairs = setup.pairs.shape[0] / T
        bare = bare_lm_rate(scn, traj)
        evaluate(scn, traj, trials=1)  # warm-up (imports, caches)
        solves = args.probe_trials * T
        r1, wall1, cpu1 = timed(evaluate, scn, traj, trials=args.probe_trials, workers=1)
        r2, wall2, cpu2 = timed(evaluate, scn, traj, trials=args.probe_trials, workers=2)
        assert r1.raw.estimates.tobytes() == r2.raw.estimates.tobytes()
        rate = solves / cpu1
        print(
            f"{case:<5}{n:>7}{T:>5}{pairs:>9.1f}{bare:>11.0f}{rate:>12.0f}"
            f"{bare / rate - 1:>9.0%} {wall1 / wall2:>12.2f}{cpu2 / cpu1:>8.2f}"
        )

    total_solves = sum(args.trials * traj.shape[1] for _, traj in cases.values())
    print()
    print(f"full run: {args.trials} trials x every timestep of all five LCGP plans, workers=2")
    wall = cpu = 0.0
    for case, (scn, traj) in cases.items():
        res, dt, dc = timed(evaluate, scn, traj, trials=args.trials, workers=2)
        wall += dt
        cpu += dc
        s = res.summary
        print(
            f"  case {case}: {dt:6.2f} s wall {dc:6.2f} s CPU  ALE {s['ale']['mean']:.4f}  "
            f"MLE {s['mle']['mean']:.4f}  AD {s['ad']['mean']:.2f}  "
            f"CRLB {s['crlb_mean']:.4f}  unlocalizable {s['unlocalizable_solves']}"
        )
    verdict = "OK" if wall < 15.0 else "over"
    print(
        f"  total {wall:.2f} s wall for {total_solves} solves ({total_solves / wall:.0f} "
        f"solves/s); target < 15 s: {verdict}"
    )
    print(f"  total CPU {cpu:.2f} s: on two otherwise idle cores about {cpu / 2:.1f} s")
    print(f"load average after: {', '.join(f'{v:.2f}' for v in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
