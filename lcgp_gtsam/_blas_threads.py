"""One BLAS thread for the many small matrices of planning and evaluation.

Planning and Monte Carlo evaluation factor thousands of matrices of a few hundred rows at most.
Multithreaded OpenBLAS gains nothing at that size and, when the other cores are busy (a second
process, the workers of an evaluation, anything else on the machine), its threads wait on each
other and a plan can take many times longer than with one thread (benchmarks/README.md).
``threadpoolctl`` sets the limit for the duration of a
call, for whichever BLAS numpy and scipy loaded, and restores it afterwards.
"""

from __future__ import annotations

from contextlib import AbstractContextManager

from threadpoolctl import threadpool_limits


def single_threaded_blas() -> AbstractContextManager:
    """A context in which BLAS and LAPACK calls run on one thread."""
    return threadpool_limits(limits=1, user_api="blas")
