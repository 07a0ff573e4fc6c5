"""Where study tasks run: in this process, in local worker processes, or on a Dask cluster.

:func:`run_tasks` yields ``(index, result)`` for every task as it finishes; the caller stores
results by index, so the order of completion never shows in the output. The local pool is the
package's one process pool (``montecarlo.process_pool``): workers ignore Ctrl-C and die with
the parent, and an interrupted run stops the workers (or cancels the Dask tasks) before the
interrupt reaches the caller.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from lcgp_gtsam.montecarlo.process_pool import finished, start_pool

T = TypeVar("T")
R = TypeVar("R")


def run_tasks(
    fn: Callable[[T], R], tasks: Sequence[T], *, workers: int = 1, client: Any = None
) -> Iterator[tuple[int, R]]:
    """``fn(task)`` for every task: on ``client`` (a ``dask.distributed.Client``), on up to
    ``workers`` local processes, or here. The pool is started and every task submitted before
    this returns (so no other thread exists yet when the workers fork)."""
    if not tasks:
        return iter(())
    if client is not None:
        return _run_dask(fn, tasks, client)
    if workers > 1 and len(tasks) > 1:
        return _run_processes(fn, tasks, workers)
    return ((k, fn(task)) for k, task in enumerate(tasks))


def _run_processes(
    fn: Callable[[T], R], tasks: Sequence[T], workers: int
) -> Iterator[tuple[int, R]]:
    pool = start_pool(min(workers, len(tasks)))
    return finished(pool, {pool.submit(fn, task): k for k, task in enumerate(tasks)})


def _run_dask(fn: Callable[[T], R], tasks: Sequence[T], client: Any) -> Iterator[tuple[int, R]]:
    from dask.distributed import as_completed

    futures = [client.submit(fn, task, pure=False) for task in tasks]
    index = {f.key: k for k, f in enumerate(futures)}

    def results() -> Iterator[tuple[int, R]]:
        try:
            for fut in as_completed(futures):
                yield index[fut.key], fut.result()
        finally:
            client.cancel([f for f in futures if not f.done()])

    return results()
