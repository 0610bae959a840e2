"""Where compiled forms of this package's sources are kept.

numba's cache of the simulator's kernels (core/jit.py) and the agent's compiled build
(agent/native.py) each live in a directory named by a digest of the sources they were
compiled from, under the user's cache directory ($XDG_CACHE_HOME, else ~/.cache), so a
changed source is a new directory and a read-only install still works.  Imports nothing
of the package and nothing outside the standard library: the agent reads it before
anything else.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable, Mapping
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent
"""The package's root folder (core/, sim/, ... beside each other)."""


def digest(files: Iterable[Path], *extra: str) -> str:
    """A short digest of the names and contents of ``files`` (in any order) and ``extra``."""
    h = hashlib.sha256()
    for path in sorted(files):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    for text in extra:
        h.update(text.encode())
    return h.hexdigest()[:16]


def cache_root(environ: Mapping[str, str] = os.environ) -> Path:
    """The user's cache directory for this package: $XDG_CACHE_HOME (else ~/.cache) / uavswarm."""
    base = environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "uavswarm"


def switched_on(name: str, environ: Mapping[str, str] = os.environ) -> bool:
    """Whether the environment variable ``name`` is set to 1, true or yes (the off switches
    of compiled code: ``UAVSWARM_NO_JIT``, ``UAVSWARM_NO_NATIVE``)."""
    return environ.get(name, "") in ("1", "true", "yes")
