"""The compiled engine of the in-process simulator: sim/batchsim.py's flights, the control
law being the agent's kernels (core/) compiled with the radio, the vehicles and the
meter into one loop over runs, robots and each robot's neighbour slots
(sim/engineloop.py).  The built-in laws (``PhaseLaw``) run their kernels of core/; a
law from outside runs the kernel it offers (core/lawapi.py ``LawKernel``), compiled
into the same loop; one that offers none, or whose kernel does not compile, flies the
same loop as Python, its ``rate`` called per robot per tick (sim/enginelaw.py).

This module sets the flight up (the arrays, the parameters as the kernels take them)
and gathers what the loop measured into a ``BatchResult``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from enum import StrEnum
from typing import TYPE_CHECKING, Any

import numpy as np

from uavswarm.core.constants import RHO_C
from uavswarm.core.dynamics import QuadrotorModel
from uavswarm.core.formation import Formation, Shape, expected_spacing
from uavswarm.core.jit import interpreted as plain
from uavswarm.core.lawapi import FormationLaw, max_rate
from uavswarm.core.laws import MAX_HOPS, LawName, PhaseLaw
from uavswarm.core.position_control import INTEGRAL_LEAK, INTEGRAL_LIMIT, design_lqr
from uavswarm.core.repulsion import RepulsionParams
from uavswarm.sim import neighbours
from uavswarm.sim.batchresult import BatchResult, PhaseResult
from uavswarm.sim.enginecontrol import CTL, STATE, Z_REF
from uavswarm.sim.enginelaw import answer_of, fallback_reason, fly_phase, law_loops, law_start_phases
from uavswarm.sim.engineloop import robot_blocks, setup_tables, start_phases
from uavswarm.sim.engineradio import G_LEN, GUST

if TYPE_CHECKING:
    from uavswarm.sim.batchsim import BatchSpec

PARALLEL_FROM = 8
"""Batches of this many runs or more spread them over the cores (``fly_parallel``)."""
ROBOTS_FROM = 32
"""Smaller batches of flights of this many robots or more spread each flight's robots over
the cores (``fly_robots``).  Measured on two cores, one flight: 0.96 times the serial
loop's speed at N = 16, 1.07 at 24, 1.13 at 32, 1.34 at 64, 1.8 at 256; below it,
waking the threads at every tick costs more than they save."""
CHUNK = 100
"""Ticks flown between two draws of the random numbers they use (and two parallel launches)."""
BUFFER = 40_000_000
"""Bytes of those draws at most."""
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


def formation_tuple(
    law: FormationLaw, f: Formation
) -> tuple[int, float, float, float, float, float, float, bool, float]:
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
    for a law with a ``fallback_reason``.

    Long, for a reason: it lays out every array the compiled loop reads and writes, in
    the order of the loop's world tuple (sim/engineloop.py), which is easier to check
    against the loop in one place than split over helpers passing them back."""
    from uavswarm.sim.batchsim import start_positions

    law = spec.controller.law
    if not interpreted and (reason := fallback_reason(law)) is not None:
        raise ValueError(f"law {law.name} cannot be compiled: {reason}")
    flights, _, params = law_loops(law, interpreted)
    spread = spread_of(spec, parallel if isinstance(parallel, Spread) or not interpreted else False)
    setup, starts = (
        (plain(setup_tables), plain(start_phases)) if interpreted else (setup_tables, start_phases)
    )
    cfg, m, n = spec.controller, spec.runs, spec.agents
    dist = spec.disturbance
    rng = np.random.default_rng(spec.seed)
    tick = 1.0 / spec.control_rate
    substeps = round(spec.physics_rate / spec.control_rate)
    ticks = math.ceil(spec.duration / tick - 1e-9)
    delay = round(dist.latency / tick)

    pos = np.zeros((m * n, 3))
    pos[:, :2] = start_positions(spec).reshape(m * n, 2)
    pos[:, 2] = spec.timeline[0][1].altitude
    vel, euler, rates = np.zeros((m * n, 3)), np.zeros((m * n, 3)), np.zeros((m * n, 3))
    fleet = (pos, vel, euler, rates, QuadrotorModel(spec.vehicle).params)
    ctl = np.zeros((m, n, CTL))
    ctl[..., Z_REF] = pos[:, 2].reshape(m, n)
    # The states sent, in a ring deep enough to hold every state still fresh enough to be
    # used (sent at most the latency plus the neighbour timeout ago); each robot keeps the
    # slot of the last it heard from each other one.
    ring = delay + math.ceil(spec.neighbour_timeout / tick) + 2
    heard, heard_t = np.zeros((m, n, n), dtype=np.int64), np.full((m, n, n), -np.inf)
    # The links of a tick are of the X-Y positions at its start, kept apart from ``pos``
    # (the world's part of each tick writes them), so that robots can move meanwhile.
    radio = (
        heard,
        heard_t,
        np.zeros((ring, m, n, STATE)),
        delay,
        spec.rho_comm**2,
        dist.loss,
        spec.neighbour_timeout,
        pos[:, :2].copy(),
    )
    sparse = n >= neighbours.SPARSE_FROM
    skin = neighbours.SKIN
    reach2, moved2 = (spec.rho_comm + skin) ** 2, (0.499 * skin) ** 2
    cols, counts, built_xy = (
        np.zeros((m, n, n), dtype=np.int64),
        np.zeros((m, n), dtype=np.int64),
        np.zeros((m, n, 2)),
    )
    table = (cols, counts, built_xy, np.zeros((m, n), dtype=np.int64), np.full((m, n), -np.inf))
    setup(pos, sparse, heard, heard_t, table, reach2, spec.neighbour_timeout)
    # The control's scratch: a row per run, or over the robots a row per block of them.
    rows = robot_blocks(n) if spread is Spread.ROBOTS else m
    scratch = (
        np.zeros((rows, n)),
        np.zeros((rows, n)),
        np.zeros((rows, n), dtype=np.int64),
        np.zeros((rows, MAX_HOPS)),
        np.zeros((rows, MAX_HOPS)),
        np.zeros((rows, n)),
        np.zeros((rows, n)),
    )
    gusty = dist.gust_accel > 0.0 and dist.gust_rate > 0.0
    gust = np.zeros((m * n, GUST))
    gust[:, G_LEN] = 1.0
    # The draws of ``chunk`` ticks at a time, made before the runs fly them (about 40 MB at most).
    per_tick = (m * n * n if dist.loss > 0.0 else 0) + (substeps * m * n * 3 if gusty else 0)
    chunk = max(1, min(CHUNK, BUFFER // (8 * max(1, per_tick))))
    wind = (
        rng,
        gusty,
        gust,
        np.zeros((chunk, substeps if gusty else 0, m * n, 3)),
        np.zeros((chunk, m * n * n if dist.loss > 0.0 else 0)),
        dist.gust_rate,
        dist.gust_accel,
        float(dist.gust_duration[0]),
        float(dist.gust_duration[1]),
    )
    v = spec.vehicle
    ctl_p, rep = control_tuple(spec), repulsion_tuple(cfg.repulsion)
    gains = np.array(design_lqr(cfg.lqr, v).flat)
    u = np.zeros((m * n, 4))
    loop = {Spread.SERIAL: flights.serial, Spread.RUNS: flights.runs, Spread.ROBOTS: flights.robots}[spread]

    command_ticks = [round(t / tick) for t, _ in spec.timeline]
    if command_ticks[0] != 0:
        raise ValueError("the timeline's first formation must start at 0 s")
    ends = [*command_ticks[1:], ticks]
    sample_every = max(1, round(spec.control_rate / spec.sample_rate))
    window_ticks = max(1, round(spec.settle_window / tick))
    run_min = np.full(m, np.inf)
    violated = np.zeros((m, n, n), dtype=bool)
    pos_sum = np.zeros((m, n, 3))
    rec: dict[str, list[Any]] = {"t": [], "pos": [], "ref": [], "phase": []}
    result = BatchResult(
        spec=spec, sim_seconds=ends[-1] * tick, engine="interpreted" if interpreted else "compiled"
    )
    for c, (_, f) in enumerate(spec.timeline):
        k0, k1 = command_ticks[c], ends[c]
        form = formation_tuple(law, f)
        if c == 0 and isinstance(law, PhaseLaw):
            unrolled = law.name is LawName.RING_UNROLLED
            starts(pos, ctl, spec.rho_comm**2, unrolled, *form[:5], form[6], form[7])
        elif c == 0:
            law_start_phases(law, f, pos, ctl, spec.rho_comm**2)
        sampled = [k for k in range(k0, k1) if k % sample_every == 0 or k + 1 == k1]
        samples = np.full(max(0, k1 - k0), -1, dtype=np.int64)
        samples[np.array(sampled, dtype=np.int64) - k0] = np.arange(len(sampled))
        s = len(sampled)
        pairs = n if f.shape is Shape.CIRCLE and n > 2 else max(1, n - 1)
        phase_min, errors = np.full(m, np.inf), np.zeros((m, s))
        final, mean = np.zeros((m, pairs)), np.zeros((m, pairs))
        shape = (s, m, n) if spec.record else (0, m, n)
        rec_pos, rec_ref, rec_phase = np.zeros((*shape, 3)), np.zeros((*shape, 2)), np.zeros(shape)
        meter = (
            expected_spacing(f, n),
            RHO_C,
            spec.rho_comm,
            run_min,
            phase_min,
            violated,
            pos_sum,
            errors,
            final,
            mean,
            spec.record,
            rec_pos,
            rec_ref,
            rec_phase,
            form[0],
            form[2],
            form[3],
            form[4],
        )
        w = (
            tick,
            substeps,
            tick / substeps,
            sparse,
            moved2,
            reach2,
            fleet,
            ctl,
            u,
            radio,
            table,
            scratch,
            wind,
            law_tuple(law, params),
            form,
            ctl_p,
            rep,
            gains,
            meter,
        )
        fly_phase(law, loop, (k0, k1, window_ticks, samples, chunk, w))
        times = np.array([k * tick + tick for k in sampled])
        if spec.record:
            rec["t"].extend(times.tolist())
            rec["pos"].append(rec_pos)
            rec["ref"].append(rec_ref)
            rec["phase"].append(rec_phase)
        result.phases.append(
            PhaseResult(
                formation=f,
                start=spec.timeline[c][0],
                end=k1 * tick,
                lam=expected_spacing(f, n),
                adjacent=final,
                errors=errors,
                times=times,
                min_distance=phase_min,
                adjacent_mean=mean,
                settle_window=spec.settle_window,
            )
        )
    result.min_distance = run_min
    result.rho_c_violations = violated.sum(axis=(1, 2))
    result.final_positions = pos.reshape(m, n, 3).copy()
    if spec.record:
        result.times = np.array(rec["t"])
        result.positions = np.concatenate(rec["pos"])
        result.references = np.concatenate(rec["ref"])
        result.phases_trace = np.concatenate(rec["phase"])
    return result
