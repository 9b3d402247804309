"""One switch for compiling the numeric hot loops.

The hot loops are written once, as plain Python over flat float64 arrays, in the subset numba compiles. By default
they are compiled with ``numba.njit(cache=True)``; set ``FIN_ENV_JIT=0`` (or numba's own ``NUMBA_DISABLE_JIT=1``)
before importing ``fin_env`` to run the readable Python reference instead. Tests compare the two paths.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

JIT_ENABLED = os.environ.get("FIN_ENV_JIT", "1") not in ("0", "false", "no")

if JIT_ENABLED:
    import numba

    def jit(func: F) -> F:
        """Compile ``func`` in nopython mode with an on-disk cache."""
        return numba.njit(cache=True, nogil=True)(func)  # type: ignore[return-value]

else:

    def jit(func: F) -> F:
        """Leave ``func`` as the Python reference."""
        return func
