"""The compiled engine of the in-process simulator: sim/batchsim.py's flights, the control
law being the agent's kernels (core/) compiled with the radio, the vehicles and the
meter into one loop over runs, robots and each robot's neighbour slots
(sim/engineloop.py).  The built-in laws (``PhaseLaw``) run their kernels of core/; a
law from outside runs the kernel it offers (core/lawapi.py ``LawKernel``), compiled
into the same loop; one that offers none, or whose kernel does not compile, flies the
same loop as Python, its ``rate`` called per robot per tick (sim/enginelaw.py).

This module sets the flight up (the parameters as the kernels take them, the arrays
laid out by sim/engineworld.py), flies it a formation at a time and gathers what the
loop measured into a ``BatchResult``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from enum import StrEnum
from typing import TYPE_CHECKING, Any

import numpy as np

from uavswarm.core.formation import Formation
from uavswarm.core.jit import interpreted as plain
from uavswarm.core.lawapi import FormationLaw, max_rate
from uavswarm.core.laws import LawName, PhaseLaw
from uavswarm.core.position_control import INTEGRAL_LEAK, INTEGRAL_LIMIT, design_lqr
from uavswarm.core.repulsion import RepulsionParams
from uavswarm.sim import neighbours
from uavswarm.sim.batchresult import BatchResult, PhaseResult
from uavswarm.sim.enginelaw import answer_of, fallback_reason, fly_phase, law_loops, law_start_phases
from uavswarm.sim.engineloop import Loop, robot_blocks, setup_tables, start_phases
from uavswarm.sim.engineworld import (
    Array,
    Totals,
    control_state,
    fleet_arrays,
    meter_arrays,
    radio_arrays,
    scratch_arrays,
    table_arrays,
    wind_arrays,
)

if TYPE_CHECKING:
    from uavswarm.sim.batchsim import BatchSpec

PARALLEL_FROM = 8
"""Batches of this many runs or more spread them over the cores (``fly_parallel``)."""
ROBOTS_FROM = 32
"""Smaller batches of flights of this many robots or more spread each flight's robots over
the cores (``fly_robots``).  Measured on two cores, one flight: 0.96 times the serial
loop's speed at N = 16, 1.07 at 24, 1.13 at 32, 1.34 at 64, 1.8 at 256; below it,
waking the threads at every tick costs more than they save."""
PAIR_BYTES = 25
"""Bytes a batch holds per ordered pair of robots of each run: the slot heard and its time,
the neighbour table's column, whether the pair came within rho_c (``simulate_compiled``)."""


def pair_tables_bytes(spec: BatchSpec) -> int:
    """The memory ``simulate_compiled`` takes for its tables over pairs [bytes]: they grow with
    runs x N^2, and at thousands of runs of a thousand robots no machine holds them."""
    return PAIR_BYTES * spec.runs * spec.agents**2


def law_tuple(
    law: FormationLaw, params: tuple[Any, ...]
) -> tuple[tuple[bool, bool, bool, float, int, bool], tuple[Any, ...]]:
    """The law as ``control_run`` takes it: (builtin, kuramoto, count_self, gain, hops,
    predicts) of a built-in law (all off for any other), and the params of its kernel."""
    if not isinstance(law, PhaseLaw):
        return (False, False, False, 1.0, 1, False), params
    return (
        (
            True,
            law.kuramoto,
            law.name is LawName.PAPER_SELF,
            float(law.gain),
            int(law.hops),
            bool(law.predicts),
        ),
        params,
    )


FormTuple = tuple[int, float, float, float, float, float, float, bool, float]
"""A formation as the kernels take it (``formation_tuple``)."""


def formation_tuple(law: FormationLaw, f: Formation) -> FormTuple:
    """The formation as the kernels take it: shape, R, alpha, target, altitude, the fixed
    node (pi when there is none, as map_phase reads it), whether there is one, the rate bound."""
    fixed = answer_of(law, "fixed_phase", law.fixed_phase, f)
    return (
        f.shape.code,
        f.radius,
        f.alpha,
        float(f.target[0]),
        float(f.target[1]),
        f.altitude,
        math.pi if fixed is None else fixed,
        fixed is not None,
        max_rate(law, f),
    )


def control_tuple(
    spec: BatchSpec,
) -> tuple[float, float, float, float, float, bool, float, float, float, float, float, float, float, float]:
    """The agents' position loop as ``control_run`` takes it (sim/enginecontrol.py)."""
    cfg, obs, v = spec.controller, spec.controller.observer, spec.vehicle
    return (
        cfg.vertical_speed,
        cfg.integrate_within,
        math.inf if cfg.max_tracking_error is None else cfg.max_tracking_error,
        INTEGRAL_LIMIT,
        INTEGRAL_LEAK,
        obs is not None,
        1.0 if obs is None else obs.time_constant,
        1.0 if obs is None else obs.limit,
        1.0 if obs is None else obs.attitude_lag,
        v.mass,
        v.hover_thrust,
        v.max_tilt,
        v.max_thrust,
        cfg.waiting_lead,
    )


def repulsion_tuple(
    rp: RepulsionParams,
) -> tuple[float, float, float, float, float, float, float, float, float, float]:
    """``RepulsionParams`` as ``control_run`` takes them (``spacing_fraction`` None: 0)."""
    return (
        rp.k_rep,
        rp.k_rep_v,
        rp.k_rep_close,
        rp.min_distance,
        rp.rho_0,
        0.0 if rp.spacing_fraction is None else rp.spacing_fraction,
        rp.rho_0_floor,
        rp.transit_gain,
        rp.braking_time,
        rp.max_accel,
    )


class Spread(StrEnum):
    """How ``simulate_compiled`` spreads a batch over the cores (sim/engineloop.py's loops)."""

    SERIAL = "serial"
    """One core: each run in turn (``fly``)."""
    RUNS = "runs"
    """Each run in its own thread (``fly_parallel``)."""
    ROBOTS = "robots"
    """Each run's robots in blocks, one per thread, tick by tick (``fly_robots``).  It waits
    for every thread at every tick, so it wants a core per thread: beside another busy
    process it runs several times slower than ``SERIAL`` (measured on two cores, N = 256:
    7x real time against 48x), so a caller that shares the cores passes
    ``parallel=False``, as a cluster's workers do."""


def spread_of(spec: BatchSpec, parallel: bool | Spread | None = None) -> Spread:
    """The loop ``simulate_compiled`` flies ``spec`` on: ``parallel`` if it is a ``Spread``;
    False: ``SERIAL``; True: over the cores, the runs if there are several, else the
    robots; None: the runs from ``PARALLEL_FROM`` runs, else the robots from
    ``ROBOTS_FROM`` robots (with more than one thread), else serial."""
    if isinstance(parallel, Spread):
        return parallel
    if parallel is False:
        return Spread.SERIAL
    if parallel is True:
        return Spread.RUNS if spec.runs > 1 else Spread.ROBOTS
    if spec.runs >= PARALLEL_FROM:
        return Spread.RUNS
    if spec.agents >= ROBOTS_FROM and robot_blocks(spec.agents) > 1:
        return Spread.ROBOTS
    return Spread.SERIAL


def warm_up(spec: BatchSpec, *, parallel: bool | Spread | None = None) -> float:
    """Compile the engine's loops for ``spec``'s law, or load them from the cache, by flying
    two ticks of two robots; returns the seconds it took (the first call's cost)."""
    t0 = time.perf_counter()
    tiny = dataclasses.replace(
        spec,
        agents=2,
        timeline=spec.timeline[:1],
        duration=2.0 / spec.control_rate,
        start_positions=((0.0, 0.0), (1.0, 0.0)),
        record=False,
    )
    simulate_compiled(tiny, parallel=spread_of(spec, parallel))
    return time.perf_counter() - t0


def simulate_compiled(
    spec: BatchSpec, *, parallel: bool | Spread | None = None, interpreted: bool = False
) -> BatchResult:
    """Fly ``spec`` on the compiled engine, spread over the cores as ``spread_of`` picks from
    ``parallel``.  ``interpreted``: the same loops as Python, the law's ``rate`` called per
    robot per tick (a built-in law's kernels interpreted), serial unless ``parallel`` is a
    ``Spread`` (as Python a loop over the cores runs its blocks in turn); it must be set
    for a law with a ``fallback_reason``.  The world the loops fly is laid out in the
    order of their tuple (sim/engineworld.py), then flown a formation at a time."""
    law = spec.controller.law
    if not interpreted and (reason := fallback_reason(law)) is not None:
        raise ValueError(f"law {law.name} cannot be compiled: {reason}")
    flights, _, params = law_loops(law, interpreted)
    spread = spread_of(spec, parallel if isinstance(parallel, Spread) or not interpreted else False)
    setup = plain(setup_tables) if interpreted else setup_tables
    m, n = spec.runs, spec.agents
    tick = 1.0 / spec.control_rate
    substeps = round(spec.physics_rate / spec.control_rate)
    ticks = math.ceil(spec.duration / tick - 1e-9)
    command_ticks = [round(t / tick) for t, _ in spec.timeline]
    if command_ticks[0] != 0:
        raise ValueError("the timeline's first formation must start at 0 s")

    fleet = fleet_arrays(spec)
    pos = fleet[0]
    ctl = control_state(pos, m, n)
    radio = radio_arrays(spec, pos, round(spec.disturbance.latency / tick))
    sparse = n >= neighbours.SPARSE_FROM
    reach2, moved2 = (spec.rho_comm + neighbours.SKIN) ** 2, (0.499 * neighbours.SKIN) ** 2
    table = table_arrays(m, n)
    setup(pos, sparse, radio[0], radio[1], table, reach2, spec.neighbour_timeout)
    rows = robot_blocks(n) if spread is Spread.ROBOTS else m
    wind, chunk = wind_arrays(spec, substeps)
    gains = np.array(design_lqr(spec.controller.lqr, spec.vehicle).flat)
    # The world but its last two elements, the formation and the meter (``w[14]``, ``w[18]``).
    head = (tick, substeps, tick / substeps, sparse, moved2, reach2, fleet, ctl, np.zeros((m * n, 4)),
            radio, table, scratch_arrays(rows, n), wind, law_tuple(law, params))  # fmt: skip
    tail = (control_tuple(spec), repulsion_tuple(spec.controller.repulsion), gains)
    loop = {Spread.SERIAL: flights.serial, Spread.RUNS: flights.runs, Spread.ROBOTS: flights.robots}[spread]

    ends = [*command_ticks[1:], ticks]
    totals = Totals(m, n)
    result = BatchResult(
        spec=spec, sim_seconds=ends[-1] * tick, engine="interpreted" if interpreted else "compiled"
    )
    recorded: list[tuple[Array, Array, Array]] = []
    for c, (start, f) in enumerate(spec.timeline):
        form = formation_tuple(law, f)
        if c == 0:
            _start_phases(law, f, interpreted, pos, ctl, spec.rho_comm**2, form)
        phase, rec = _fly_formation(spec, law, loop, (command_ticks[c], ends[c]), chunk, (f, start, form),
                                    (*head, form, *tail), totals)  # fmt: skip
        result.phases.append(phase)
        recorded.append(rec)
    result.min_distance = totals.run_min
    result.rho_c_violations = totals.violated.sum(axis=(1, 2))
    result.final_positions = pos.reshape(m, n, 3).copy()
    if spec.record:
        result.times = np.concatenate([ph.times for ph in result.phases])
        result.positions = np.concatenate([r[0] for r in recorded])
        result.references = np.concatenate([r[1] for r in recorded])
        result.phases_trace = np.concatenate([r[2] for r in recorded])
    return result


def _start_phases(
    law: FormationLaw,
    f: Formation,
    interpreted: bool,
    pos: Array,
    ctl: Array,
    rho_comm2: float,
    form: FormTuple,
) -> None:
    """Each robot's phase at the start of the flight, written into ``ctl``: a built-in law's
    from the robots' positions (sim/engineloop.py ``start_phases``), any other's as it says."""
    if isinstance(law, PhaseLaw):
        starts = plain(start_phases) if interpreted else start_phases
        unrolled = law.name is LawName.RING_UNROLLED
        starts(pos, ctl, rho_comm2, unrolled, *form[:5], form[6], form[7])
    else:
        law_start_phases(law, f, pos, ctl, rho_comm2)


def _fly_formation(
    spec: BatchSpec,
    law: FormationLaw,
    loop: Loop,
    span: tuple[int, int],
    chunk: int,
    formation: tuple[Formation, float, FormTuple],
    world: tuple[Any, ...],
    totals: Totals,
) -> tuple[PhaseResult, tuple[Array, Array, Array]]:
    """The ticks k0 <= k < k1 of ``span`` flown in one formation (``formation``: it, when it
    was commanded [s] and its tuple), ``world`` the loops' tuple but the meter; what it
    measured, and its recordings (positions, references, phases; empty unless
    ``spec.record``)."""
    k0, k1 = span
    f, start, form = formation
    tick = world[0]
    sample_every = max(1, round(spec.control_rate / spec.sample_rate))
    window_ticks = max(1, round(spec.settle_window / tick))
    sampled = [k for k in range(k0, k1) if k % sample_every == 0 or k + 1 == k1]
    samples = np.full(max(0, k1 - k0), -1, dtype=np.int64)
    samples[np.array(sampled, dtype=np.int64) - k0] = np.arange(len(sampled))
    meter = meter_arrays(spec, f, len(sampled), totals, form)
    fly_phase(law, loop, (k0, k1, window_ticks, samples, chunk, (*world, meter)))
    phase_min, errors, final, mean = meter[4], meter[7], meter[8], meter[9]
    phase = PhaseResult(
        formation=f,
        start=start,
        end=k1 * tick,
        lam=meter[0],
        adjacent=final,
        errors=errors,
        times=np.array([k * tick + tick for k in sampled]),
        min_distance=phase_min,
        adjacent_mean=mean,
        settle_window=spec.settle_window,
    )
    return phase, (meter[11], meter[12], meter[13])
