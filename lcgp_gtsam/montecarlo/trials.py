"""Monte Carlo trials: noisy ranges -> GTSAM Levenberg-Marquardt MAP solve, every timestep.

A *trial* k walks the whole plan, t = 0 .. T-1: at each timestep it draws a noisy range for every
measured pair from the scenario's noise model and solves the MAP localization problem of
localizability.md section 4 (``RangeFactor2/3`` per measured pair with sigma = noise.std(true
length), ``PriorFactorPoint`` sigma 1e-6 on each anchor, LM with the tolerances of
:func:`lcgp_gtsam.estimation.localize`). The trial is one task, because the "previous" start
needs the previous timestep's estimate.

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

Everything that does not depend on the noise is computed once per timestep and shared by all
trials: measured pairs, true lengths, noise sigmas, the singularity of F_t, and - per worker
process - the GTSAM keys, noise models, anchor prior factors and the true-position ``Values``.
Per solve the remaining work is building the range factors (their measurement is immutable in
GTSAM) and the LM run itself.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from typing import Any

import gtsam
import numpy as np

from lcgp_gtsam._blas_threads import single_threaded_blas
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.fim import fim_batch, is_singular_spectrum
from lcgp_gtsam.estimation.graph import measured_pairs, norm_last, robot_key
from lcgp_gtsam.estimation.localize import ANCHOR_SIGMA, make_lm_params
from lcgp_gtsam.estimation.localize import MAX_ITERATIONS as LM_MAX_ITERATIONS
from lcgp_gtsam.model.noise import RangeNoise

INITS = ("truth", "previous", "perturbed")
#: The paper's Table I averages this many noisy solves per timestep into one estimate.
PAPER_ENSEMBLE = 10
#: Status codes stored in the result arrays (index = code); names match LocalizationStatus.
STATUS_NAMES = ("converged", "max_iterations", "unlocalizable", "failed")
CONVERGED, MAX_ITERATIONS, UNLOCALIZABLE, FAILED = range(4)
# LM settings are estimation.localize's own (make_lm_params, LM_MAX_ITERATIONS, ANCHOR_SIGMA).


@dataclass(frozen=True)
class TrialSetup:
    """Everything a worker needs to run trials: plain numpy data, cheap to pickle once.

    ``positions`` (T, n, d) true positions; ``pairs``/``lengths``/``sigmas`` the measured pairs
    of all timesteps concatenated, timestep t at ``offsets[t]:offsets[t+1]``; ``singular[t]``
    whether F_t is singular (no solve then); ``steps`` the evaluated timesteps. ``token`` is a
    content hash, the key of the per-process cache of GTSAM objects.
    """

    token: str
    positions: np.ndarray
    anchors: np.ndarray
    offsets: np.ndarray
    pairs: np.ndarray
    lengths: np.ndarray
    sigmas: np.ndarray
    noise: RangeNoise
    singular: np.ndarray
    steps: np.ndarray
    init: str
    init_sigma: float
    ensemble: int

    @property
    def nonanchors(self) -> np.ndarray:
        return np.flatnonzero(~self.anchors)

    @property
    def dimension(self) -> int:
        return int(self.positions.shape[2])


@dataclass
class ChunkResult:
    """Raw output of some trials: what a chunk file stores and what the metrics are made from.

    ``estimates`` (k, S, m, d): non-anchor estimates at the S evaluated timesteps (NaN when not
    localized); ``status`` (k, S) int8 codes of :data:`STATUS_NAMES`; ``iterations`` (k, S) LM
    iterations (summed over the ensemble).
    """

    trials: np.ndarray
    estimates: np.ndarray
    status: np.ndarray
    iterations: np.ndarray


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
) -> tuple[TrialSetup, np.ndarray]:
    """Per-timestep precomputation; returns the setup and the FIMs (T, D, D) for the metrics.

    Raises ``InputError`` for coincident robots within range (undefined FIM) via ``fim_batch``.
    """
    positions = np.ascontiguousarray(np.transpose(np.asarray(trajectories, float), (1, 0, 2)))
    T = positions.shape[0]
    fims = fim_batch(positions, anchors, sensing_radius, noise)
    if fims.shape[1]:
        lam = np.linalg.eigvalsh(fims)
        singular = np.asarray(is_singular_spectrum(lam[:, 0], lam[:, -1]), dtype=bool)
    else:
        singular = np.zeros(T, dtype=bool)
    per_t = [measured_pairs(positions[t], sensing_radius) for t in range(T)]
    offsets = np.zeros(T + 1, dtype=np.int64)
    offsets[1:] = np.cumsum([len(p) for p in per_t])
    pairs = np.concatenate(per_t).astype(np.int64) if T else np.zeros((0, 2), np.int64)
    t_of_pair = np.repeat(np.arange(T), np.diff(offsets))
    lengths = norm_last(positions[t_of_pair, pairs[:, 0]] - positions[t_of_pair, pairs[:, 1]])
    sigmas = np.asarray(noise.std(lengths), dtype=float).reshape(-1)
    steps = np.arange(T - 1 if paper_metrics else T, dtype=np.int64)
    ensemble = PAPER_ENSEMBLE if paper_metrics else 1
    token = _fingerprint(
        positions,
        anchors.astype(np.int8),
        pairs,
        lengths,
        sigmas,
        steps,
        extra=f"{noise.model}|{noise.sigma!r}|{init}|{init_sigma!r}|{ensemble}",
    )
    setup = TrialSetup(
        token=token,
        positions=positions,
        anchors=np.asarray(anchors, bool),
        offsets=offsets,
        pairs=pairs,
        lengths=lengths,
        sigmas=sigmas,
        noise=noise,
        singular=singular,
        steps=steps,
        init=init,
        init_sigma=float(init_sigma),
        ensemble=ensemble,
    )
    return setup, fims


# ---------------------------------------------------------------------------------------------
# The solver: GTSAM objects built once per process and setup.


class _Solver:
    """GTSAM pieces of one setup that every trial reuses (keys, noise models, priors, Values)."""

    def __init__(self, setup: TrialSetup) -> None:
        self.setup = setup
        pos = setup.positions
        T, n, d = pos.shape
        self.d = d
        self.keys = [robot_key(i) for i in range(n)]
        self.na = setup.nonanchors.tolist()
        self.na_keys = [self.keys[i] for i in self.na]
        self.factor = gtsam.RangeFactor2 if d == 2 else gtsam.RangeFactor3
        self.at = "atPoint2" if d == 2 else "atPoint3"
        iso = gtsam.noiseModel.Isotropic.Sigma
        anchor_noise = iso(d, ANCHOR_SIGMA)
        prior = gtsam.PriorFactorPoint2 if d == 2 else gtsam.PriorFactorPoint3
        anchor_idx = np.flatnonzero(setup.anchors).tolist()
        self.keypairs: list[list[tuple[int, int]]] = []
        self.models: list[list[Any]] = []
        self.priors: list[list[Any]] = []
        self.truth_values: list[gtsam.Values | None] = []
        shared = (
            iso(1, float(setup.sigmas[0])) if setup.noise.gamma == 1 and len(setup.sigmas) else None
        )
        steps = set(setup.steps.tolist())
        for t in range(T):
            a, b = int(setup.offsets[t]), int(setup.offsets[t + 1])
            kp = [(self.keys[i], self.keys[j]) for i, j in setup.pairs[a:b].tolist()]
            self.keypairs.append(kp)
            if shared is not None:
                self.models.append([shared] * len(kp))
            else:
                self.models.append([iso(1, s) for s in setup.sigmas[a:b].tolist()])
            self.priors.append(
                [prior(self.keys[i], pos[t, i].copy(), anchor_noise) for i in anchor_idx]
            )
            needs_values = t in steps and not setup.singular[t]
            self.truth_values.append(self.values(t, pos[t, self.na]) if needs_values else None)
        self.params = make_lm_params()

    def values(self, t: int, start_na: np.ndarray) -> gtsam.Values:
        """LM start: anchors at their true positions, non-anchors at ``start_na`` (m, d)."""
        pos = self.setup.positions[t]
        vals = gtsam.Values()
        insert = vals.insert
        anchors = self.setup.anchors
        for i, k in enumerate(self.keys):
            if anchors[i]:
                insert(k, pos[i].copy())
        for k, p in zip(self.na_keys, start_na, strict=True):
            insert(k, np.array(p, dtype=float))
        return vals

    def solve(
        self, t: int, ranges: Sequence[float], start: gtsam.Values
    ) -> tuple[np.ndarray | None, int, int]:
        """One MAP solve at timestep t: (non-anchor estimates or None, status code, iterations)."""
        graph = gtsam.NonlinearFactorGraph()
        add = graph.add
        factor = self.factor
        for (ki, kj), z, model in zip(self.keypairs[t], ranges, self.models[t], strict=True):
            add(factor(ki, kj, z, model))
        for p in self.priors[t]:
            add(p)
        try:
            optimizer = gtsam.LevenbergMarquardtOptimizer(graph, start, self.params)
            result = optimizer.optimize()
        except RuntimeError as exc:  # GTSAM's exceptions arrive as RuntimeError
            return None, (UNLOCALIZABLE if "ndeterminant" in str(exc) else FAILED), 0
        at = getattr(result, self.at)
        est = np.array([at(k) for k in self.na_keys], dtype=float).reshape(-1, self.d)
        iterations = int(optimizer.iterations())
        if not (np.all(np.isfinite(est)) and math.isfinite(optimizer.error())):
            return None, FAILED, iterations
        status = MAX_ITERATIONS if iterations >= LM_MAX_ITERATIONS else CONVERGED
        return est, status, iterations


_CACHE: dict[str, _Solver] = {}
_CACHE_LOCK = threading.Lock()


def _solver_for(setup: TrialSetup) -> _Solver:
    """The process-wide solver of ``setup`` (built on first use; Dask threads share it)."""
    with _CACHE_LOCK:
        solver = _CACHE.get(setup.token)
        if solver is None:
            if len(_CACHE) >= 4:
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
    solver = _solver_for(setup)
    rng = np.random.default_rng(seed)
    ens = setup.ensemble
    z = setup.noise.sample(np.broadcast_to(setup.lengths, (ens, setup.lengths.shape[0])), rng)
    T = setup.positions.shape[0]
    na = setup.nonanchors
    m, d = na.shape[0], setup.dimension
    truth = setup.positions[:, na]  # (T, m, d)
    perturb = None
    if setup.init == "perturbed":
        perturb = rng.standard_normal((ens, T, m, d)) * setup.init_sigma
    S = setup.steps.shape[0]
    est_out = np.full((S, m, d), np.nan)
    status_out = np.full(S, UNLOCALIZABLE, dtype=np.int8)
    iter_out = np.zeros(S, dtype=np.int32)
    last: np.ndarray | None = None  # most recent estimate, for init="previous"
    zl = z.tolist()  # (ensemble, sum_t E_t) as nested lists: GTSAM takes Python floats
    for k, t in enumerate(setup.steps.tolist()):
        if setup.singular[t]:
            continue
        a, b = int(setup.offsets[t]), int(setup.offsets[t + 1])
        if setup.init == "previous" and last is not None:
            shared_start: gtsam.Values | None = solver.values(t, last)
        elif setup.init == "perturbed":
            shared_start = None
        else:
            shared_start = solver.truth_values[t]
        good: list[np.ndarray] = []
        codes: list[int] = []
        iters = 0
        for s in range(ens):
            if shared_start is None:
                start = solver.values(t, truth[t] + perturb[s, t])  # type: ignore[index]
            else:
                start = shared_start
            est, code, it = solver.solve(t, zl[s][a:b], start)
            iters += it
            codes.append(code)
            if est is not None:
                good.append(est)
        iter_out[k] = iters
        if good:
            est_out[k] = good[0] if len(good) == 1 else np.mean(good, axis=0)
            status_out[k] = MAX_ITERATIONS if MAX_ITERATIONS in codes else CONVERGED
            last = est_out[k]
        else:
            status_out[k] = UNLOCALIZABLE if UNLOCALIZABLE in codes else FAILED
    return est_out, status_out, iter_out


def run_chunk(
    setup: TrialSetup, trials: Sequence[int], seeds: Sequence[np.random.SeedSequence]
) -> ChunkResult:
    """Run several trials in a row (the unit of parallel work and of the chunk files)."""
    with single_threaded_blas():  # small matrices, often beside other workers
        outs = [run_trial(setup, s) for s in seeds]
    return ChunkResult(
        trials=np.asarray(trials, dtype=np.int64),
        estimates=np.stack([o[0] for o in outs]),
        status=np.stack([o[1] for o in outs]),
        iterations=np.stack([o[2] for o in outs]),
    )


# ---------------------------------------------------------------------------------------------
# Executors. Each yields ChunkResults as they finish; the caller stores them by trial index, so
# the order of completion never affects the output.

_WORKER_SETUP: TrialSetup | None = None


def _die_with_parent(parent: int) -> None:
    """Linux: have the kernel stop this worker when the parent dies (e.g. ``kill -9``).

    Without it a killed evaluation leaves its pool workers blocked on their task queue forever.
    Best effort: silently skipped where ``prctl`` is unavailable.
    """
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)


def _init_worker(setup: TrialSetup, parent: int) -> None:
    global _WORKER_SETUP
    _die_with_parent(parent)
    _WORKER_SETUP = setup
    _solver_for(setup)  # build the GTSAM structures while the parent is still submitting


def _worker_chunk(trials: Sequence[int], seeds: Sequence[np.random.SeedSequence]) -> ChunkResult:
    assert _WORKER_SETUP is not None
    return run_chunk(_WORKER_SETUP, trials, seeds)


def _dask_chunk(
    setup: TrialSetup, trials: Sequence[int], seeds: Sequence[np.random.SeedSequence]
) -> ChunkResult:
    return run_chunk(setup, trials, seeds)


Chunks = list[tuple[list[int], list[np.random.SeedSequence]]]


def run_serial(setup: TrialSetup, chunks: Chunks) -> Iterator[ChunkResult]:
    for trials, seeds in chunks:
        yield run_chunk(setup, trials, seeds)


def _mp_context() -> multiprocessing.context.BaseContext:
    """fork where available (workers inherit the imported modules: fast start), else spawn."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


def run_processes(setup: TrialSetup, chunks: Chunks, workers: int) -> Iterator[ChunkResult]:
    """Local worker processes, one chunk of trials per task, the setup sent once per worker.

    The pool is started and every task submitted before this returns (before the caller opens
    its progress bar, whose monitor thread should not exist yet when the workers fork).
    """
    workers = max(1, min(workers, len(chunks)))
    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=_mp_context(),
        initializer=_init_worker,
        initargs=(setup, os.getpid()),
    )
    pending = {pool.submit(_worker_chunk, trials, seeds) for trials, seeds in chunks}

    def results() -> Iterator[ChunkResult]:
        nonlocal pending
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield fut.result()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)

    return results()


def connect_dask(address: str) -> Any:
    """A ``dask.distributed.Client`` for ``address``; ``InputError`` when that is impossible."""
    try:
        from dask.distributed import Client
    except ImportError:
        raise InputError(
            "--dask", "dask.distributed is not installed (pip install 'lcgp-gtsam[dask]')"
        ) from None
    try:
        return Client(address, timeout=float(os.environ.get("LCGP_DASK_TIMEOUT", "10")))
    except (OSError, TimeoutError, ValueError) as exc:
        problem = str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__
        raise InputError("--dask", f"cannot connect to {address}: {problem}") from None


def dask_threads(client: Any) -> int:
    """Total worker threads of a Dask cluster (the parallelism chunking should aim at)."""
    try:
        return max(1, int(sum(client.nthreads().values())))
    except Exception:  # a cluster still starting up: any positive guess works
        return 1


def run_dask(setup: TrialSetup, chunks: Chunks, client: Any) -> Iterator[ChunkResult]:
    """A Dask cluster: the setup scattered once to every worker, one task per chunk."""
    from dask.distributed import as_completed

    setup_future = client.scatter(setup, broadcast=True, hash=False)
    futures = [
        client.submit(_dask_chunk, setup_future, trials, seeds, pure=False)
        for trials, seeds in chunks
    ]

    def results() -> Iterator[ChunkResult]:
        try:
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            client.cancel([f for f in futures if not f.done()])

    return results()


def plan_chunks(
    todo: Sequence[int], seeds: Sequence[np.random.SeedSequence], chunk_trials: int
) -> Chunks:
    """Split the trials still to run into consecutive groups of at most ``chunk_trials``."""
    chunks: Chunks = []
    run: list[int] = []
    for k in todo:
        if run and (len(run) >= chunk_trials or k != run[-1] + 1):
            chunks.append((run, [seeds[i] for i in run]))
            run = []
        run.append(k)
    if run:
        chunks.append((run, [seeds[i] for i in run]))
    return chunks


def auto_chunk_trials(trials: int, parallelism: int) -> int:
    """About four chunks per worker (load balance), at most 10 trials (resume granularity)."""
    return max(1, min(10, math.ceil(trials / (4 * max(1, parallelism)))))
