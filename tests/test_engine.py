"""The compiled engine (sim/engine.py) against the same loops interpreted, the law's rate
called per robot as the agent calls it, and the kernels it compiles against the same
kernels interpreted, as the agent runs them."""

from __future__ import annotations

import dataclasses
import math
import random

import numpy as np
import pytest
from uavswarm_splay import SplayLaw

from uavswarm.core import control_kernels, formation, lawkernels, repulsion
from uavswarm.core.formation import Formation, Shape
from uavswarm.core.jit import ENABLED
from uavswarm.core.lawapi import FormationLaw
from uavswarm.core.laws import LawName, PhaseLaw
from uavswarm.sim.batchresult import BatchResult
from uavswarm.sim.batchsim import DISTURBED, BatchSpec, Disturbance, Engine, simulate_batch
from uavswarm.sim.engine import ROBOTS_FROM, Spread, spread_of
from uavswarm.sim.engineloop import robot_blocks
from uavswarm.sim.enginemeter import sample_error
from uavswarm.sim.kernels import KERNELS

POSITION_TOLERANCE = 1e-9
"""The largest difference allowed between the compiled and the interpreted flight [m]."""

TIMELINE = (
    (0.0, Formation(Shape.CIRCLE, 0.8)),
    (3.0, Formation(Shape.LINE, 0.8, math.pi / 4)),
    (6.0, Formation(Shape.SECTOR, 0.8, 3 * math.pi / 2)),
)


def _spec(n: int, disturbed: bool, law: FormationLaw) -> BatchSpec:
    from uavswarm.agent.config import AgentConfig

    return BatchSpec(
        agents=n,
        timeline=TIMELINE if n < 16 else ((0.0, Formation(Shape.CIRCLE, 6.0)),),
        duration=9.0 if n < 16 else 1.0,
        runs=2,
        seed=3,
        controller=AgentConfig(id=1, law=law),
        disturbance=DISTURBED if disturbed else Disturbance(),
        record=True,
    )


def _largest_difference(a: BatchResult, b: BatchResult) -> float:
    """The largest difference between two flights' positions [m], at every sample and the end."""
    return float(
        max(np.abs(a.positions - b.positions).max(), np.abs(a.final_positions - b.final_positions).max())
    )


@pytest.mark.parametrize("disturbed", [False, True], ids=["calm", "disturbed"])
@pytest.mark.parametrize(
    ("n", "law"),
    [
        (4, PhaseLaw()),
        (4, PhaseLaw.named(LawName.PAPER_SELF)),
        (4, SplayLaw()),
        (5, SplayLaw(agents=5)),
        (32, PhaseLaw()),
    ],
    ids=["4", "4-paper-self", "4-splay", "5-splay-n", "32"],
)
def test_the_engine_interpreted_flies_as_compiled(n: int, law: FormationLaw, disturbed: bool) -> None:
    """The same loops run as Python (a law from outside's ``rate`` called per robot per tick,
    as the agent calls it; a built-in law's kernels interpreted) and compiled, the same
    random draws (loss, gusts): the positions agree to rounding (the built-in laws' bit
    for bit; a law's kernel compiled may round a libm call differently).  N = 32 flies
    over the neighbour table."""
    spec = _spec(n, disturbed, law)
    a = simulate_batch(spec, engine=Engine.INTERPRETED)
    b = simulate_batch(spec, engine=Engine.COMPILED)
    assert a.engine == "interpreted" and b.engine == "compiled"
    diff = _largest_difference(a, b)
    print(f"N = {n} {law.name} {'disturbed' if disturbed else 'calm'}: largest difference {diff:.2e} m")
    assert diff <= POSITION_TOLERANCE
    np.testing.assert_allclose(b.phases_trace, a.phases_trace, atol=1e-9)
    np.testing.assert_array_equal(b.rho_c_violations, a.rho_c_violations)
    np.testing.assert_allclose(b.min_distance, a.min_distance, atol=1e-9)
    for pa, pb in zip(a.phases, b.phases, strict=True):
        np.testing.assert_array_equal(pb.times, pa.times)
        np.testing.assert_allclose(pb.errors, pa.errors, atol=1e-9)
        np.testing.assert_allclose(pb.adjacent, pa.adjacent, atol=1e-9)
        np.testing.assert_allclose(pb.adjacent_mean, pa.adjacent_mean, atol=1e-9)
    if isinstance(law, PhaseLaw):
        np.testing.assert_array_equal(a.positions, b.positions)


def test_parallel_runs_fly_as_serial_ones() -> None:
    spec = BatchSpec(agents=5, timeline=TIMELINE[:1], duration=2.0, runs=9, disturbance=DISTURBED)
    a = simulate_batch(spec, parallel=False)
    b = simulate_batch(spec, parallel=True)
    np.testing.assert_array_equal(b.final_positions, a.final_positions)
    np.testing.assert_array_equal(b.phases[0].errors, a.phases[0].errors)


def _assert_identical(a: BatchResult, b: BatchResult) -> None:
    """Every array two flights measured, bit for bit."""
    for name in ("positions", "references", "phases_trace", "final_positions", "min_distance"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)
    np.testing.assert_array_equal(b.rho_c_violations, a.rho_c_violations)
    for pa, pb in zip(a.phases, b.phases, strict=True):
        for name in ("times", "errors", "adjacent", "adjacent_mean", "min_distance"):
            np.testing.assert_array_equal(getattr(pb, name), getattr(pa, name), err_msg=name)


@pytest.mark.parametrize("disturbed", [False, True], ids=["calm", "disturbed"])
@pytest.mark.parametrize("law", [PhaseLaw(), SplayLaw()], ids=["builtin", "splay"])
def test_the_robots_spread_over_the_cores_fly_as_serial(law: FormationLaw, disturbed: bool) -> None:
    """``fly_robots`` (each run's robots in blocks, one per thread) against ``fly``: the same
    flights bit for bit, calm and with loss, latency and gusts, over the neighbour table,
    a built-in law and a law's kernel, two formations, two runs; N = 65 splits unevenly."""
    spec = BatchSpec(
        agents=65,
        timeline=((0.0, Formation(Shape.CIRCLE, 6.0)), (2.0, Formation(Shape.LINE, 6.0))),
        duration=4.0,
        runs=2,
        seed=5,
        controller=_spec(65, disturbed, law).controller,
        disturbance=DISTURBED if disturbed else Disturbance(),
        record=True,
    )
    _assert_identical(
        simulate_batch(spec, parallel=Spread.SERIAL), simulate_batch(spec, parallel=Spread.ROBOTS)
    )


def test_the_robot_loop_gives_each_block_its_own_vehicles(monkeypatch: pytest.MonkeyPatch) -> None:
    """A fleet with a parameter row per vehicle: each block flies its own vehicles' rows
    (a heavier vehicle every third), as the serial loop does."""
    from uavswarm.core.dynamics import QuadrotorModel
    from uavswarm.core.vehicles import MAMBO
    from uavswarm.sim import engineworld

    heavy = dataclasses.replace(MAMBO, mass=1.3 * MAMBO.mass)
    monkeypatch.setattr(engineworld, "QuadrotorModel", lambda v: QuadrotorModel([v, v, heavy] * 11))
    spec = dataclasses.replace(_spec(33, False, PhaseLaw()), runs=1, duration=2.0)
    _assert_identical(
        simulate_batch(spec, parallel=Spread.SERIAL), simulate_batch(spec, parallel=Spread.ROBOTS)
    )


def test_the_robot_loop_interpreted_flies_as_serial() -> None:
    """The robot loop as Python, a law from outside's ``rate`` called per robot (the fallback's
    path), flies as the serial loop as Python, bit for bit."""
    spec = dataclasses.replace(_spec(33, True, SplayLaw()), duration=0.3)
    a = simulate_batch(spec, engine=Engine.INTERPRETED, parallel=Spread.SERIAL)
    b = simulate_batch(spec, engine=Engine.INTERPRETED, parallel=Spread.ROBOTS)
    assert a.engine == b.engine == "interpreted"
    _assert_identical(a, b)


def test_the_loop_is_picked_from_the_batch() -> None:
    """Many runs spread the runs; one large flight its robots; a small one, or one core, serial."""

    def spread(n: int, runs: int, parallel: bool | Spread | None = None) -> Spread:
        return spread_of(BatchSpec(agents=n, timeline=TIMELINE[:1], duration=1.0, runs=runs), parallel)

    several = robot_blocks(ROBOTS_FROM) > 1
    assert spread(4, 50) is Spread.RUNS
    assert spread(ROBOTS_FROM, 1) is (Spread.ROBOTS if several else Spread.SERIAL)
    assert spread(ROBOTS_FROM - 1, 1) is Spread.SERIAL
    assert spread(1024, 50, parallel=False) is Spread.SERIAL
    assert spread(1024, 1, parallel=True) is Spread.ROBOTS
    assert spread(4, 2, parallel=True) is Spread.RUNS
    assert spread(4, 1, parallel=Spread.ROBOTS) is Spread.ROBOTS


def _arguments(fn: object, rng: random.Random) -> list[object]:
    """Random arguments for one kernel, by its parameters' names and annotations."""
    import inspect

    out: list[object] = []
    for p in inspect.signature(fn).parameters.values():  # type: ignore[arg-type]
        kind = str(p.annotation)
        if p.name in ("shape",):
            out.append(rng.choice([formation.CIRCLE_CODE, formation.LINE_CODE, formation.SECTOR_CODE]))
        elif p.name in ("hops", "count", "n", "size", "seen", "at"):
            out.append({"hops": rng.randint(1, 6), "n": rng.randint(2, 9)}.get(p.name, 0))
        elif "bool" in kind:
            out.append(rng.random() < 0.5)
        elif "Floats" in kind:
            out.append(np.array([rng.uniform(-4.0, 4.0) for _ in range(40)]))
        else:
            positive = p.name in ("limit", "leak", "lag", "h", "time_constant")
            out.append(rng.uniform(0.01, 2.0) if positive else rng.uniform(-4.0, 4.0))
    return out


@pytest.mark.skipif(not ENABLED, reason="compilation is off (UAVSWARM_NO_JIT)")
@pytest.mark.parametrize("kernel", KERNELS, ids=lambda k: f"{k.__module__.rsplit('.', 1)[-1]}.{k.__name__}")
def test_kernel_compiled_gives_what_it_gives_interpreted(kernel: object) -> None:
    """Every kernel the engine compiles, on random arguments: bit for bit the agent's numbers."""
    import numba

    fast = numba.njit(kernel)
    rng = random.Random(7)
    for _ in range(300):
        args = _arguments(kernel, rng)
        plain_args = [a.copy() if isinstance(a, np.ndarray) else a for a in args]
        want = kernel(*plain_args)  # type: ignore[operator]
        got = fast(*args)
        assert np.array_equal(np.asarray(got), np.asarray(want), equal_nan=True), (kernel, args)
        for a, b in zip(args, plain_args, strict=True):
            if isinstance(a, np.ndarray):
                np.testing.assert_array_equal(a, b)  # the same scratch written


def test_ring_and_kuramoto_kernels_compiled_on_heard_sets() -> None:
    """The phase-rate kernels on realistic heard sets (ties, the fixed node, hops)."""
    import numba

    rate = numba.njit(lawkernels.phase_rate)
    rng = random.Random(3)
    for _ in range(2000):
        count = rng.randint(0, 12)
        grid = rng.random() < 0.3
        phases = np.array(
            [rng.choice([k * math.pi / 4 - math.pi for k in range(8)]) if grid else rng.uniform(-3.2, 3.2)
             for _ in range(count)] + [0.0] * (16 - count)
        )  # fmt: skip
        ids = np.array([float(rng.randint(1, 20)) for _ in range(16)])
        args = (
            rng.random() < 0.5, rng.random() < 0.5, rng.uniform(0.5, 3.0), rng.randint(1, 16),
            float(rng.randint(1, 20)), rng.uniform(-math.pi, math.pi), ids, phases, count,
            rng.choice([math.pi, 0.7, -2.0]), rng.random() < 0.6,
        )  # fmt: skip
        want = lawkernels.phase_rate(*args, [0.0] * 16, [0.0] * 16)
        assert rate(*args, np.zeros(16), np.zeros(16)) == want


def test_the_agent_classes_call_the_kernels() -> None:
    """Each formula exists once: the agent's classes give what the kernels give."""
    f = Formation(Shape.SECTOR, 0.9, 3 * math.pi / 2, target=(0.1, -0.2))
    assert formation.map_phase(f, 0.4, 1.0) == formation.reference_xy(2, 0.9, f.alpha, 0.1, -0.2, 0.4, 1.0)
    p = repulsion.RepulsionParams()
    assert repulsion.pair_force((0.1, 0.0, 1.0), (0.0, 0.2, 0.0), (0.0, 0.3, 1.0), (0.0, 0.0, 0.0), p) == (
        repulsion.pair_force_of(0.1, -0.3, 0.0, 0.0, 0.2, 0.0, p.k_rep, p.k_rep_v, p.k_rep_close,
                                p.min_distance, p.rho_0)
    )  # fmt: skip
    assert control_kernels.norm_xy(3.0, 4.0) == 5.0


def test_a_spacing_that_is_no_number_is_an_infinite_error() -> None:
    """A flight gone to nan never counts as formed (max would pass over the nan)."""
    lam = 1.0
    assert sample_error(np.array([1.01, 0.98]), lam) == pytest.approx(0.02)
    assert sample_error(np.array([1.01, math.nan, 0.98]), lam) == math.inf


@pytest.mark.parametrize("spread", list(Spread))
def test_a_formation_flown_in_slices_of_one_tick_flies_as_one_call(
    spread: Spread, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The engine calls its loop on slices of each formation's ticks, so that a signal is
    handled between two (sim/enginelaw.py ``fly_phase``): one tick per call, the flights
    are those of one call per formation bit for bit, over three formations, with loss,
    latency and gusts, in each of the three loops."""
    from uavswarm.sim import engine, enginelaw

    spec = dataclasses.replace(_spec(9 if spread is not Spread.ROBOTS else 33, True, PhaseLaw()), runs=3)
    calls: list[int] = []
    fly = enginelaw.fly_phase

    def counted(law: FormationLaw, loop: enginelaw.Loop, flight: tuple) -> None:  # type: ignore[type-arg]
        def call(*args: object) -> None:
            calls.append(1)
            loop(*args)  # type: ignore[arg-type]

        fly(law, call, flight)

    monkeypatch.setattr(engine, "fly_phase", counted)
    whole = simulate_batch(spec, parallel=spread)
    assert len(calls) == len(spec.timeline)  # these flights are shorter than a slice
    calls.clear()
    monkeypatch.setattr(enginelaw, "SLICE", 0.0)
    sliced = simulate_batch(spec, parallel=spread)
    ticks = round(spec.duration * spec.control_rate)
    assert len(calls) == ticks
    _assert_identical(whole, sliced)
