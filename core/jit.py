"""Compilation of the core's scalar kernels with numba.

The vehicle model and the simulator's loops are written once, in scalar Python over
floats and arrays, in the subset numba compiles (no objects, no dataclasses).
``compiled`` returns numba's ``njit`` of such a function, cached on disk: in the
package's ``__pycache__`` when it is writable, else in the user's cache directory
(numba's own fallback; ``NUMBA_CACHE_DIR`` overrides both), so a read-only install
compiles once per user.  The plain function stays reachable as ``.py_func``, which
is how the tests fly the same code interpreted.  ``UAVSWARM_NO_JIT=1`` leaves every
kernel interpreted: the same numbers, far slower (for a debugger or a profiler).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

F = TypeVar("F", bound=Callable[..., Any])

ENABLED = os.environ.get("UAVSWARM_NO_JIT", "") not in ("1", "true", "yes")
"""Whether kernels are compiled in this process."""


def compiled(fn: F) -> F:
    """``fn`` compiled (nopython, cached), or ``fn`` itself when compilation is off."""
    if not ENABLED:
        fn.py_func = fn  # type: ignore[attr-defined]
        return fn
    return cast(F, numba.njit(cache=True, nogil=True)(fn))


def interpreted(fn: Callable[..., Any]) -> Callable[..., Any]:
    """The plain Python function behind a ``compiled`` kernel."""
    return cast(Callable[..., Any], getattr(fn, "py_func", fn))
