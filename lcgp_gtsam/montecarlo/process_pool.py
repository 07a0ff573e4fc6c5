"""The one local process pool of the package: Monte Carlo chunks, studies and executions.

:func:`start_pool` starts worker processes that ignore Ctrl-C (only the parent decides what an
interrupt means) and die with the parent (a ``kill -9`` of the parent leaves no worker behind).
:func:`finished` yields ``(key, result)`` of every submitted task as it finishes; when the
caller stops early (an interrupt or a failure), the running tasks are terminated, the others
cancelled and the pool shut down before the interrupt reaches the caller.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
from collections.abc import Callable, Hashable, Iterator, Mapping
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, TypeVar

K = TypeVar("K", bound=Hashable)
R = TypeVar("R")


def die_with_parent(parent: int) -> None:
    """Linux: have the kernel stop this worker when the parent dies (e.g. ``kill -9``).

    Without it a killed run leaves its pool workers blocked on their task queue forever.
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


def mp_context() -> multiprocessing.context.BaseContext:
    """fork where available (workers inherit the imported modules: fast start), else spawn."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


def _init_worker(parent: int, initializer: Callable[..., None] | None, initargs: tuple) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent)
    if initializer is not None:
        initializer(*initargs)


def start_pool(
    workers: int, initializer: Callable[..., None] | None = None, initargs: tuple = ()
) -> ProcessPoolExecutor:
    """A pool of ``workers`` processes, each running ``initializer(*initargs)`` once."""
    return ProcessPoolExecutor(
        max_workers=max(1, workers),
        mp_context=mp_context(),
        initializer=_init_worker,
        initargs=(os.getpid(), initializer, initargs),
    )


def stop_workers(pool: ProcessPoolExecutor) -> None:
    """Terminate the workers (the tasks not started are cancelled by the shutdown)."""
    terminate = getattr(pool, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
        return
    for proc in list(getattr(pool, "_processes", {}).values()):  # older Pythons
        if proc.is_alive():
            proc.terminate()


def finished(
    pool: ProcessPoolExecutor, futures: Mapping[Future[Any], K]
) -> Iterator[tuple[K, Any]]:
    """``(key, result)`` of every future as it finishes (futures finishing together in key
    order); stopping early terminates the running tasks; the pool is shut down either way."""
    pending = set(futures)
    complete = False
    try:
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in sorted(done, key=lambda f: futures[f]):  # type: ignore[arg-type,return-value]
                yield futures[fut], fut.result()
        complete = True
    finally:
        if not complete:  # interrupted or failed: stop the running tasks too
            stop_workers(pool)
        pool.shutdown(wait=True, cancel_futures=True)
