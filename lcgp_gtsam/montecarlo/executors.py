"""Where Monte Carlo trials run: in this process, in local worker processes, or on Dask.

Trials are grouped into *chunks* of consecutive trial indices (:func:`plan_chunks`), the unit of
parallel work and of the resumable chunk files. Each executor yields the
:class:`~lcgp_gtsam.montecarlo.trials.ChunkResult` of every chunk as it finishes; the caller
stores them by trial index, so the order of completion never affects the output, and because a
trial's numbers depend only on its seed, neither does the executor. Another simulation with
the same property (the closed-loop execution) passes its own chunk function (``run=``) and
gets its chunks' results the same way.

Interruption (Ctrl-C): worker processes ignore SIGINT, so only the parent reacts; it cancels
the chunks that have not started, terminates the workers still running one and shuts the pool
down. The chunks finished before the interruption are already on disk for ``--resume``. On Dask
the pending tasks are cancelled.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.montecarlo.process_pool import finished, start_pool
from lcgp_gtsam.montecarlo.trials import run_chunk, solver_for

Chunks = list[tuple[list[int], list[np.random.SeedSequence]]]
#: What runs one chunk: ``run(setup, indices, seeds)`` (default: the Monte Carlo trials'
#: :func:`~lcgp_gtsam.montecarlo.trials.run_chunk`; other simulations pass their own, a
#: module-level function so that it pickles).
ChunkRunner = Callable[[Any, Sequence[int], Sequence[np.random.SeedSequence]], Any]

#: Seconds to wait for a Dask scheduler (environment variable LCGP_DASK_TIMEOUT overrides).
DASK_TIMEOUT = 10.0


# ---------------------------------------------------------------------------------------------
# Chunk planning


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


#: Most trials per chunk the batched solver gets by default: few, large chunks keep the per-chunk
#: costs (task dispatch, chunk files) small, while a chunk of this many trials still takes only
#: seconds (resume granularity).
BATCHED_CHUNK_TRIALS = 200


def auto_chunk_trials(trials: int, parallelism: int, solver: str = "gtsam") -> int:
    """GTSAM: about four chunks per worker (load balance), at most 10 trials (resume
    granularity). Batched: one chunk per worker, at most :data:`BATCHED_CHUNK_TRIALS` trials
    (its solves are cheap, so per-chunk costs, dispatch and files, are what to keep small)."""
    workers = max(1, parallelism)
    if solver == "batched":
        return max(1, min(BATCHED_CHUNK_TRIALS, math.ceil(trials / workers)))
    return max(1, min(10, math.ceil(trials / (4 * workers))))


# ---------------------------------------------------------------------------------------------
# In this process


def run_serial(setup: Any, chunks: Chunks, run: ChunkRunner | None = None) -> Iterator[Any]:
    """One chunk after the other in the calling process."""
    for trials, seeds in chunks:
        yield (run or run_chunk)(setup, trials, seeds)


# ---------------------------------------------------------------------------------------------
# Local worker processes

_WORKER_SETUP: Any = None
_WORKER_RUN: ChunkRunner | None = None


def _init_worker(setup: Any, run: ChunkRunner | None = None) -> None:
    global _WORKER_SETUP, _WORKER_RUN
    _WORKER_SETUP, _WORKER_RUN = setup, run
    if run is None and setup.solver == "gtsam" and setup.trajectory is None:
        solver_for(setup)  # build the GTSAM structures while the parent is still submitting


def _worker_chunk(trials: Sequence[int], seeds: Sequence[np.random.SeedSequence]) -> Any:
    assert _WORKER_SETUP is not None
    return (_WORKER_RUN or run_chunk)(_WORKER_SETUP, trials, seeds)


def run_processes(
    setup: Any, chunks: Chunks, workers: int, run: ChunkRunner | None = None
) -> Iterator[Any]:
    """Local worker processes, one chunk of trials per task, the setup sent once per worker.

    The pool is started and every task submitted before this returns (before the caller opens
    its progress bar, whose monitor thread should not exist yet when the workers fork).
    """
    pool = start_pool(min(workers, len(chunks)), _init_worker, (setup, run))
    futures = {
        pool.submit(_worker_chunk, trials, seeds): k for k, (trials, seeds) in enumerate(chunks)
    }
    return (chunk for _, chunk in finished(pool, futures))


# ---------------------------------------------------------------------------------------------
# Dask


def connect_dask(address: str) -> Any:
    """A ``dask.distributed.Client`` for ``address``; ``InputError`` when that is impossible."""
    try:
        from dask.distributed import Client
    except ImportError:
        raise InputError(
            "dask", "dask.distributed is not installed (pip install 'lcgp-gtsam[dask]')"
        ) from None
    timeout = float(os.environ.get("LCGP_DASK_TIMEOUT", DASK_TIMEOUT))
    try:
        return Client(address, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        problem = str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__
        raise InputError("dask", f"cannot connect to {address}: {problem}") from None


def dask_client(dask: Any) -> tuple[Any, bool]:
    """(client, owned) for ``dask``: a scheduler address (a new client, owned: closed after
    the run) or a ``dask.distributed.Client`` (used as it is and left open)."""
    if isinstance(dask, str):
        if not dask.strip():
            raise InputError("dask", "is an empty address")
        return connect_dask(dask), True
    if callable(getattr(dask, "submit", None)) and callable(getattr(dask, "scatter", None)):
        return dask, False
    raise InputError(
        "dask",
        f"expected a scheduler address or a dask.distributed.Client, got {type(dask).__name__}",
    )


def dask_threads(client: Any) -> int:
    """Total worker threads of a Dask cluster (the parallelism chunking should aim at)."""
    try:
        return max(1, int(sum(client.nthreads().values())))
    except Exception:  # a cluster still starting up: any positive guess works
        return 1


def _dask_chunk(
    setup: Any,
    trials: Sequence[int],
    seeds: Sequence[np.random.SeedSequence],
    run: ChunkRunner | None = None,
) -> Any:
    return (run or run_chunk)(setup, trials, seeds)


def run_dask(
    setup: Any, chunks: Chunks, client: Any, run: ChunkRunner | None = None
) -> Iterator[Any]:
    """A Dask cluster: the setup scattered once to every worker, one task per chunk."""
    from dask.distributed import as_completed

    setup_future = client.scatter(setup, broadcast=True, hash=False)
    futures = [
        client.submit(_dask_chunk, setup_future, trials, seeds, run, pure=False)
        for trials, seeds in chunks
    ]

    def results() -> Iterator[Any]:
        try:
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            client.cancel([f for f in futures if not f.done()])

    return results()
