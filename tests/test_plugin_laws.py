"""A law from outside flown: the simulator's compiled and interpreted paths, the agent
running the kernel the simulator compiles, and the example package's splay-state law
(examples/splay-law), which the Makefile installs. Naming and loading a law:
tests/test_lawspec.py."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from uavswarm_splay import SplayLaw
from uavswarm_splay.law import splay_rate

from uavswarm.agent.config import AgentConfig
from uavswarm.core.formation import TWO_PI, Formation, Shape, expected_spacing
from uavswarm.core.jit import ENABLED
from uavswarm.core.kerneltypes import Floats
from uavswarm.core.lawapi import CompiledLaw, FormationLaw, Heard, LawKernel
from uavswarm.core.laws import PhaseLaw
from uavswarm.core.metrics import adjacent_distances
from uavswarm.core.types import FormationCommand
from uavswarm.operator import cli as operator_cli
from uavswarm.sim import closedloop
from uavswarm.sim.batchresult import fallback_notice, law_path
from uavswarm.sim.batchsim import BatchSpec, Disturbance, Engine, simulate_batch
from uavswarm.world.layout import Layout


@dataclass(frozen=True, slots=True)
class Delegate:
    """A built-in law seen only through the interface: it offers no kernel, so the simulator
    falls back to the interpreted path."""

    inner: PhaseLaw

    @property
    def name(self) -> str:
        return f"delegate-{self.inner.name}"

    @property
    def max_speed(self) -> float | None:
        return self.inner.max_speed

    def rate(self, own_id: int, own_phase: float, heard: Sequence[Heard], fixed_phase: float | None) -> float:
        return self.inner.rate(own_id, own_phase, heard, fixed_phase)

    def fixed_phase(self, formation: Formation) -> float | None:
        return self.inner.fixed_phase(formation)

    def start_phase(
        self,
        formation: Formation,
        own_id: int,
        xy: tuple[float, float],
        peers_xy: Sequence[tuple[int, tuple[float, float]]],
    ) -> float:
        return self.inner.start_phase(formation, own_id, xy, peers_xy)


def _unregistered(rate: float) -> float:
    return rate


def uncompiled_rate(
    own_id: float,
    own_phase: float,
    ids: Floats,
    phases: Floats,
    rates: Floats,
    ages: Floats,
    count: int,
    fixed_phase: float,
    has_fixed: bool,
    params: tuple[float, float, int, bool],
) -> float:
    """``splay_rate`` through a helper that is no kernel: numba does not compile it."""
    return _unregistered(
        splay_rate(own_id, own_phase, ids, phases, rates, ages, count, fixed_phase, has_fixed, params)
    )


@dataclass(frozen=True, slots=True)
class UncompiledSplay(SplayLaw):
    """The splay law with a kernel that breaks the rules for compiled code."""

    name: str = "splay-uncompiled"

    def kernel(self) -> LawKernel:
        return LawKernel(uncompiled_rate, SplayLaw.kernel(self).params)


def _spec(law: FormationLaw, n: int, formation: Formation, **kw: object) -> BatchSpec:
    return BatchSpec(
        agents=n,
        timeline=((0.0, formation),),
        controller=AgentConfig(id=1, law=law),
        **kw,  # type: ignore[arg-type]
    )


def test_the_splay_law_is_compiled_and_the_others_say_why_not() -> None:
    assert isinstance(SplayLaw(), CompiledLaw) and not isinstance(Delegate(PhaseLaw()), CompiledLaw)
    assert law_path(SplayLaw()) == "compiled" and fallback_notice(SplayLaw()) is None
    assert law_path(PhaseLaw()) == "compiled" and fallback_notice(PhaseLaw()) is None
    notice = fallback_notice(Delegate(PhaseLaw()))
    assert law_path(Delegate(PhaseLaw())) == "interpreted" and notice is not None
    assert "offers no kernel" in notice and "falls back to the interpreted path" in notice
    notice = fallback_notice(UncompiledSplay())
    assert notice is not None and "its kernel uncompiled_rate does not compile" in notice, notice
    with pytest.raises(ValueError, match="cannot be compiled: it offers no kernel"):
        line = Formation(Shape.LINE, 0.8, math.pi / 4, altitude=0.8)
        simulate_batch(_spec(Delegate(PhaseLaw()), 3, line, duration=1.0), engine=Engine.COMPILED)


def test_the_agent_runs_the_kernel_the_simulator_compiles() -> None:
    heard = (Heard(2, 0.4, 0.1, 0.05), Heard(5, -2.0, -0.3, 0.5), Heard(3, 3.0, 0.0, 0.0))
    law = SplayLaw(agents=4, omega=0.2)
    kernel = law.kernel()
    args = (
        1.0,
        0.3,
        [2.0, 5.0, 3.0],
        [0.4, -2.0, 3.0],
        [0.1, -0.3, 0.0],
        [0.05, 0.5, 0.0],
        3,
        math.pi,
        False,
    )
    assert law.rate(1, 0.3, heard, None) == kernel.rate(*args, kernel.params)
    if ENABLED:
        import numba

        import uavswarm.sim.kernels  # noqa: F401 (registers extrapolated for compiled callers)

        compiled = numba.njit(kernel.rate)
        arrays = [np.array(a) if isinstance(a, list) else a for a in args]
        assert compiled(*arrays, kernel.params) == pytest.approx(law.rate(1, 0.3, heard, None), abs=1e-15)


@pytest.mark.parametrize(
    ("n", "disturbance"),
    [(4, Disturbance()), (5, Disturbance(loss=0.2, latency=0.05))],
)
def test_a_law_without_kernel_falls_back_and_flies_as_compiled(n: int, disturbance: Disturbance) -> None:
    """The interpreted path (the engine's loop as Python, the law's rate per robot per tick)
    flies the built-in law seen through the interface as the compiled engine flies it."""
    line = Formation(Shape.LINE, 0.8, math.pi / 4, altitude=0.8)
    fast = _spec(PhaseLaw(), n, line, duration=6.0, runs=2, seed=3, disturbance=disturbance)
    slow = dataclasses.replace(fast, controller=AgentConfig(id=1, law=Delegate(PhaseLaw())))
    a, b = simulate_batch(fast), simulate_batch(slow)
    assert a.engine == "compiled" and b.engine == "interpreted"
    np.testing.assert_allclose(b.final_positions, a.final_positions, atol=1e-9)


def test_a_kernel_that_does_not_compile_falls_back() -> None:
    circle = Formation(Shape.CIRCLE, 0.8, 0.0, altitude=0.8)
    fast = _spec(SplayLaw(), 4, circle, duration=4.0, seed=2, disturbance=Disturbance(loss=0.2, latency=0.05))
    slow = dataclasses.replace(fast, controller=AgentConfig(id=1, law=UncompiledSplay()))
    a, b = simulate_batch(fast), simulate_batch(slow)
    assert a.engine == "compiled" and b.engine == "interpreted"
    np.testing.assert_allclose(b.final_positions, a.final_positions, atol=1e-9)


def test_interpreted_path_over_the_neighbour_table() -> None:
    # From N = 32 the simulator gives each robot slots of its neighbours.
    sector = Formation(Shape.SECTOR, 3.0, 3 * math.pi / 2, altitude=0.8)
    fast = _spec(PhaseLaw(), 32, sector, duration=0.5, seed=1)
    slow = dataclasses.replace(fast, controller=AgentConfig(id=1, law=Delegate(PhaseLaw())))
    a, b = simulate_batch(fast), simulate_batch(slow)
    np.testing.assert_allclose(b.final_positions, a.final_positions, atol=1e-9)


@pytest.mark.parametrize("n", [3, 4, 6])
def test_the_agents_fly_the_splay_law_as_the_engine(n: int) -> None:
    """The agent's path, the real AgentController per robot in the closed loop with the
    World (sim/closedloop.py), against the compiled engine, from the paper's start
    positions.  Not to rounding: the agents take off first, drift a little on the way up
    and start the formation a tick or two apart, where the engine starts it hovering,
    all at once; so the splay state both end in is turned by a few hundredths of a
    radian (measured: 0.064 rad at N = 3, 0.023 at N = 4, 0.004 at N = 6).  The phases
    relative to each other agree within 1e-4 rad, and the distances."""
    circle = Formation(Shape.CIRCLE, 0.8, 0.0, altitude=0.8)
    agents = closedloop.simulate(
        closedloop.SimSpec(
            agents=n,
            timeline=((0.0, FormationCommand(epoch=1, formation=circle)),),
            duration=25.0,
            law=SplayLaw(),
            layout=Layout.PAPER,
        )
    )
    engine = simulate_batch(_spec(SplayLaw(), n, circle, duration=20.0, layout=Layout.PAPER, record=True))
    assert engine.engine == "compiled"
    turned = np.angle(np.exp(1j * (np.array(agents.phases[-1]) - engine.phases_trace[-1, 0])))
    assert abs(turned.mean()) < 0.1
    np.testing.assert_allclose(turned - turned.mean(), 0.0, atol=1e-3)
    final = [(float(x), float(y)) for x, y, _ in agents.positions[-1]]
    np.testing.assert_allclose(adjacent_distances(circle, final), engine.phases[0].adjacent[0], atol=0.005)


@pytest.mark.parametrize("n", [3, 4, 5, 6])
def test_splay_law_forms_the_splay_state(n: int) -> None:
    """Sepulchre, Paley and Leonard: the phases end evenly spaced, 2 pi / N apart, so the
    circle's adjacent distances are lambda = 2 R sin(pi / N) (N = 4 included, where the
    printed eq. (13) can stop at two antipodal pairs)."""
    circle = Formation(Shape.CIRCLE, 0.8, 0.0, altitude=0.8)
    result = simulate_batch(_spec(SplayLaw(), n, circle, duration=40.0, runs=3, seed=n, record=True))
    phases = np.sort(np.mod(result.phases_trace[-1], TWO_PI), axis=-1)
    gaps = np.diff(np.concatenate([phases, phases[:, :1] + TWO_PI], axis=-1), axis=-1)
    np.testing.assert_allclose(gaps, TWO_PI / n, atol=0.01)
    lam = expected_spacing(circle, n)
    assert result.phases[0].lam == pytest.approx(lam)
    assert np.abs(result.phases[0].adjacent - lam).max() < 0.02 * lam
    assert result.rho_c_violations.sum() == 0


@pytest.mark.parametrize("n", [4, 5])
def test_splay_law_on_line_and_sector(n: int) -> None:
    """No fixed node in the law: N phases 2 pi / N apart over the whole circle.  Heard
    all-to-all (range 10 m), the line's robots stand 2 pi R / N apart and the sector's
    at angles alpha / N, evenly but wider than lambda (2 pi R / (N + 1), alpha / (N + 1))."""
    r = 0.8
    line = Formation(Shape.LINE, r, math.pi / 4, altitude=0.8)
    sector = Formation(Shape.SECTOR, r, 3 * math.pi / 2, altitude=0.8)
    for f, even in ((line, TWO_PI * r / n), (sector, 2 * r * math.sin(sector.alpha / (2 * n)))):
        result = simulate_batch(_spec(SplayLaw(), n, f, duration=40.0, runs=2, seed=n, rho_comm=10.0))
        ph = result.phases[0]
        np.testing.assert_allclose(ph.adjacent, even, rtol=0.01)
        assert ph.final_error.min() > 0.9 * (even / ph.lam - 1.0)  # not the paper's lambda
    # Over the default 2 m radio the line (2 pi R (N - 1) / N long) is not all-to-all: its
    # ends do not hear each other and the spacing is uneven.
    result = simulate_batch(_spec(SplayLaw(), n, line, duration=40.0, runs=2, seed=n))
    assert result.phases[0].spread.max() > 0.2


def test_sim_says_it_falls_back(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["sim", "--agents", "3", "--law", f"{__name__}:UncompiledSplay", "--duration", "5", "--json"]
    assert operator_cli.main(argv) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert out["law"] == "splay-uncompiled" and out["law_path"] == "interpreted"
    assert "falls back to the interpreted path" in out["notice"] and "does not compile" in out["notice"]
    assert captured.err.strip() == out["notice"]
    for law in ("splay", "ring-unrolled"):
        assert operator_cli.main(["sim", "--agents", "3", "--law", law, "--duration", "5", "--json"]) == 0
        captured = capsys.readouterr()
        assert json.loads(captured.out)["law_path"] == "compiled" and captured.err == ""
    with pytest.raises(SystemExit):
        operator_cli.main([*argv, "--engine", "compiled"])
    assert "--engine compiled: law splay-uncompiled" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("law", "name", "path"),
    [("splay", "splay", "compiled"), (f"{__name__}:UncompiledSplay", "splay-uncompiled", "interpreted")],
    ids=["compiled", "fallback"],
)
def test_study_writes_the_page_of_a_plugin_law(
    law: str, name: str, path: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The study's rows and page name the law as --law gave it."""
    results, page = tmp_path / "laws.json", tmp_path / "laws.md"
    argv = ["study", "--law", law, "--n", "3", "--sizings", "R=0.8", "--disturbance", "none"]
    argv += ["--seeds", "2", "--jobs", "1", "--results", str(results), "--out", str(page)]
    assert operator_cli.main(argv) == 0
    err = capsys.readouterr().err
    assert ("falls back to the interpreted path" in err) is (path == "interpreted"), err
    assert path == "compiled" or f"law {name}: not compiled" in err
    rows = json.loads(results.read_text())["rows"]
    assert {r["law"] for r in rows} == {law} and len(rows) == 6  # 3 transitions + 3 random
    circle = [r for r in rows if r["shape"] == "circle"]
    assert max(float(r["spread_max"]) for r in circle) < 0.02
    text = page.read_text()
    assert f"| `{law}` |" in text


def test_study_sets_a_laws_parameters_and_names_the_law_with_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--law-param`` on the study: the law flies with it (a weaker coupling forms the
    splay state later) and its rows and page name the law with it."""
    converge: dict[str, float] = {}
    for params in ([], ["--law-param", "gain=0.3"]):
        results, page = tmp_path / f"laws{len(params)}.json", tmp_path / f"laws{len(params)}.md"
        argv = ["study", "--law", "splay", *params, "--n", "3", "--sizings", "R=0.8"]
        argv += ["--disturbance", "none", "--seeds", "2", "--jobs", "1"]
        assert operator_cli.main([*argv, "--results", str(results), "--out", str(page)]) == 0
        rows = json.loads(results.read_text())["rows"]
        label = "splay gain=0.3" if params else "splay"
        assert {r["law"] for r in rows} == {label} and f"| `{label}` |" in page.read_text()
        circle = next(r for r in rows if r["start"] == "random-circle")
        assert circle["converged_5"] >= 1
        converge[label] = float(circle["converge_5_median"])
    capsys.readouterr()
    # Within 5 % in 7.7 s (median of two flights) at gain 1, 14.6 s at 0.3.
    assert converge["splay gain=0.3"] > 1.5 * converge["splay"], converge
