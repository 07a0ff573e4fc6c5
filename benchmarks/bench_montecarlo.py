"""Benchmark of the Monte Carlo evaluation: solver overhead, throughput, parallel speed-up.

    python benchmarks/bench_montecarlo.py [--plans DIR] [--trials 100] [--probe-trials 20]

Plans the five paper cases with LCGP (or reuses the plan directories under ``--plans``), then
prints, after the machine (CPUs, load average):

1. the solver table, per case: CPU microseconds per MAP solve of three loops over the same
   solves (same timestep, noisy ranges and start, interleaved repetitions, best of them):
   the bare GTSAM LM loop on graphs built in advance (the floor), the solver loop the
   evaluation used before :class:`~lcgp_gtsam.estimation.Localizer` (a copy kept here as the
   baseline) and ``Localizer.solve``; then each one's overhead over the bare loop, and the
   Python work per solve of the two solver loops (LM replaced by a no-op);
2. per case, serial: solves per CPU-second of ``evaluate`` itself and the speed-up of
   ``workers=2`` over ``workers=1`` (wall time, same trials);
3. the full run: ``--trials`` trials over every timestep of all five plans with workers=2;
4. the batched solver against GTSAM, the same evaluations in the same run (``--trials``
   trials, ``--batched-init`` start, serial and with workers=2): wall and CPU time of each,
   the ratio, and their agreement (largest estimate difference, statuses and iteration
   counts equal). ``--only-batched`` runs this table alone.

It is a benchmark, not a test: numbers depend on the machine and on what else runs on it.
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import gtsam
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from lcgp_gtsam.estimation import LMSettings, robot_key  # noqa: E402
from lcgp_gtsam.estimation.localizer import ANCHOR_SIGMA  # noqa: E402
from lcgp_gtsam.io.plan_dir import load_plan_dir, write_plan  # noqa: E402
from lcgp_gtsam.montecarlo import evaluate  # noqa: E402
from lcgp_gtsam.montecarlo.trials import TrialSetup, make_setup, solver_for  # noqa: E402

CASES = {
    1: "case1-rectangle-6robots",
    2: "case2-curve-maze-8robots",
    3: "case3-adversarial1-8robots",
    4: "case4-adversarial1-12robots",
    5: "case5-adversarial1-20robots",
}


def load_or_plan(plans: Path) -> dict[int, tuple]:
    """(scenario, trajectories) per case; plans with LCGP what is not in ``plans`` yet."""
    from lcgp_gtsam.model.scenario import load_scenario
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


def setup_of(scn: Any, traj: np.ndarray) -> TrialSetup:
    return make_setup(
        traj,
        scn.anchors,
        scn.sensing_radius,
        scn.noise,
        init="truth",
        init_sigma=0.5,
        paper_metrics=False,
    )


class OldSolver:
    """The evaluation's solver loop before the Localizer (baseline only): per timestep the
    keys, noise models and anchor priors, and a solve that builds the range factors, runs LM
    and maps the outcome to a status code."""

    def __init__(self, setup: TrialSetup) -> None:
        pos = setup.positions
        T, n, d = pos.shape
        self.d = d
        self.keys = [robot_key(i) for i in range(n)]
        self.na_keys = [self.keys[i] for i in setup.nonanchors.tolist()]
        self.factor = gtsam.RangeFactor2 if d == 2 else gtsam.RangeFactor3
        self.at = "atPoint2" if d == 2 else "atPoint3"
        iso = gtsam.noiseModel.Isotropic.Sigma
        anchor_noise = iso(d, ANCHOR_SIGMA)
        prior = gtsam.PriorFactorPoint2 if d == 2 else gtsam.PriorFactorPoint3
        anchor_idx = np.flatnonzero(setup.anchors).tolist()
        shared = iso(1, float(setup.sigmas[0])) if not setup.noise.length_scaled else None
        self.keypairs, self.models, self.priors = [], [], []
        for t in range(T):
            a, b = int(setup.offsets[t]), int(setup.offsets[t + 1])
            kp = [(self.keys[i], self.keys[j]) for i, j in setup.pairs[a:b].tolist()]
            self.keypairs.append(kp)
            self.models.append(
                [shared] * len(kp) if shared else [iso(1, s) for s in setup.sigmas[a:b].tolist()]
            )
            self.priors.append(
                [prior(self.keys[i], pos[t, i].copy(), anchor_noise) for i in anchor_idx]
            )
        self.params = LMSettings().params()
        self.limit = self.params.getMaxIterations()

    def graph(self, t: int, ranges: list[float]) -> gtsam.NonlinearFactorGraph:
        graph = gtsam.NonlinearFactorGraph()
        add = graph.add
        for (ki, kj), z, model in zip(self.keypairs[t], ranges, self.models[t], strict=True):
            add(self.factor(ki, kj, z, model))
        for p in self.priors[t]:
            add(p)
        return graph

    def solve(self, t: int, ranges: list[float], start: gtsam.Values) -> tuple[Any, int, int]:
        graph = self.graph(t, ranges)
        try:
            optimizer = gtsam.LevenbergMarquardtOptimizer(graph, start, self.params)
            result = optimizer.optimize()
        except RuntimeError as exc:
            return None, (2 if "ndetermin" in str(exc) else 3), 0
        at = getattr(result, self.at)
        est = np.array([at(k) for k in self.na_keys], dtype=float).reshape(-1, self.d)
        iterations = int(optimizer.iterations())
        if not (np.all(np.isfinite(est)) and math.isfinite(optimizer.error())):
            return None, 3, iterations
        return est, (1 if iterations >= self.limit else 0), iterations


def solver_table_row(scn: Any, traj: np.ndarray, solves: int, repeats: int) -> tuple[float, ...]:
    """CPU us per solve, best of repeats, same solves: bare LM, old loop, Localizer.solve, and
    the old and new loops with a no-op LM."""
    setup = setup_of(scn, traj)
    new = solver_for(setup)
    old = OldSolver(setup)
    rows = new.nonanchor_rows
    rng = np.random.default_rng(0)
    ts = [t for t in range(traj.shape[1]) if not setup.singular[t]]
    jobs = []
    for k in range(solves):
        t = ts[k % len(ts)]
        a, b = setup.offsets[t], setup.offsets[t + 1]
        z = scn.noise.sample(setup.lengths[a:b], rng)
        jobs.append((t, z, z.tolist(), new.truth_values[t]))
    graphs = [old.graph(t, zl) for t, _, zl, _ in jobs]
    params = old.params

    def bare() -> None:
        for graph, (_, _, _, start) in zip(graphs, jobs, strict=True):
            gtsam.LevenbergMarquardtOptimizer(graph, start, params).optimize()

    def old_loop() -> None:
        for t, _, zl, start in jobs:
            old.solve(t, zl, start)

    def new_loop() -> None:
        for t, z, _, start in jobs:
            new.localizers[t].solve(z, start).estimates[rows]

    # same answers (the point of keeping the numbers)
    for t, z, zl, start in jobs[:50]:
        e_old = old.solve(t, zl, start)[0]
        e_new = new.localizers[t].solve(z, start).estimates[rows]
        assert e_old.tobytes() == e_new.tobytes()
    best = [math.inf] * 5
    for _ in range(repeats):  # interleaved, so slow phases of the machine hit all of them
        for i, fn in enumerate((bare, old_loop, new_loop)):
            c = time.process_time()
            fn()
            best[i] = min(best[i], time.process_time() - c)
    # The Python side alone: LM replaced by a no-op that returns the start values.
    real = gtsam.LevenbergMarquardtOptimizer
    gtsam.LevenbergMarquardtOptimizer = _NoOpOptimizer  # type: ignore[misc]
    try:
        for _ in range(repeats):
            for i, fn in ((3, old_loop), (4, new_loop)):
                c = time.process_time()
                fn()
                best[i] = min(best[i], time.process_time() - c)
    finally:
        gtsam.LevenbergMarquardtOptimizer = real  # type: ignore[misc]
    return tuple(1e6 * b / solves for b in best)


class _NoOpOptimizer:
    """Stands in for LM to time everything around it: returns the start, 0 iterations."""

    def __init__(self, graph: Any, start: gtsam.Values, params: Any) -> None:
        self.start = start

    def optimize(self) -> gtsam.Values:
        return self.start

    def error(self) -> float:
        return 0.0

    def iterations(self) -> int:
        return 0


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


def load() -> str:
    return ", ".join(f"{v:.2f}" for v in os.getloadavg())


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
        "--probe-trials", type=int, default=20, help="trials per case for the evaluate rates"
    )
    ap.add_argument("--solves", type=int, default=600, help="solves per solver-table loop")
    ap.add_argument("--repeats", type=int, default=5, help="repetitions of each solver loop")
    ap.add_argument("--skip-full", action="store_true", help="skip the full run")
    ap.add_argument(
        "--only-batched", action="store_true", help="only the batched-vs-GTSAM table (4.)"
    )
    ap.add_argument(
        "--batched-init",
        default="truth",
        help="LM starts of table 4, comma-separated (default truth; e.g. truth,previous)",
    )
    args = ap.parse_args(argv)
    plans = args.plans or Path(tempfile.mkdtemp(prefix="lcgp-bench-"))
    cases = load_or_plan(plans)

    print(f"machine: {os.cpu_count()} CPUs (nproc); load average before: {load()}")
    inits = args.batched_init.split(",")
    if args.only_batched:
        for init in inits:
            batched_table(cases, args.trials, init)
        return 0
    print()
    print("1. solver: CPU us per solve (best of interleaved repeats; same solves in each loop)")
    print(
        "   'ovh' = overhead over the bare LM loop; 'py' = the same loops with LM replaced by a "
        "no-op (Python work per solve)"
    )
    header = (
        f"{'case':<5}{'robots':>7}{'pairs/t':>9}{'bare LM':>9}{'old loop':>10}{'Localizer':>11}"
        f"{'old ovh':>9}{'new ovh':>9}{'new/old':>9}{'py old':>8}{'py new':>8}"
    )
    print(header)
    print("-" * len(header))
    for case, (scn, traj) in cases.items():
        setup = setup_of(scn, traj)
        pairs = setup.pairs.shape[0] / traj.shape[1]
        bare, old, new, py_old, py_new = solver_table_row(scn, traj, args.solves, args.repeats)
        print(
            f"{case:<5}{traj.shape[0]:>7}{pairs:>9.1f}{bare:>9.0f}{old:>10.0f}{new:>11.0f}"
            f"{old / bare - 1:>9.1%}{new / bare - 1:>9.1%}{new / old:>9.3f}"
            f"{py_old:>8.1f}{py_new:>8.1f}"
        )
    print(f"load average: {load()}")

    print()
    print("2. evaluate, serial: solves per CPU-second; workers=2: wall speed-up, CPU cost ratio")
    header = f"{'case':<5}{'T':>5}{'evaluate/s':>12}{'2w speed-up':>13}{'2w CPU':>8}"
    print(header)
    print("-" * len(header))
    for case, (scn, traj) in cases.items():
        T = traj.shape[1]
        evaluate(scn, traj, trials=1)  # warm-up (imports, caches)
        r1, wall1, cpu1 = timed(evaluate, scn, traj, trials=args.probe_trials, workers=1)
        r2, wall2, cpu2 = timed(evaluate, scn, traj, trials=args.probe_trials, workers=2)
        assert r1.raw.estimates.tobytes() == r2.raw.estimates.tobytes()
        rate = args.probe_trials * T / cpu1
        print(f"{case:<5}{T:>5}{rate:>12.0f}{wall1 / wall2:>13.2f}{cpu2 / cpu1:>8.2f}")
    print(f"load average: {load()}")

    if args.skip_full:
        return 0
    total_solves = sum(args.trials * traj.shape[1] for _, traj in cases.values())
    print()
    print(f"3. full run: {args.trials} trials x every timestep of all five LCGP plans, workers=2")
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
    print(
        f"  total {wall:.2f} s wall, {cpu:.2f} s CPU for {total_solves} solves "
        f"({total_solves / wall:.0f} solves/s wall)"
    )
    print(f"load average after: {load()}")
    for init in inits:
        batched_table(cases, args.trials, init)
    return 0


def batched_table(cases: dict[int, tuple], trials: int, init: str) -> None:
    """Table 4: solver="batched" against solver="gtsam" on the same evaluations."""
    print()
    print(
        f"4. batched vs GTSAM: {trials} trials x every timestep, init {init}; wall s "
        "(CPU s); ratios = GTSAM / batched, serial"
    )
    header = (
        f"{'case':<5}{'solves':>7}{'gtsam 1w':>16}{'batched 1w':>16}{'wall x':>7}{'CPU x':>7}"
        f"{'batched 2w':>16}{'max |dx| m':>12}{'same':>6}"
    )
    print(header)
    print("-" * len(header))
    tot = np.zeros(7)
    for case, (scn, traj) in cases.items():
        evaluate(scn, traj, trials=1, solver="batched")  # warm-up (imports)
        g, gw, gc = timed(evaluate, scn, traj, trials=trials, init=init)
        b, bw, bc = timed(evaluate, scn, traj, trials=trials, init=init, solver="batched")
        b2, b2w, b2c = timed(
            evaluate, scn, traj, trials=trials, init=init, solver="batched", workers=2
        )
        assert b.raw.estimates.tobytes() == b2.raw.estimates.tobytes()
        diff = float(np.nanmax(np.abs(g.raw.estimates - b.raw.estimates), initial=0.0))
        same = np.array_equal(g.raw.status, b.raw.status) and np.array_equal(
            g.raw.iterations, b.raw.iterations
        )
        solves = int(g.raw.status.size)
        tot += (solves, gw, bw, b2w, gc, bc, b2c)
        print(
            f"{case:<5}{solves:>7}{gw:>8.2f} ({gc:5.2f}){bw:>8.2f} ({bc:5.2f}){gw / bw:>7.1f}"
            f"{gc / bc:>7.1f}{b2w:>8.2f} ({b2c:5.2f}){diff:>12.1e}{'yes' if same else 'NO':>6}"
        )
    print(
        f"all  {int(tot[0]):>7}{tot[1]:>8.2f} ({tot[4]:5.2f}){tot[2]:>8.2f} ({tot[5]:5.2f})"
        f"{tot[1] / tot[2]:>7.1f}{tot[4] / tot[5]:>7.1f}{tot[3]:>8.2f} ({tot[6]:5.2f})"
    )
    print(f"load average after: {load()}")


if __name__ == "__main__":
    sys.exit(main())
