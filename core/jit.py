"""Compilation of the core's scalar kernels with numba.

The vehicle model, the control law and the simulator's loops are written once, in
scalar Python over floats and arrays, in the subset numba compiles (no objects, no
dataclasses).  ``compiled`` returns numba's ``njit`` of such a function, cached on
disk.  The plain function stays reachable as ``.py_func`` (``interpreted``), which is
how the tests fly the same code interpreted.  ``UAVSWARM_NO_JIT=1`` leaves every
kernel interpreted: the same numbers, far slower (for a debugger or a profiler).

The cache.  numba checks a cached function against its own source file only, so a
compiled engine in sim/ would not notice a change to a kernel of core/ that it
inlines.  So the cache lives in a directory named by a digest of the source files of
core/ and of the compiled engine (``KERNEL_SOURCES``, ``kernel_digest``): a changed
kernel is a new directory, compiled afresh.  It is under the user's cache directory
($XDG_CACHE_HOME, else ~/.cache; core/sourcecache.py), so a read-only install works; a
new digest's directory prunes the oldest (``prune``).  ``NUMBA_CACHE_DIR`` set by the user
is used as it is, and never pruned.  This module must be imported before numba is (the
agent never imports it).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any, TypeVar, cast

from uavswarm.core.sourcecache import PACKAGE, cache_root, digest, prune, switched_on

F = TypeVar("F", bound=Callable[..., Any])

ENABLED = not switched_on("UAVSWARM_NO_JIT")
"""Whether kernels are compiled in this process."""

KERNEL_SOURCES = ("core/*.py", "sim/kernels.py", "sim/engine*.py")
"""Where the compiled code and the kernels it inlines live."""


def kernel_digest(files: Iterable[Path]) -> str:
    """A short digest of the names and contents of ``files`` (core/sourcecache.py)."""
    return digest(files)


def cache_dir(environ: Mapping[str, str] = os.environ) -> str:
    """Where numba caches the compiled kernels: ``NUMBA_CACHE_DIR`` if set, else the user's
    cache directory / uavswarm / numba / the digest of the kernel sources."""
    given = environ.get("NUMBA_CACHE_DIR")
    if given:
        return given
    sources = [p for pattern in KERNEL_SOURCES for p in PACKAGE.glob(pattern)]
    return str(cache_root(environ) / "numba" / kernel_digest(sources))


if ENABLED:
    _chosen = "NUMBA_CACHE_DIR" not in os.environ
    os.environ["NUMBA_CACHE_DIR"] = cache_dir()
    _cache = Path(os.environ["NUMBA_CACHE_DIR"])
    if _chosen and not _cache.exists():  # new sources: the oldest caches go (core/sourcecache.py)
        prune(_cache.parent, _cache.name)
    import numba

    # numba reads the variable when it is first imported; set it too in case it was.
    numba.config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]  # type: ignore[attr-defined]


def compiled(fn: F, *, parallel: bool = False) -> F:
    """``fn`` compiled (nopython, cached; with ``parallel``, its ``numba.prange`` loops run
    on every core), or ``fn`` itself when compilation is off."""
    if not ENABLED:
        fn.py_func = fn  # type: ignore[attr-defined]
        return fn
    return cast(F, numba.njit(cache=True, nogil=True, parallel=parallel)(fn))


def jitable(fn: F) -> F:
    """``fn`` registered for compiled callers (``numba.extending.register_jitable``): numba
    compiles it into any compiled function that calls it; for Python it is itself, and
    it is only itself when compilation is off."""
    if ENABLED:
        from numba.extending import register_jitable

        register_jitable(fn)
    return fn


def inlined(fn: F) -> F:
    """``fn`` registered as ``jitable`` does, and inlined by numba into each compiled caller
    (``inline="always"``): for functions called each step or tick (the vehicle model's
    turned sines, the phase rate) or each chunk of ticks (the engine's ``fly_ticks``) whose
    call would cost more than their work, e.g. in reference counts on the arrays passed."""
    if ENABLED:
        from numba.extending import register_jitable

        register_jitable(inline="always")(fn)
    return fn


def interpreted(fn: Callable[..., Any]) -> Callable[..., Any]:
    """The plain Python function behind a ``compiled`` kernel."""
    return cast(Callable[..., Any], getattr(fn, "py_func", fn))
