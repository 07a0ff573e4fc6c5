"""Benchmark: incremental LC check vs eigen-decomposing every candidate's full FIM.

Setting (docs/localizability.md, section 3): a 20-robot planned network (5 x 4 grid, 2.5 m
spacing, 3 anchors), sensing radius 8, Gaussian ranges sigma 0.25, E bound beta 0.25, and 1,000
candidate positions for the next robot spread over (and beyond) the area, so the number of
neighbors varies. Every method must give the same booleans; the script checks that.

Finally the per-solve time of MAP localization (``localize``, and a reused ``Localizer``) for
8 and 20 robots.

Run: ``python benchmarks/bench_lc_check.py``
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np

from lcgp_gtsam.estimation import (
    IncrementalLCChecker,
    LocalizabilityConstraint,
    Localizer,
    RangeNoise,
    e_optimality,
    fim_batch,
    fim_gtsam,
    fim_numpy,
    localize,
    measured_pairs,
)

RADIUS = 8.0
NOISE = RangeNoise("gaussian", 0.25)
BETA = 0.25


def planned_network(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """5 x 4 grid with 2.5 m spacing, jittered by 0.3 m; anchors at three corners."""
    rng = np.random.default_rng(seed)
    gx, gy = np.meshgrid(np.arange(5) * 2.5, np.arange(4) * 2.5)
    pos = np.stack([gx.ravel(), gy.ravel()], axis=1) + rng.normal(0.0, 0.3, (20, 2))
    anchors = np.zeros(20, dtype=bool)
    anchors[[0, 4, 17]] = True
    return pos, anchors


def seconds_per_call(fn: Callable[[], object], repeats: int = 7, min_time: float = 0.2) -> float:
    """Median over ``repeats`` of the mean time per call (loops until ``min_time``)."""
    fn()  # warm up
    samples = []
    for _ in range(repeats):
        calls, start = 0, time.perf_counter()
        while True:
            fn()
            calls += 1
            elapsed = time.perf_counter() - start
            if elapsed >= min_time:
                break
        samples.append(elapsed / calls)
    return statistics.median(samples)


def main() -> None:
    pos, anchors = planned_network()
    rng = np.random.default_rng(1)
    lo, hi = pos.min(axis=0) - 4.0, pos.max(axis=0) + 4.0
    cands = rng.uniform(lo, hi, (1000, 2))
    ext_anchors = np.r_[anchors, False]
    con = LocalizabilityConstraint(e_bound=BETA)

    checker = IncrementalLCChecker(pos, anchors, RADIUS, NOISE, con)
    exact_only = IncrementalLCChecker(pos, anchors, RADIUS, NOISE, con, screen=False)
    counts = checker.neighbor_counts(cands)
    lam_old = e_optimality(fim_numpy(pos, anchors, RADIUS, NOISE))

    def per_candidate_numpy() -> np.ndarray:
        return np.array(
            [
                np.linalg.eigvalsh(fim_numpy(np.vstack([pos, x]), ext_anchors, RADIUS, NOISE))[0]
                >= BETA
                for x in cands
            ]
        )

    def batched_numpy() -> np.ndarray:
        batch = np.concatenate([np.broadcast_to(pos, (len(cands), 20, 2)), cands[:, None]], 1)
        return np.linalg.eigvalsh(fim_batch(batch, ext_anchors, RADIUS, NOISE))[:, 0] >= BETA

    gtsam_sample = cands[:100]

    def per_candidate_gtsam() -> np.ndarray:
        return np.array(
            [
                np.linalg.eigvalsh(fim_gtsam(np.vstack([pos, x]), ext_anchors, RADIUS, NOISE))[0]
                >= BETA
                for x in gtsam_sample
            ]
        )

    # Agreement (the point of an *exact* check).
    reference = per_candidate_numpy()
    assert np.array_equal(checker.check(cands), reference)
    assert np.array_equal(exact_only.check(cands), reference)
    assert np.array_equal(batched_numpy(), reference)
    assert np.array_equal(per_candidate_gtsam(), reference[:100])

    # A harder bound: the median candidate lambda_min, so half the candidates fail and many
    # reach the exact Schur stage.
    lam_all = checker.lambda_min(cands)
    beta_hard = float(np.median(lam_all))
    hard = IncrementalLCChecker(
        pos, anchors, RADIUS, NOISE, LocalizabilityConstraint(e_bound=beta_hard)
    )
    hard_ok = hard.check(cands)
    hard_ref = lam_all >= beta_hard
    close = np.abs(lam_all - beta_hard) <= 1e-9 * beta_hard
    assert np.array_equal(hard_ok[~close], hard_ref[~close])

    a_bound = float(np.median(checker.a_optimality(cands)[reference]))
    a_checker = IncrementalLCChecker(
        pos,
        anchors,
        RADIUS,
        NOISE,
        LocalizabilityConstraint(e_bound=BETA, a_bound=a_bound),
    )

    rows = [
        ("incremental check (E, screened + exact Schur)", len(cands), lambda: checker.check(cands)),
        ("incremental check (E, exact Schur only)", len(cands), lambda: exact_only.check(cands)),
        (
            f"incremental check (E, beta = {beta_hard:.2f}: median)",
            len(cands),
            lambda: hard.check(cands),
        ),
        ("incremental check (E + A, Woodbury)", len(cands), lambda: a_checker.check(cands)),
        (
            "incremental lambda_min (batched eigvalsh)",
            len(cands),
            lambda: checker.lambda_min(cands),
        ),
        ("full FIM eigvalsh, per candidate (numpy)", len(cands), per_candidate_numpy),
        ("full FIM eigvalsh, batched (numpy)", len(cands), batched_numpy),
        ("full FIM eigvalsh, per candidate (GTSAM)", len(gtsam_sample), per_candidate_gtsam),
    ]
    print(
        f"planned: 20 robots (3 anchors), radius {RADIUS}, sigma {NOISE.sigma}, beta {BETA}, "
        f"lambda_min(F_old) = {lam_old:.3f}"
    )
    print(
        f"candidates: {len(cands)}, neighbors min/median/max = "
        f"{counts.min()}/{int(np.median(counts))}/{counts.max()}, "
        f"accepted {reference.mean():.1%}; all methods agree"
    )
    print()
    print(f"{'method':<48} {'checks/s':>12} {'vs per-cand. numpy':>20}")
    rates = {}
    for name, count, fn in rows:
        rates[name] = count / seconds_per_call(fn, repeats=5 if count < 1000 else 7)
    base = rates["full FIM eigvalsh, per candidate (numpy)"]
    for name, _, _ in rows:
        print(f"{name:<48} {rates[name]:>12,.0f} {rates[name] / base:>19.1f}x")

    print()
    print(f"{'MAP solve (GTSAM LM, from truth, noisy ranges)':<48} {'ms/solve':>12}")
    for n in (8, 20):
        sub = pos[:n]
        sub_anchors = np.zeros(n, dtype=bool)
        sub_anchors[:3] = True
        solve_rng = np.random.default_rng(2)
        t = seconds_per_call(
            lambda sub=sub, sub_anchors=sub_anchors, solve_rng=solve_rng: localize(
                sub, sub_anchors, RADIUS, NOISE, rng=solve_rng
            ),
            repeats=5,
        )
        print(f"{f'localize, {n} robots (3 anchors)':<48} {t * 1e3:>12.3f}")
        loc = Localizer.for_network(sub, sub_anchors, RADIUS, NOISE)
        pairs = measured_pairs(sub, RADIUS)
        lengths = np.linalg.norm(sub[pairs[:, 0]] - sub[pairs[:, 1]], axis=1)
        start = loc.start_values(sub)
        t = seconds_per_call(
            lambda loc=loc, lengths=lengths, start=start, solve_rng=solve_rng: loc.solve(
                NOISE.sample(lengths, solve_rng), start
            ),
            repeats=5,
        )
        print(f"{f'Localizer.solve (built once), {n} robots':<48} {t * 1e3:>12.3f}")


if __name__ == "__main__":
    main()
