"""Monte Carlo trials of the trajectory estimators: batch smoothing and ISAM2 with odometry.

A trajectory trial k draws, from ``default_rng(SeedSequence(seed).spawn(N)[k])`` and in this
order: the noisy ranges of every measured pair of every timestep (exactly the snapshot trial's
draw, so trial k of both estimators sees the same ranges), with ``init="perturbed"`` the start
perturbation (also the snapshot's draw), then the odometry noise
(:func:`~lcgp_gtsam.montecarlo.odometry.simulate_odometry`). It then estimates the whole
trajectory with :func:`~lcgp_gtsam.estimation.smoother.smooth_trajectory`: ``smoothing`` is one
batch Levenberg-Marquardt solve, ``isam2`` one ISAM2 update per timestep (the estimate at t is
the filtered one). The output has the snapshot trial's form - (S, m, d) estimates, (S,) status
codes, (S,) iterations - so metrics, chunk files, resume and executors treat both alike, plus
(S, m) the NEES of each estimate with its own marginal covariance.

Starts: ``truth`` the true positions; ``perturbed`` truth plus the perturbation; ``previous``
dead reckoning, as a robot would start: the true positions at t = 0, then each robot's start at
t + 1 is its start at t plus its measured odometry.

Which timesteps can be localized at all is decided once per setup from the true positions
(:func:`~lcgp_gtsam.estimation.smoother.first_determined`), as the snapshot evaluation decides
it from the true FIM: a timestep is unlocalizable when one of its non-anchors is not determined
by the smoothing graph (``smoothing``) or by the graph up to t (``isam2``). Its estimates are
then NaN for every non-anchor, as for a singular snapshot FIM, so availability means the same
for all estimators. ``iterations``: the batch solve's LM iterations at every timestep
(``smoothing``), the ISAM2 updates run at that timestep (``isam2``).
"""

from __future__ import annotations

import numpy as np

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.consistency import nees
from lcgp_gtsam.estimation.localizer import LocalizationStatus
from lcgp_gtsam.estimation.smoother import first_determined, smooth_trajectory
from lcgp_gtsam.montecarlo.odometry import simulate_odometry
from lcgp_gtsam.montecarlo.trial_setup import TrajectoryOptions, TrialSetup

#: The estimators of ``evaluate``: per-timestep MAP (the paper's), batch smoothing, ISAM2.
ESTIMATORS: tuple[str, ...] = ("snapshot", "smoothing", "isam2")


def _steps(setup: TrialSetup, z: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    off = setup.offsets
    return [
        (setup.pairs[a:b], z[a:b], setup.sigmas[a:b])
        for a, b in zip(off[:-1].tolist(), off[1:].tolist(), strict=True)
    ]


def trajectory_options(
    positions: np.ndarray,
    anchors: np.ndarray,
    offsets: np.ndarray,
    pairs: np.ndarray,
    sigmas: np.ndarray,
    estimator: str,
    odometry_sigma: float,
) -> TrajectoryOptions:
    """The options of a trajectory setup: determinacy at the true (T, n, d) ``positions`` of
    the measured ``pairs`` (timestep t at ``offsets[t]:offsets[t+1]``), every non-anchor with
    odometry at every step."""
    T, n, _ = positions.shape
    steps = [
        (pairs[a:b], np.ones(b - a), sigmas[a:b])
        for a, b in zip(offsets[:-1].tolist(), offsets[1:].tolist(), strict=True)
    ]
    has = np.broadcast_to(~anchors[None, :], (max(T - 1, 0), n))
    first = first_determined(anchors, positions, steps, has, causal=estimator == "isam2")
    return TrajectoryOptions(estimator, float(odometry_sigma), first)


def undetermined_timesteps(options: TrajectoryOptions, anchors: np.ndarray) -> np.ndarray:
    """(T,) whether a non-anchor of the timestep is not determined (no estimate there)."""
    first = options.determined_from
    T = first.shape[0]
    limit = np.arange(T)[:, None] if options.estimator == "isam2" else T - 1
    return np.asarray(((first > limit) & ~anchors[None, :]).any(axis=1), dtype=bool)


def run_trajectory_trial(
    setup: TrialSetup, seed: np.random.SeedSequence
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One trial of a trajectory setup: (S, m, d) estimates, (S,) status, (S,) iterations and
    (S, m) the NEES of each estimate with its marginal covariance (``gtsam.Marginals`` of the
    batch graph; for ISAM2 the filtered marginal right after the update of t)."""
    options = setup.trajectory
    if options is None:
        raise InputError("estimator", "not a trajectory setup (estimator snapshot)")
    rng = np.random.default_rng(seed)
    pos = setup.positions
    T, _, d = pos.shape
    anchors = setup.anchors
    na = setup.nonanchors
    m = na.shape[0]
    z = setup.noise.sample(setup.lengths[None, :], rng, blocked=setup.blocked)[0]
    init = pos.copy()
    if setup.init == "perturbed":
        init[:, na] += rng.standard_normal((1, T, m, d))[0] * setup.init_sigma
    odometry = simulate_odometry(pos, anchors, options.odometry_sigma, rng)
    if setup.init == "previous" and T > 1:
        init[1:, na] = pos[0, na] + np.cumsum(odometry[:, na], axis=0)
    res = smooth_trajectory(
        anchors,
        pos[:, anchors],
        _steps(setup, z),
        init,
        odometry=odometry,
        odometry_sigma=options.odometry_sigma,
        range_model=setup.range_model,
        method=options.method,
        determined_from=options.determined_from,
        marginals=True,
    )
    steps = setup.steps
    status = res.status[steps].astype(np.int8)
    est = res.estimates[steps][:, na]
    localized = np.isin(status, LocalizationStatus.localized_codes())
    est[~localized] = np.nan
    values = np.full(est.shape[:2], np.nan)
    if res.covariances is not None:
        values = nees(est - pos[steps][:, na], res.covariances[steps][:, na])
    if res.updates is not None:
        iterations = res.updates[steps].astype(np.int32)
    else:
        iterations = np.full(steps.shape[0], res.iterations, dtype=np.int32)
    return est, status, iterations, values
