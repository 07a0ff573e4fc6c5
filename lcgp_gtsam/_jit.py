"""The one way this package compiles its inner loops: numba's ``njit`` with fixed settings.

The planner's localizability check, its roadmap sweep and the batched Monte Carlo solver run
loops over small problems (a few dozen robots, a dozen neighbours) millions of times. In numpy
each of those loops is dozens of tiny array calls whose overhead dwarfs the arithmetic; compiled,
they run at the speed of the arithmetic. Every kernel of the package uses :func:`jit`:

* ``cache=True``: the machine code is kept on disk, so only the first run after an install or
  a change compiles. The cache folder is the user's cache, ``$XDG_CACHE_HOME/lcgp-gtsam/numba``
  (``~/.cache/lcgp-gtsam/numba``), not the package folder: files left there would outlive a
  ``pip uninstall`` and turn the folder into an empty namespace package that hides a later
  editable install. ``NUMBA_CACHE_DIR`` chooses another folder; where neither is writable,
  numba's own choice applies. Only this package's kernels use that folder;
* ``nogil=True``: a kernel releases the GIL, so threads of a Dask worker do not wait on it;
* ``error_model="numpy"``: a division by zero gives inf/NaN as in numpy, no exception, and
  no per-division check;
* no ``fastmath``: floating-point operations happen in the order written, so a kernel gives
  the same bits on every run and agrees with the numpy arithmetic it replaces.

Compiling takes seconds, so the first time a kernel of this package is compiled in a process
(its machine code is not in the cache yet: numba reports a compile only on a cache miss) one
INFO record announces it on the logger of this module, :data:`COMPILE_LOGGER`; the command
line shows that record even without ``-v``.
"""

from __future__ import annotations

import contextlib
import logging
import os
import tempfile
from collections.abc import Callable, Iterator
from functools import cache
from typing import Any, TypeVar, cast

import numba
from numba.core import event as numba_event

F = TypeVar("F", bound=Callable[..., Any])
_numba_config: Any = numba.config  # its settings are module attributes, untyped

#: The logger that announces the first compile of a process.
COMPILE_LOGGER = __name__
logger = logging.getLogger(COMPILE_LOGGER)

#: About how long compiling every kernel of a plan takes on a cold cache, in seconds, for the
#: announcement (benchmarks/README.md has the measured times).
COLD_COMPILE_SECONDS = 10


def compile_message() -> str:
    """The line that announces the first compile."""
    return (
        f"compiling the planner's kernels once (about {COLD_COMPILE_SECONDS} s; later runs "
        "load them from the cache)..."
    )


class _FirstCompile(numba_event.Listener):
    """Logs :func:`compile_message` when the first kernel of this package compiles."""

    announced = False

    def on_start(self, event: Any) -> None:
        if _FirstCompile.announced:
            return
        data = event.data if isinstance(event.data, dict) else {}
        func = getattr(data.get("dispatcher"), "py_func", None)
        if str(getattr(func, "__module__", "")).startswith("lcgp_gtsam."):
            _FirstCompile.announced = True
            logger.info(compile_message())

    def on_end(self, event: Any) -> None:
        return None


numba_event.register("numba:compile", _FirstCompile())


@cache
def cache_folder() -> str | None:
    """Where the kernels' machine code is kept: ``NUMBA_CACHE_DIR`` if set, else the user's
    cache folder if it is writable, else None (numba's default: next to the module)."""
    chosen = os.environ.get("NUMBA_CACHE_DIR")
    if chosen:
        return chosen
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    folder = os.path.join(base, "lcgp-gtsam", "numba")
    try:
        os.makedirs(folder, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return None
    return folder


@contextlib.contextmanager
def _cache_folder_for_this_package() -> Iterator[None]:
    # numba fixes a function's cache folder when caching is enabled, at decoration: setting
    # its CACHE_DIR around the decoration alone leaves every other package's numba as it was.
    previous = _numba_config.CACHE_DIR
    _numba_config.CACHE_DIR = cache_folder() or previous
    try:
        yield
    finally:
        _numba_config.CACHE_DIR = previous


def jit(func: F) -> F:
    """Compile ``func`` with the package's numba settings (see the module docstring)."""
    with _cache_folder_for_this_package():
        return cast(F, numba.njit(cache=True, nogil=True, error_model="numpy")(func))
