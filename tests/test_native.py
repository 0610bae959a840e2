"""The agent's compiled build (agent/native.py): chosen only where it was built from the
sources at hand, and flying what the interpreted step flies, to the bit."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from uavswarm.agent import native
from uavswarm.core.laws import LawName, PhaseLaw
from uavswarm.core.radio import RadioParams
from uavswarm.sim.closedloop import SimSpec, paper_scenario_2, simulate

CELLS = {
    "paper scenario 2, N = 4, the default law": SimSpec(agents=4, timeline=paper_scenario_2(), duration=45.0),
    "paper scenario 2, N = 7, the paper's law, a lossy radio": SimSpec(
        agents=7,
        timeline=paper_scenario_2(),
        duration=30.0,
        law=PhaseLaw.named(LawName.PAPER),
        radio=RadioParams(loss=0.2),
        seed=3,
    ),
}
"""The flights compared (tests/test_native.py flies each interpreted and compiled)."""

FLY = """
import json, sys
from uavswarm.agent import native
chosen = native.select()
import uavswarm.agent.loop, uavswarm.agent.node  # the zenoh adapter's, compiled too
import test_native
from uavswarm.sim.closedloop import simulate
cells = {}
for name, spec in test_native.CELLS.items():
    r = simulate(spec)
    cells[name] = [[list(map(float, p)) for p in ps] for ps in r.positions]
missing = [m for m in native.module_names() if m not in sys.modules]
print(json.dumps({"chosen": chosen, "running": native.running(), "missing": missing, "cells": cells}))
"""


def test_no_build_of_these_sources_leaves_the_agent_interpreted(tmp_path: Path) -> None:
    before = list(sys.path)
    chosen = native.select({"XDG_CACHE_HOME": str(tmp_path)})
    assert chosen.startswith("interpreted (no compiled build of these sources: ")
    assert "-m uavswarm.agent.native build" in chosen
    assert sys.path == before


@pytest.mark.parametrize("switch", native.OFF)
def test_the_switches_leave_the_agent_interpreted(tmp_path: Path, switch: str) -> None:
    env = {"XDG_CACHE_HOME": str(tmp_path), switch: "1"}
    (native.build_dir(env)).mkdir(parents=True)
    (native.build_dir(env) / native.DONE).write_text("")
    before = list(sys.path)
    assert native.select(env) == f"interpreted ({switch})"
    assert sys.path == before


def test_a_build_selected_after_its_modules_were_imported_is_refused(tmp_path: Path) -> None:
    """Half the step compiled and half not would be two sets of classes: refused."""
    import uavswarm.agent.controller  # noqa: F401  (imported interpreted, as in this process)

    env = {"XDG_CACHE_HOME": str(tmp_path)}
    native.build_dir(env).mkdir(parents=True)
    (native.build_dir(env) / native.DONE).write_text("")
    before = list(sys.path)
    chosen = native.select(env)
    assert chosen.startswith("interpreted (") and "uavswarm.agent.controller" in chosen
    assert "imported before the build was selected" in chosen
    assert sys.path == before
    assert native.running() == "interpreted"


def test_the_build_directory_follows_the_sources(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A changed source the build covers is a new directory, hence never a stale build; a
    change elsewhere (the world) is not."""
    pkg = tmp_path / "pkg"
    for folder in ("agent", "core", "common", "world"):
        shutil.copytree(native.PACKAGE / folder, pkg / folder, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(native, "PACKAGE", pkg)
    env = {"XDG_CACHE_HOME": str(tmp_path / "cache")}
    first = native.build_dir(env)
    assert first.parent == tmp_path / "cache" / "uavswarm" / "agent"
    (pkg / "world" / "cli.py").write_text((pkg / "world" / "cli.py").read_text() + "\n# a comment\n")
    assert native.build_dir(env) == first
    source = pkg / "core" / "repulsion.py"
    source.write_text(source.read_text().replace("0.", "0.0", 1))
    assert native.build_dir(env) != first


@pytest.fixture(scope="module")
def built() -> Path:
    """The build of these sources, compiled if there is none (about a minute of CPU, once
    per change of the sources; `make test` builds it first)."""
    if native.compiler() is None:
        pytest.skip("no C compiler: the agents run interpreted (agent/native.py)")
    return native.build(quiet=True)


def test_the_compiled_step_flies_the_interpreted_flights(built: Path) -> None:
    """The same source compiled by mypyc: the same arithmetic in the same order, so the same
    flights, bit for bit (checked to 1e-9 m), with every module of the build loaded."""
    done = subprocess.run(
        [sys.executable, "-c", FLY],
        cwd=Path(__file__).parent,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    out = json.loads(done.stdout.splitlines()[-1])
    assert out["chosen"] == f"compiled ({built})"
    assert out["running"] == "compiled" and out["missing"] == []
    for name, spec in CELLS.items():
        here = [[list(map(float, p)) for p in ps] for ps in simulate(spec).positions]
        there = out["cells"][name]
        assert len(there) == len(here), name
        worst = max(
            abs(a - b)
            for ps, qs in zip(here, there, strict=True)
            for p, q in zip(ps, qs, strict=True)
            for a, b in zip(p, q, strict=True)
        )
        assert worst <= 1e-9, f"{name}: the flights differ by {worst:.3g} m"


def test_no_cached_property_in_the_compiled_modules() -> None:
    """mypyc compiles a class with no ``__dict__``, where ``functools.cached_property`` has
    nowhere to keep its value: it makes it again at every read.  A value read every tick
    is made once, as a field."""
    found = [
        f"{module}:{n}"
        for module in native.MODULES
        for n, line in enumerate((native.PACKAGE / module).read_text().splitlines(), 1)
        if "cached_property" in line
    ]
    assert found == []


def test_the_compiled_gains_are_made_once(built: Path) -> None:
    """The LQR's flat gains, read at every control tick, are the same object at each read
    in the compiled build, and the same values as interpreted."""
    code = (
        "import json\n"
        "from uavswarm.agent import native\n"
        "chosen = native.select()\n"
        "from uavswarm.core.position_control import design_lqr\n"
        "g = design_lqr()\n"
        "print(json.dumps({'chosen': chosen, 'same': g.flat is g.flat, 'flat': list(g.flat)}))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    out = json.loads(done.stdout.splitlines()[-1])
    assert out["chosen"] == f"compiled ({built})"
    assert out["same"] is True
    from uavswarm.core.position_control import design_lqr

    assert out["flat"] == list(design_lqr().flat)
