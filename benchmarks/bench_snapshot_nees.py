"""Consistency of the snapshot estimator's own covariances on planned teams.

    python benchmarks/bench_snapshot_nees.py PLAN_DIR [PLAN_DIR ...] [--trials 3] [--stride 3]

For every ``stride``-th timestep of each plan, ``trials`` times: Gaussian ranges of the
scenario's noise between the pairs within the sensing radius, solved by
``estimation.robust_snapshot.solve_snapshot`` (``method="lm"``, the prediction at the truth,
as ``lcgp evaluate`` starts its solves). Prints per plan the mean NEES / d and the fraction
inside the 95 % chi-square bounds of

- ``reported``: the covariances ``solve_snapshot`` returns (marginals widened to the profile
  posterior and by rival hypotheses);
- ``linear``: the inverse of the range information at the estimate (the plain marginals,
  what ``lcgp evaluate`` uses for its snapshot NEES);

and the count of ``converged`` estimates more than 5 of their reported sigmas off (NEES > 25).
Trial k of timestep t draws from ``SeedSequence(seed).spawn(...)``; numbers depend on the seed,
not on the machine; the seconds do.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from lcgp_gtsam.estimation.consistency import chi_square_bounds, nees  # noqa: E402
from lcgp_gtsam.estimation.localizer import LocalizationStatus  # noqa: E402
from lcgp_gtsam.estimation.range_information import range_information  # noqa: E402
from lcgp_gtsam.estimation.robust_snapshot import solve_snapshot  # noqa: E402
from lcgp_gtsam.io.plan_dir import load_plan_dir  # noqa: E402
from lcgp_gtsam.montecarlo.trials import make_setup  # noqa: E402

FAR = 5.0


def _linear(est: np.ndarray, anchors: np.ndarray, pairs: np.ndarray, sig: np.ndarray):
    """(m, d, d) blocks of the inverse range information at ``est`` (NaN when singular)."""
    d = est.shape[1]
    m = int((~anchors).sum())
    try:
        cov = np.linalg.inv(range_information(est, anchors, pairs, sig))
    except np.linalg.LinAlgError:
        return np.full((m, d, d), np.nan)
    return np.stack([cov[i * d : (i + 1) * d, i * d : (i + 1) * d] for i in range(m)])


def bench_plan(plan: Path, trials: int, stride: int, seed: int) -> None:
    scn, traj, _ = load_plan_dir(plan)
    setup = make_setup(
        np.asarray(traj, dtype=float),
        scn.anchors,
        scn.sensing_radius,
        scn.noise,
        init="truth",
        init_sigma=0.0,
        paper_metrics=False,
    )
    anc = setup.anchors
    na = np.flatnonzero(~anc)
    d = setup.dimension
    steps = [t for t in setup.steps.tolist()[::stride] if not setup.singular[t]]
    streams = np.random.SeedSequence(seed).spawn(len(steps))
    reported, linear = [], []
    far = converged = 0
    start = time.perf_counter()
    for t, stream in zip(steps, streams, strict=True):
        rng = np.random.default_rng(stream)
        a, b = int(setup.offsets[t]), int(setup.offsets[t + 1])
        pairs, length, sig = setup.pairs[a:b], setup.lengths[a:b], setup.sigmas[a:b]
        truth = setup.positions[t]
        for _ in range(trials):
            z = length + sig * rng.standard_normal(length.shape)
            out = solve_snapshot(anc, truth[anc], pairs, z, sig, truth, method="lm")
            err = out.estimates[na] - truth[na]
            v = nees(err, out.covariances[na])
            reported.append(v)
            full = out.estimates.copy()
            ok = np.isfinite(full[na]).all()
            lin = _linear(full, anc, pairs, sig) if ok else np.full((na.size, d, d), np.nan)
            linear.append(nees(err, lin))
            conv = np.array([s == LocalizationStatus.CONVERGED for s in out.status[na]])
            converged += int(conv.sum())
            far += int((conv & (v > FAR**2)).sum())
    seconds = time.perf_counter() - start
    lo, inside = chi_square_bounds(d)
    print(f"{plan}: {len(steps)} timesteps x {trials} trials, {na.size} non-anchors")
    for name, values in (("reported", reported), ("linear", linear)):
        v = np.concatenate(values)
        v = v[np.isfinite(v)]
        frac = float(((v >= lo) & (v <= inside)).mean()) if v.size else float("nan")
        print(f"  {name:9} NEES/d {v.mean() / d:6.3f}  inside 95% {frac:5.3f}  n {v.size}")
    print(f"  converged {converged}, of them > {FAR:g} sigma off: {far}; {seconds:.1f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("plans", type=Path, nargs="+")
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--stride", type=int, default=3)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    for plan in args.plans:
        bench_plan(plan, args.trials, args.stride, args.seed)
    print(f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
