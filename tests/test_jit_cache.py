"""numba's cache checks a compiled function against its own file only; core/jit.py keys the
cache directory by the kernel sources, so that a changed kernel is compiled afresh; the
oldest of those directories (and of the agent's builds) are pruned."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from uavswarm.core import jit
from uavswarm.core.sourcecache import KEEP, prune

PROBE = """
from uavswarm.core.formation import spacing
from uavswarm.core.jit import compiled
import uavswarm.sim.kernels  # registers the kernels for compiled callers


def _probe(n):
    return spacing(0, 1.0, 0.0, n)


probe = compiled(_probe)
"""


def test_digest_follows_the_sources(tmp_path: Path) -> None:
    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text("x = 1\n")
    b.write_text("y = 2\n")
    first = jit.kernel_digest([a, b])
    assert jit.kernel_digest([b, a]) == first
    a.write_text("x = 3\n")
    assert jit.kernel_digest([a, b]) != first


def test_cache_dir_is_the_users_unless_set(tmp_path: Path) -> None:
    env = {"XDG_CACHE_HOME": str(tmp_path)}
    path = Path(jit.cache_dir(env))
    assert path.parent == tmp_path / "uavswarm" / "numba"
    assert len(path.name) == 16
    assert jit.cache_dir({**env, "NUMBA_CACHE_DIR": "/somewhere"}) == "/somewhere"


def _run(pkg: Path, cache: Path) -> str:
    env = {**os.environ, "PYTHONPATH": str(pkg), "XDG_CACHE_HOME": str(cache)}
    env.pop("NUMBA_CACHE_DIR", None)
    env.pop("UAVSWARM_NO_JIT", None)
    code = "import numba; from uavswarm.sim.probe import probe; print(probe(4), numba.config.CACHE_DIR)"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return out.stdout.strip()


@pytest.mark.skipif(not jit.ENABLED, reason="compilation is off (UAVSWARM_NO_JIT)")
def test_a_changed_kernel_is_compiled_afresh(tmp_path: Path) -> None:
    """A compiled function in sim/ that inlines a kernel of core/: change the kernel, not the
    function, and the next process computes with the new kernel (numba alone would load
    the stale machine code)."""
    pkg = tmp_path / "pkg" / "uavswarm"
    shutil.copytree(Path(jit.PACKAGE) / "core", pkg / "core", ignore=shutil.ignore_patterns("__pycache__"))
    (pkg / "sim").mkdir()
    shutil.copy(Path(jit.PACKAGE) / "sim" / "kernels.py", pkg / "sim" / "kernels.py")
    (pkg / "sim" / "probe.py").write_text(PROBE)
    cache = tmp_path / "cache"
    value, where = _run(pkg.parent, cache).split()
    assert float(value) == pytest.approx(2.0 * 2**-0.5)
    assert Path(where).parent == cache / "uavswarm" / "numba"
    assert any(Path(where).rglob("*.nbi")), "nothing was cached"
    assert _run(pkg.parent, cache).split() == [value, where]  # from the cache
    formation = pkg / "core" / "formation.py"
    text = formation.read_text()
    assert "return 2.0 * radius * math.sin(math.pi / n)" in text
    formation.write_text(
        text.replace(
            "return 2.0 * radius * math.sin(math.pi / n)", "return 3.0 * radius * math.sin(math.pi / n)"
        )
    )
    new_value, new_where = _run(pkg.parent, cache).split()
    assert float(new_value) == pytest.approx(3.0 * 2**-0.5)
    assert new_where != where
    assert Path(where).is_dir()  # the older cache is kept too: KEEP of them are


def test_prune_keeps_the_current_and_the_newest_digests(tmp_path: Path) -> None:
    names = [f"{i:016x}" for i in range(KEEP + 3)]  # digest-named, oldest first
    for age, name in enumerate(reversed(names)):
        d = tmp_path / name
        d.mkdir()
        (d / "BUILT").write_text("")
        os.utime(d, (1e9 - age * 100.0, 1e9 - age * 100.0))
    staged = tmp_path / f"{names[0]}.x1y2"  # a build being staged by another process
    staged.mkdir()
    (tmp_path / "README").write_text("not a build")
    current = names[0]  # the oldest, but in use: it stays
    gone = prune(tmp_path, current)
    newest = names[-(KEEP - 1) :]
    assert sorted(p.name for p in gone) == sorted(set(names) - {current, *newest})
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == sorted([current, *newest, staged.name, "README"])
    assert prune(tmp_path, current) == []  # nothing more to prune
    assert prune(tmp_path / "missing", current) == []
