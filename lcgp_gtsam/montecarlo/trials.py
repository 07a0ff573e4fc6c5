"""Monte Carlo trials: noisy ranges -> GTSAM Levenberg-Marquardt MAP solve, every timestep.

A *trial* k walks the whole plan, t = 0 .. T-1: at each timestep it draws a noisy range for every
measured pair from the scenario's noise model and solves the MAP localization problem of
docs/localizability.md section 4 with the timestep's
:class:`~lcgp_gtsam.estimation.localizer.Localizer` (``RangeFactor2/3`` per measured pair with
sigma = noise.factor_sigma(true length) and the law's loss, ``PriorFactorPoint`` sigma 1e-6 on
each anchor, the package's LM settings). The trial is one task, because the "previous" start
needs the previous timestep's estimate. How trials are spread over processes or a Dask cluster is
:mod:`lcgp_gtsam.montecarlo.executors`' business. With ``solver="batched"`` the same problems
are solved by :mod:`lcgp_gtsam.montecarlo.batched` instead, all the solves of a chunk of trials
in one compiled call (:func:`run_trials_batched`), from the same draws.

Reproducibility is the design constraint: trial k uses the generator
``default_rng(SeedSequence(seed).spawn(N)[k])`` and nothing else, so its numbers depend only on
(seed, k) - not on N, on the number of workers, on chunking, nor on resuming. Per trial the draws
are made in one fixed order:

1. ``z = noise.sample(L, rng)`` once, with ``L`` the true lengths of every measured pair of
   every timestep, shape (ensemble, sum_t E_t), timestep-major along the second axis
   (``E_t`` pairs of timestep t in :func:`measured_pairs` order); ensemble is 1, or 10 for the
   paper's variant;
2. with ``init="perturbed"`` only: ``rng.standard_normal((ensemble, T, m, d)) * init_sigma``,
   added to the true non-anchor positions as the LM start.

With NLOS effects in the noise (``RangeNoise.needs_world``) the draw of 1. gets the ``blocked``
mask of the pairs whose segment crosses an obstacle (computed once in the setup). With another
estimator model than the simulated noise (``range_model``) the Localizer uses its sigmas, robust
kernel and known bias. The trajectory estimators (``smoothing``, ``isam2``) run from
:mod:`lcgp_gtsam.montecarlo.trajectory_trials` on the same setup (``trajectory`` set), with
the same draws 1. and 2. followed by the odometry noise.

Everything that does not depend on the noise is computed once per timestep and shared by all
trials: measured pairs, true lengths, noise sigmas, the FIM measures (whether F_t is singular)
and - per worker process - the timestep's ``Localizer`` (keys, noise models, anchor priors) and
the true-position start ``Values``.
"""

from __future__ import annotations

import hashlib
import threading
from collections.abc import Sequence
from typing import Any

import gtsam
import numpy as np

from lcgp_gtsam._blas_threads import single_threaded_blas
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.fim import fim_profile
from lcgp_gtsam.estimation.graph import measured_pairs, pair_distances
from lcgp_gtsam.estimation.localizer import LMSettings, LocalizationStatus, Localizer
from lcgp_gtsam.model.noise import RangeModel, RangeNoise
from lcgp_gtsam.montecarlo.line_of_sight import blocked_pairs
from lcgp_gtsam.montecarlo.odometry import DEFAULT_ODOMETRY_SIGMA
from lcgp_gtsam.montecarlo.trial_setup import ChunkResult, TrialSetup

INITS = ("truth", "previous", "perturbed")
#: The MAP solvers of the trials: GTSAM per solve (the reference, the default) or the batched
#: compiled Levenberg-Marquardt of :mod:`lcgp_gtsam.montecarlo.batched`.
SOLVERS = ("gtsam", "batched")
#: The paper's Table I averages this many noisy solves per timestep into one estimate.
PAPER_ENSEMBLE = 10
#: Per-process solvers kept at once (one per setup; evaluations of a few plans at a time).
_CACHE_SIZE = 4


def _fingerprint(*arrays: np.ndarray, extra: str = "") -> str:
    h = hashlib.sha256(extra.encode())
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def make_setup(
    trajectories: np.ndarray,
    anchors: np.ndarray,
    sensing_radius: float,
    noise: RangeNoise,
    *,
    init: str,
    init_sigma: float,
    paper_metrics: bool,
    solver: str = "gtsam",
    range_model: RangeModel | None = None,
    obstacles: Any = None,
    estimator: str = "snapshot",
    odometry_sigma: float = DEFAULT_ODOMETRY_SIGMA,
) -> TrialSetup:
    """Per-timestep precomputation shared by every trial (and the FIM measures for the metrics).

    ``range_model``: the estimator's model when it differs from the matched one (its sigmas,
    kernel and bias are used); ``obstacles``: the shapely footprints NLOS ranges cross (used
    when the noise has NLOS effects); ``estimator``: "snapshot" or a trajectory estimator of
    :mod:`lcgp_gtsam.montecarlo.trajectory_trials` (``singular`` then marks the timesteps the
    trajectory graph leaves undetermined). Raises ``InputError`` for coincident robots within
    range (undefined FIM).
    """
    traj = np.asarray(trajectories, float)
    positions = np.ascontiguousarray(np.transpose(traj, (1, 0, 2)))
    T = positions.shape[0]
    lambda_min, trace_inv = fim_profile(traj, anchors, sensing_radius, noise)
    singular = ~np.isfinite(trace_inv)  # +inf exactly where F_t is singular (spectral_measures)
    per_t = [measured_pairs(positions[t], sensing_radius) for t in range(T)]
    offsets = np.zeros(T + 1, dtype=np.int64)
    offsets[1:] = np.cumsum([len(p) for p in per_t])
    pairs = np.concatenate(per_t).astype(np.int64) if T else np.zeros((0, 2), np.int64)
    lengths = (
        np.concatenate([pair_distances(positions[t], p) for t, p in enumerate(per_t)])
        if T
        else np.zeros(0)
    )
    if range_model is None:  # a law that is not least squares needs its own factors
        range_model = RangeModel.unless_least_squares(noise)
    weights_of = noise if range_model is None else range_model
    sigmas = np.asarray(weights_of.factor_sigma(lengths), dtype=float).reshape(-1)
    blocked = None
    if obstacles is not None and noise.needs_world:
        blocked = np.concatenate(
            [blocked_pairs(obstacles, positions[t], p) for t, p in enumerate(per_t)]
        )
    steps = np.arange(T - 1 if paper_metrics else T, dtype=np.int64)
    ensemble = PAPER_ENSEMBLE if paper_metrics else 1
    if solver not in SOLVERS:
        raise InputError("solver", f"unknown solver {solver!r} (use {' or '.join(SOLVERS)})")
    trajectory = None
    anc = np.asarray(anchors, bool)
    if estimator != "snapshot":
        from lcgp_gtsam.montecarlo.trajectory_trials import (
            trajectory_options,
            undetermined_timesteps,
        )

        trajectory = trajectory_options(
            positions, anc, offsets, pairs, sigmas, estimator, odometry_sigma
        )
        singular = undetermined_timesteps(trajectory, anc)
    # extras only when not at their defaults, so that the default setup keeps its token
    extra = f"{noise.law_key()}|{init}|{init_sigma!r}|{ensemble}"
    extra += "" if solver == "gtsam" else f"|{solver}"
    extra += "" if noise.ideal else f"|{noise!r}"
    extra += "" if range_model is None else f"|{range_model!r}"
    extra += "" if trajectory is None else f"|{estimator}|{float(odometry_sigma)!r}"
    token = _fingerprint(
        positions,
        anchors.astype(np.int8),
        pairs,
        lengths,
        sigmas,
        steps,
        *(() if blocked is None else (blocked,)),
        extra=extra,
    )
    return TrialSetup(
        token=token,
        positions=positions,
        anchors=np.asarray(anchors, bool),
        offsets=offsets,
        pairs=pairs,
        lengths=lengths,
        sigmas=sigmas,
        noise=noise,
        lambda_min=lambda_min,
        trace_inv=trace_inv,
        singular=singular,
        steps=steps,
        init=init,
        init_sigma=float(init_sigma),
        ensemble=ensemble,
        solver=solver,
        range_model=range_model,
        blocked=blocked,
        trajectory=trajectory,
    )


# ---------------------------------------------------------------------------------------------
# The solver: one Localizer per evaluated timestep, built once per process and setup.


class _Solver:
    """The GTSAM side of one setup that every trial reuses: per evaluated, non-singular
    timestep t its ``Localizer`` and the ``Values`` of the true positions (the "truth" start)."""

    def __init__(self, setup: TrialSetup) -> None:
        self.setup = setup
        pos = setup.positions
        anchors = setup.anchors
        na = setup.nonanchors
        contiguous = na.size > 0 and bool(np.all(np.diff(na) == 1))
        #: Rows of the non-anchors in a Localizer's (n, d) estimates (a slice when contiguous).
        self.nonanchor_rows: slice | np.ndarray = slice(na[0], na[-1] + 1) if contiguous else na
        self.localizers: dict[int, Localizer] = {}
        self.truth_values: dict[int, gtsam.Values] = {}
        for t in setup.steps.tolist():
            if setup.singular[t]:
                continue
            a, b = int(setup.offsets[t]), int(setup.offsets[t + 1])
            loc = Localizer(
                anchors,
                pos[t, anchors],
                setup.pairs[a:b],
                setup.sigmas[a:b],
                range_model=setup.range_model,
            )
            self.localizers[t] = loc
            self.truth_values[t] = loc.start_values(pos[t, ~anchors])


_CACHE: dict[str, _Solver] = {}
_CACHE_LOCK = threading.Lock()


def solver_for(setup: TrialSetup) -> _Solver:
    """The process-wide solver of ``setup`` (built on first use; Dask threads share it)."""
    with _CACHE_LOCK:
        solver = _CACHE.get(setup.token)
        if solver is None:
            if len(_CACHE) >= _CACHE_SIZE:
                _CACHE.clear()
            solver = _CACHE[setup.token] = _Solver(setup)
        return solver


def run_trial(
    setup: TrialSetup, seed: np.random.SeedSequence
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All evaluated timesteps of one trial: (S, m, d) estimates, (S,) status, (S,) iterations.

    With an ensemble (paper variant) the estimate of a timestep is the mean of the ensemble's
    localized solves; its status is max_iterations if one of those ran out of iterations, else
    converged, and unlocalizable / failed when none localized. ``init="previous"`` starts every
    solve of t at the estimate of t-1 (the ensemble mean), or, if t-1 was not localized, at the
    most recent estimate; truth at t = 0.
    """
    solver = solver_for(setup)
    rng = np.random.default_rng(seed)
    ens = setup.ensemble
    shape = (ens, setup.lengths.shape[0])
    z = setup.noise.sample(np.broadcast_to(setup.lengths, shape), rng, blocked=setup.blocked)
    T = setup.positions.shape[0]
    na = setup.nonanchors
    m, d = na.shape[0], setup.dimension
    truth = setup.positions[:, na]  # (T, m, d)
    rows = solver.nonanchor_rows
    perturb = None
    if setup.init == "perturbed":
        perturb = rng.standard_normal((ens, T, m, d)) * setup.init_sigma
    S = setup.steps.shape[0]
    est_out = np.full((S, m, d), np.nan)
    status_out = np.full(S, LocalizationStatus.UNLOCALIZABLE.code, dtype=np.int8)
    iter_out = np.zeros(S, dtype=np.int32)
    last: np.ndarray | None = None  # most recent estimate, for init="previous"
    for k, t in enumerate(setup.steps.tolist()):
        if setup.singular[t]:
            continue
        loc = solver.localizers[t]
        a, b = int(setup.offsets[t]), int(setup.offsets[t + 1])
        if setup.init == "previous" and last is not None:
            shared_start: gtsam.Values | None = loc.start_values(last)
        elif setup.init == "perturbed":
            shared_start = None
        else:
            shared_start = solver.truth_values[t]
        good: list[np.ndarray] = []
        statuses: set[LocalizationStatus] = set()
        iters = 0
        for s in range(ens):
            if shared_start is None:
                start = loc.start_values(truth[t] + perturb[s, t])  # type: ignore[index]
            else:
                start = shared_start
            res = loc.solve(z[s, a:b], start)
            iters += res.iterations
            statuses.add(res.status)
            if res.status.localized:
                good.append(res.estimates[rows])
        iter_out[k] = iters
        if good:
            est_out[k] = good[0] if len(good) == 1 else np.mean(good, axis=0)
            worst = (
                LocalizationStatus.MAX_ITERATIONS
                if LocalizationStatus.MAX_ITERATIONS in statuses
                else LocalizationStatus.CONVERGED
            )
            last = est_out[k]
        else:
            worst = (
                LocalizationStatus.UNLOCALIZABLE
                if LocalizationStatus.UNLOCALIZABLE in statuses
                else LocalizationStatus.FAILED
            )
        status_out[k] = worst.code
    return est_out, status_out, iter_out


def run_chunk(
    setup: TrialSetup, trials: Sequence[int], seeds: Sequence[np.random.SeedSequence]
) -> ChunkResult:
    """Run several trials in a row (the unit of parallel work and of the chunk files); with
    ``setup.solver == "batched"`` all their solves in one call (:func:`run_trials_batched`)."""
    if setup.solver == "batched":  # compiled code, no BLAS
        est, status, iters = run_trials_batched(setup, seeds)
        return ChunkResult(
            trials=np.asarray(trials, dtype=np.int64),
            estimates=est,
            status=status,
            iterations=iters,
        )
    trial_ids = np.asarray(trials, dtype=np.int64)
    if setup.trajectory is not None:
        from lcgp_gtsam.montecarlo.trajectory_trials import run_trajectory_trial

        with single_threaded_blas():
            runs = [run_trajectory_trial(setup, s) for s in seeds]
        return ChunkResult(
            trials=trial_ids,
            estimates=np.stack([o[0] for o in runs]),
            status=np.stack([o[1] for o in runs]),
            iterations=np.stack([o[2] for o in runs]),
            nees=np.stack([o[3] for o in runs]),
        )
    with single_threaded_blas():  # small matrices, often beside other workers
        outs = [run_trial(setup, s) for s in seeds]
    return ChunkResult(
        trials=trial_ids,
        estimates=np.stack([o[0] for o in outs]),
        status=np.stack([o[1] for o in outs]),
        iterations=np.stack([o[2] for o in outs]),
    )


# ---------------------------------------------------------------------------------------------
# The batched solver: every solve of a chunk of trials in one compiled call.


def _draws(
    setup: TrialSetup, seeds: Sequence[np.random.SeedSequence]
) -> tuple[np.ndarray, np.ndarray | None]:
    """Every trial's noisy ranges (N, ensemble, sum_t E_t) and LM start perturbations
    (N, ensemble, T, m, d) or None, drawn exactly as :func:`run_trial` draws them."""
    ens = setup.ensemble
    T, m, d = setup.positions.shape[0], setup.nonanchors.shape[0], setup.dimension
    shape = (ens, setup.lengths.shape[0])
    zs, perturbs = [], []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        lengths = np.broadcast_to(setup.lengths, shape)
        zs.append(setup.noise.sample(lengths, rng, blocked=setup.blocked))
        if setup.init == "perturbed":
            perturbs.append(rng.standard_normal((ens, T, m, d)) * setup.init_sigma)
    z = np.stack(zs).reshape(len(seeds), *shape)
    return z, (np.stack(perturbs) if perturbs else None)


def _combine(
    finite: np.ndarray, iters: np.ndarray, max_iterations: int
) -> tuple[np.ndarray, np.ndarray]:
    """One timestep's status and iterations per trial from its ensemble's solves, as
    :func:`run_trial` does: ``finite``/``iters`` (..., ens) -> codes (...), summed iterations
    (...). A finite solve is localized (max_iterations when it used every iteration); a trial
    is max_iterations if one of its localized solves is, converged if it has one, else failed
    (the batched solver has no unlocalizable solves: singular timesteps are not solved)."""
    any_max = (finite & (iters >= max_iterations)).any(axis=-1)
    code = np.where(
        finite.any(axis=-1),
        np.where(
            any_max, LocalizationStatus.MAX_ITERATIONS.code, LocalizationStatus.CONVERGED.code
        ),
        LocalizationStatus.FAILED.code,
    ).astype(np.int8)
    return code, iters.sum(axis=-1).astype(np.int32)


def run_trials_batched(
    setup: TrialSetup, seeds: Sequence[np.random.SeedSequence]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The trials of ``seeds`` with the batched solver: (N, S, m, d) estimates, (N, S) status,
    (N, S) iterations, the same quantities :func:`run_trial` gives per trial, from the same
    draws, by one call of :func:`~lcgp_gtsam.montecarlo.batched.solve_range_trials`. With
    "previous" starts each trial walks its timesteps in order there, every solve of timestep t
    started at the trial's latest localized estimate (the ensemble mean), the truth until it
    has one.
    """
    from lcgp_gtsam.montecarlo.batched import solve_range_trials

    lm = LMSettings()
    N = len(seeds)
    na = setup.nonanchors
    m, d = na.shape[0], setup.dimension
    S = setup.steps.shape[0]
    est_out = np.full((N, S, m, d), np.nan)
    status_out = np.full((N, S), LocalizationStatus.UNLOCALIZABLE.code, dtype=np.int8)
    iter_out = np.zeros((N, S), dtype=np.int32)
    solve_at = [(k, t) for k, t in enumerate(setup.steps.tolist()) if not setup.singular[t]]
    if N == 0 or not solve_at:
        return est_out, status_out, iter_out
    z, perturb = _draws(setup, seeds)
    ks = np.array([k for k, _ in solve_at], dtype=np.int64)
    sol = solve_range_trials(
        setup.positions,
        na,
        setup.pairs,
        1.0 / setup.sigmas,
        setup.offsets,
        np.array([t for _, t in solve_at], dtype=np.int64),
        z,
        perturb=perturb,
        previous=setup.init == "previous",
        max_iterations=lm.max_iterations,
        relative_tolerance=lm.relative_tolerance,
        absolute_tolerance=lm.absolute_tolerance,
    )
    est_out[:, ks] = sol.mean
    status_out[:, ks], iter_out[:, ks] = _combine(sol.finite, sol.iterations, lm.max_iterations)
    return est_out, status_out, iter_out
