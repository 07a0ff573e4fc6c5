"""The compiled LM against GTSAM's at settings other than the defaults: other relative and
absolute tolerances and iteration caps, each of which ends the iteration by another branch of
GTSAM's stopping rule. Every problem must stop after the same accepted steps at the same
estimate as ``gtsam.LevenbergMarquardtOptimizer`` (through the ``Localizer``)."""

from __future__ import annotations

import numpy as np
import pytest

from lcgp_gtsam.estimation.localizer import LMSettings, Localizer
from lcgp_gtsam.montecarlo.batched import solve_range_batch

TOL = 1e-6
SIGMA = 0.25
N_ANCHORS, N_UNKNOWN = 3, 3


def problems(seed: int, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``count`` random problems: positions (count, n, 2) in a 10 m square, the ranges of every
    pair (count, K) with Gaussian noise, and starts (count, m, 2) 1.5 m off the truth."""
    rng = np.random.default_rng(seed)
    n = N_ANCHORS + N_UNKNOWN
    pairs = np.array([(i, j) for i in range(n) for j in range(i + 1, n)])
    pos = rng.uniform(0.0, 10.0, (count, n, 2))
    true = np.linalg.norm(pos[:, pairs[:, 1]] - pos[:, pairs[:, 0]], axis=2)
    ranges = true + rng.normal(0.0, SIGMA, true.shape)
    start = pos[:, N_ANCHORS:] + rng.normal(0.0, 1.5, (count, N_UNKNOWN, 2))
    return pos, pairs, ranges, start


@pytest.mark.parametrize(
    "lm",
    [
        LMSettings(relative_tolerance=0.3),
        LMSettings(relative_tolerance=0.05),
        LMSettings(relative_tolerance=0.0, absolute_tolerance=0.5),
        LMSettings(max_iterations=3, relative_tolerance=0.0, absolute_tolerance=0.0),
        LMSettings(relative_tolerance=1e-2, absolute_tolerance=1e-2, max_iterations=5),
    ],
    ids=["rel0.3", "rel0.05", "abs0.5", "cap3", "mixed"],
)
def test_the_compiled_lm_stops_where_gtsam_stops_at_other_settings(lm):
    count = 150
    pos, pairs, ranges, start = problems(11, count)
    anchors = np.arange(N_ANCHORS + N_UNKNOWN) < N_ANCHORS
    sigmas = np.full(len(pairs), SIGMA)
    sol = solve_range_batch(
        pos,
        np.flatnonzero(~anchors),
        np.broadcast_to(pairs, (count, *pairs.shape)),
        np.full((count, len(pairs)), 1 / SIGMA),
        np.arange(count),
        ranges,
        start,
        max_iterations=lm.max_iterations,
        relative_tolerance=lm.relative_tolerance,
        absolute_tolerance=lm.absolute_tolerance,
    )
    iterations = []
    for b in range(count):
        ref = Localizer(anchors, pos[b, anchors], pairs, sigmas, lm=lm).solve(ranges[b], start[b])
        iterations.append(ref.iterations)
        assert sol.iterations[b] == ref.iterations, b
        np.testing.assert_allclose(sol.estimates[b], ref.estimates[~anchors], atol=TOL)
        assert sol.final_error[b] == pytest.approx(ref.final_error, rel=1e-9, abs=1e-12)
    if lm.max_iterations == 3:  # the cap ends every solve from these far starts
        assert set(iterations) == {3}
    else:  # the tolerance ends them: after different numbers of steps
        assert len(set(iterations)) > 1
