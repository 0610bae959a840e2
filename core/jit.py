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
is used as it is, and never pruned.  A cache directory this process cannot write (a
read-only home, a container's user without one) is replaced by one of its own under the
system's temporary directory, and when that cannot be written either the kernels are
compiled uncached, each time a process starts (``writable_cache``): one warning says
which, and the process runs either way, where numba alone would refuse to compile.  This
module must be imported before numba is (the agent never imports it).
"""

from __future__ import annotations

import logging
import os
import stat
import tempfile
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


def can_write(folder: Path) -> bool:
    """Whether this process can create ``folder`` (with its parents) and a file in it: tried,
    not inferred from permission bits, which a read-only mount or root's rights belie."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


def _private(folder: Path) -> bool:
    """Whether ``folder`` is a directory of this user's that no one else may write: numba's
    cache index is unpickled, so a shared temporary directory is only used when no other
    user can have planted one there."""
    try:
        info = folder.lstat()
    except OSError:
        return False
    return stat.S_ISDIR(info.st_mode) and info.st_uid == os.getuid() and not info.st_mode & 0o022


def fallback_dir(wanted: Path, temp: Path) -> Path | None:
    """Where to cache when ``wanted`` cannot be written: this user's own folder under ``temp``
    (created private, and used only if it is), named by the same digest; None when there is
    none, and the kernels go uncached."""
    own = temp / f"uavswarm-{os.getuid()}"
    try:
        own.mkdir(mode=0o700, exist_ok=True)
    except OSError:
        return None
    if not _private(own):
        return None
    folder = own / "numba" / wanted.name
    return folder if can_write(folder) else None


def writable_cache(wanted: Path, temp: Path) -> tuple[Path | None, str]:
    """The cache directory to use for ``wanted`` (None: no cache) and a warning to log, empty
    when ``wanted`` itself is writable."""
    if can_write(wanted):
        return wanted, ""
    folder = fallback_dir(wanted, temp)
    if folder is not None:
        return folder, f"numba's cache {wanted} is not writable; caching the compiled kernels in {folder}"
    return None, (
        f"numba's cache {wanted} is not writable, nor a private folder under {temp}; "
        "the kernels are compiled afresh in each process (set XDG_CACHE_HOME or NUMBA_CACHE_DIR "
        "to a writable directory)"
    )


CACHED = ENABLED
"""Whether compiled kernels are cached on disk (not when no cache directory is writable)."""

if ENABLED:
    _chosen = "NUMBA_CACHE_DIR" not in os.environ
    _wanted = Path(cache_dir())
    if _chosen and not _wanted.exists():  # new sources: the oldest caches go (core/sourcecache.py)
        prune(_wanted.parent, _wanted.name)
    _cache, _warning = writable_cache(_wanted, Path(tempfile.gettempdir()))
    if _warning:
        logging.getLogger(__name__).warning(_warning)
    CACHED = _cache is not None
    # Without a cache the variable is left as numba would find it, unused: cache=False.
    if _cache is not None:
        os.environ["NUMBA_CACHE_DIR"] = str(_cache)
    import numba

    # numba reads the variable when it is first imported; set it too in case it was.
    if _cache is not None:
        numba.config.CACHE_DIR = str(_cache)  # type: ignore[attr-defined]


def compiled(fn: F, *, parallel: bool = False) -> F:
    """``fn`` compiled (nopython, cached; with ``parallel``, its ``numba.prange`` loops run
    on every core), or ``fn`` itself when compilation is off."""
    if not ENABLED:
        fn.py_func = fn  # type: ignore[attr-defined]
        return fn
    return cast(F, numba.njit(cache=CACHED, nogil=True, parallel=parallel)(fn))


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
