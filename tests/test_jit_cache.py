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


def test_an_unwritable_cache_falls_back_to_a_private_temporary_folder(tmp_path: Path) -> None:
    """A path under a regular file cannot be created, even by root (whom chmod does not stop)."""
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    wanted = blocker / "uavswarm" / "numba" / "0123456789abcdef"
    temp = tmp_path / "tmp"
    temp.mkdir()
    folder, warning = jit.writable_cache(wanted, temp)
    assert folder == temp / f"uavswarm-{os.getuid()}" / "numba" / wanted.name
    assert folder.is_dir()
    assert str(wanted) in warning and str(folder) in warning
    assert jit.writable_cache(folder, temp) == (folder, "")  # writable: used, and no warning


def test_no_writable_folder_means_no_cache(tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    folder, warning = jit.writable_cache(blocker / "cache", blocker / "tmp")
    assert folder is None
    assert "compiled afresh in each process" in warning


def test_a_temporary_folder_others_may_write_is_not_used(tmp_path: Path) -> None:
    """numba unpickles its cache's index: a folder another user could have planted is refused."""
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    shared = tmp_path / f"uavswarm-{os.getuid()}"
    shared.mkdir()
    shared.chmod(0o777)
    assert jit.writable_cache(blocker / "cache", tmp_path)[0] is None


@pytest.mark.skipif(not jit.ENABLED, reason="compilation is off (UAVSWARM_NO_JIT)")
@pytest.mark.parametrize("private", [True, False], ids=["private-temporary-folder", "uncached"])
def test_a_process_whose_cache_cannot_be_written_compiles_and_runs(tmp_path: Path, private: bool) -> None:
    """The user's cache not writable (a container's user with a read-only home): the kernels
    compile, cached in a private folder under the temporary directory, or uncached when
    the folder there is not private, with one warning, where numba alone refuses ("cannot
    cache function 'in_range': no locator available")."""
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    temp = tmp_path / "tmp"
    own = temp / f"uavswarm-{os.getuid()}"
    own.mkdir(parents=True)
    own.chmod(0o700 if private else 0o777)
    env = {**os.environ, "XDG_CACHE_HOME": str(blocker / "cache"), "TMPDIR": str(temp)}
    env.pop("NUMBA_CACHE_DIR", None)
    env.pop("UAVSWARM_NO_JIT", None)
    code = (
        "from uavswarm.core.radio import in_range; from uavswarm.core import jit; "
        "print(in_range(0.0, 0.0, 1.0, 0.0, 4.0), jit.CACHED)"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True", str(private)]
    assert out.stderr.count("is not writable") == 1
    assert any(own.rglob("*.nbi")) is private


def test_the_image_gives_its_user_a_writable_cache() -> None:
    """The image's user owns neither its home (/app) nor site-packages: its cache is in /tmp."""
    text = (Path(jit.PACKAGE) / "Dockerfile").read_text()
    assert "USER 10001" in text
    assert "XDG_CACHE_HOME=/tmp/.cache" in text
