"""The one way this package compiles its inner loops: numba's ``njit`` with fixed settings.

The planner's localizability check, its roadmap sweep and the batched Monte Carlo solver run
loops over small problems (a few dozen robots, a dozen neighbours) millions of times. In numpy
each of those loops is dozens of tiny array calls whose overhead dwarfs the arithmetic; compiled,
they run at the speed of the arithmetic. Every kernel of the package uses :func:`jit`:

* ``cache=True``: the machine code is kept next to the module (or in numba's user cache when
  that folder is read-only), so only the first run after an install or a change compiles;
* ``nogil=True``: a kernel releases the GIL, so threads of a Dask worker do not wait on it;
* ``error_model="numpy"``: a division by zero gives inf/NaN as in numpy, no exception, and
  no per-division check;
* no ``fastmath``: floating-point operations happen in the order written, so a kernel gives
  the same bits on every run and agrees with the numpy arithmetic it replaces.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

F = TypeVar("F", bound=Callable[..., Any])


def jit(func: F) -> F:
    """Compile ``func`` with the package's numba settings (see the module docstring)."""
    return cast(F, numba.njit(cache=True, nogil=True, error_model="numpy")(func))
