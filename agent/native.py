"""The agent's control step compiled to C by mypyc: the same source, chosen per process.

    python -m uavswarm.agent.native build     # once per change of the sources (about a minute of CPU)
    python -m uavswarm.agent.native status    # the build an agent process would run

An agent's step -- the controller (agent/controller.py) and the kernels of core/ it calls
(``MODULES``) -- is plain, typed Python.  mypyc compiles those modules, from the same
files, into C extension modules that an agent process imports in their place
(``select``, called by agent/start.py before anything else): the same arithmetic in
the same order, so the same flights to the bit, at a third less CPU in the step (docs/scaling.md).
The simulator compiles the same kernels with numba instead (core/jit.py, sim/kernels.py);
numba cannot compile a function mypyc has compiled, so only agent processes select the
build, and the world, the operator, the in-process simulator and the tests' own process
never do.

The build lives in the user's cache directory under a digest of the package's sources
that the compiled modules can reach (``SOURCES``) and of the interpreter
(``build_dir``, core/sourcecache.py): a changed source is a new digest, so an agent never
runs a stale build, and a new build deletes the oldest (four are kept, ``prune``).  With
no build for the sources at hand, with ``UAVSWARM_NO_JIT=1`` (core/jit.py: every kernel
interpreted, for a debugger or a profiler) or with ``UAVSWARM_NO_NATIVE=1`` (the agents
only), the agent runs interpreted, and its log says which.  Building needs mypy (the ``dev`` extra) and a C
compiler; the agent itself needs neither.

Imports nothing of the package but core/sourcecache.py: it runs before any of ``MODULES``
is imported, which would otherwise be the interpreted ones.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from collections.abc import Mapping
from pathlib import Path

from uavswarm.core.sourcecache import PACKAGE, cache_root, digest, prune, switched_on

MODULES = (
    "agent/controller.py",
    "agent/loop.py",
    "agent/node.py",
    "agent/profile_watch.py",
    "common/clock.py",
    "common/costmeter.py",
    "core/constants.py",
    "core/control_kernels.py",
    "core/formation.py",
    "core/lawapi.py",
    "core/lawkernels.py",
    "core/laws.py",
    "core/position_control.py",
    "core/repulsion.py",
)
"""The modules compiled: the agent's step and what it calls per tick, but for the message
types (core/types.py, common/wire.py), whose annotations msgspec reads and mypyc's lose
their element types, and the codec (common/messages.py), which runs faster interpreted:
mypyc reads a msgspec Struct's field by a generic attribute lookup, where the
interpreter specializes it (docs/scaling.md)."""

SOURCES = ("agent/*.py", "core/*.py", "common/*.py")
"""The sources the digest covers: the compiled modules and every module of the package they
import, whose constants and signatures mypyc may have compiled in."""

DONE = "BUILT"
"""The file a finished build holds: a build directory without it is ignored."""


OFF = ("UAVSWARM_NO_JIT", "UAVSWARM_NO_NATIVE")
"""Either set to 1 (or true, yes) leaves the agent interpreted: the first turns off all
compiled code (core/jit.py), the second only the agent's build."""


def _off(environ: Mapping[str, str]) -> str | None:
    return next((name for name in OFF if switched_on(name, environ)), None)


def build_dir(environ: Mapping[str, str] = os.environ) -> Path:
    """Where the build of the sources at hand lives: the user's cache / uavswarm / agent /
    the digest of ``SOURCES`` and of this interpreter's version and extension suffix."""
    files = [p for pattern in SOURCES for p in PACKAGE.glob(pattern)]
    key = digest(files, sys.version, str(sysconfig.get_config_var("EXT_SUFFIX")))
    return cache_root(environ) / "agent" / key


def built(environ: Mapping[str, str] = os.environ) -> Path | None:
    """The finished build of the sources at hand, None if there is none."""
    path = build_dir(environ)
    return path if (path / DONE).is_file() else None


def module_names() -> list[str]:
    """The import names of ``MODULES``."""
    return ["uavswarm." + m.removesuffix(".py").replace("/", ".") for m in MODULES]


def _choice(environ: Mapping[str, str]) -> tuple[Path | None, str]:
    off = _off(environ)
    if off is not None:
        return None, f"interpreted ({off})"
    path = built(environ)
    if path is None:
        build = f"{sys.executable} -m uavswarm.agent.native build"
        return None, f"interpreted (no compiled build of these sources: {build})"
    return path, f"compiled ({path})"


def would_run(environ: Mapping[str, str] = os.environ) -> str:
    """What an agent process started with ``environ`` runs: "compiled (DIR)" or
    "interpreted (why)"."""
    return _choice(environ)[1]


def select(environ: Mapping[str, str] = os.environ) -> str:
    """Make this process import the compiled ``MODULES`` if a build of these sources exists
    and compilation is on; say which it runs (``would_run``).  Call before any of
    ``MODULES`` is imported."""
    path, chosen = _choice(environ)
    if path is None:
        return chosen
    loaded = [name for name in module_names() if name in sys.modules]
    if loaded:
        return f"interpreted ({', '.join(loaded)} imported before the build was selected)"
    sys.path.insert(0, str(path))
    return chosen


def running() -> str:
    """Whether this process runs the compiled modules: "compiled" if every one of ``MODULES``
    imported so far is a C extension, else "interpreted"."""
    loaded = [sys.modules[name] for name in module_names() if name in sys.modules]
    native = [m for m in loaded if str(getattr(m, "__file__", "")).endswith(".so")]
    return "compiled" if loaded and len(native) == len(loaded) else "interpreted"


def build(environ: Mapping[str, str] = os.environ, *, quiet: bool = False) -> Path:
    """Compile ``MODULES`` with mypyc into ``build_dir`` (nothing if it is built); its path.

    mypyc compiles in a copy of the package's sources, in a temporary directory, so that
    nothing is written beside the sources; the extension modules are then moved into
    place, the directory renamed into the cache in one step."""
    path = build_dir(environ)
    if (path / DONE).is_file():
        return path
    if compiler() is None:
        raise BuildError("no C compiler on PATH (mypyc compiles to C): the agents run interpreted")
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="uavswarm-native-") as tmp:
        src = Path(tmp) / "src"
        for file in PACKAGE.glob("*/*.py"):
            dest = src / "uavswarm" / file.relative_to(PACKAGE)
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(file, dest)
        env = {**os.environ, "MYPYPATH": str(src)}
        command = [sys.executable, "-m", "mypyc", "--explicit-package-bases"]
        command += ["uavswarm/" + m for m in MODULES]
        done = subprocess.run(command, cwd=src, env=env, capture_output=True, text=True)
        if done.returncode != 0:
            raise BuildError(f"mypyc failed (exit {done.returncode}):\n{done.stdout}{done.stderr}")
        if not quiet:
            print(f"compiled {len(MODULES)} modules with mypyc", file=sys.stderr)
        staged = Path(tempfile.mkdtemp(prefix=path.name + ".", dir=path.parent))
        for lib in src.rglob("*.so"):
            if lib.relative_to(src).parts[0] == "build":  # mypyc's own build tree
                continue
            target = staged / lib.relative_to(src)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(lib, target)
        (staged / DONE).write_text(" ".join(MODULES) + "\n")
        try:
            staged.rename(path)
        except OSError:  # another process built it meanwhile
            shutil.rmtree(staged, ignore_errors=True)
            if not (path / DONE).is_file():
                raise
    prune(path.parent, path.name)  # the oldest builds go (core/sourcecache.py)
    return path


class BuildError(RuntimeError):
    """mypyc could not compile the modules (its output in the message)."""


def compiler() -> str | None:
    """The C compiler the build would use (this interpreter's, as it was built), None if
    there is none on PATH."""
    cc = str(sysconfig.get_config_var("CC") or "cc").split()
    return shutil.which(os.environ.get("CC", cc[0] if cc else "cc"))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("action", choices=("build", "status"), help="build: compile; status: which build")
    a = p.parse_args(argv)
    if a.action == "build":
        try:
            print(build())
        except (BuildError, OSError) as exc:
            print(f"uavswarm.agent.native: {exc}", file=sys.stderr)
            return 1
        return 0
    path = built()
    print(f"compiled: {path}" if path is not None else f"interpreted: no build at {build_dir()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
