"""Where compiled forms of this package's sources are kept.

numba's cache of the simulator's kernels (core/jit.py) and the agent's compiled build
(agent/native.py) each live in a directory named by a digest of the sources they were
compiled from, under the user's cache directory ($XDG_CACHE_HOME, else ~/.cache), so a
changed source is a new directory and a read-only install still works.  A new directory
prunes its siblings (``prune``): the ``KEEP`` most recent are kept, so that switching
between a few versions of the sources finds each compiled, and a developer's edits do
not pile builds up.  Imports nothing of the package and nothing outside the standard
library: the agent reads it before anything else.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from collections.abc import Iterable, Mapping
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent
"""The package's root folder (core/, sim/, ... beside each other)."""

KEEP = 4
"""How many compiled forms of the sources each cache folder keeps (``prune``)."""

DIGEST_LENGTH = 16
"""Hexadecimal digits of a digest: the name of a compiled form's directory."""


def digest(files: Iterable[Path], *extra: str) -> str:
    """A short digest of the names and contents of ``files`` (in any order) and ``extra``."""
    h = hashlib.sha256()
    for path in sorted(files):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    for text in extra:
        h.update(text.encode())
    return h.hexdigest()[:DIGEST_LENGTH]


def cache_root(environ: Mapping[str, str] = os.environ) -> Path:
    """The user's cache directory for this package: $XDG_CACHE_HOME (else ~/.cache) / uavswarm."""
    base = environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "uavswarm"


def switched_on(name: str, environ: Mapping[str, str] = os.environ) -> bool:
    """Whether the environment variable ``name`` is set to 1, true or yes (the off switches
    of compiled code: ``UAVSWARM_NO_JIT``, ``UAVSWARM_NO_NATIVE``)."""
    return environ.get(name, "") in ("1", "true", "yes")


def prune(folder: Path, current: str, keep: int = KEEP) -> list[Path]:
    """Delete the directories of ``folder`` named by a digest but ``current`` and the most
    recently modified others, ``keep`` in all; the ones deleted (a build being staged
    under another name is left alone).  A process still running a deleted build
    keeps what it has loaded; numba recompiles what it no longer finds, and an agent
    runs interpreted and says so (agent/native.py).  What cannot be deleted is left."""
    try:
        others = [d for d in folder.iterdir() if d.is_dir() and d.name != current and _is_digest(d.name)]
    except OSError:  # no folder yet, or not readable: nothing to prune
        return []

    def modified(d: Path) -> float:
        try:
            return d.stat().st_mtime
        except OSError:  # deleted meanwhile
            return 0.0

    others.sort(key=modified, reverse=True)
    gone = others[max(0, keep - 1) :]
    for d in gone:
        shutil.rmtree(d, ignore_errors=True)
    return gone


def _is_digest(name: str) -> bool:
    return len(name) == DIGEST_LENGTH and all(c in "0123456789abcdef" for c in name)
