"""``operator sim``: the fast simulator, no network."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import sys
import time
from collections.abc import Iterator

import numpy as np

from uavswarm.agent.config import AgentConfig
from uavswarm.agent.flags import (
    add_law_flags,
    add_phase_reading_flags,
    add_vehicle_flag,
    law_from_args,
    reference_lead_of,
)
from uavswarm.common.runtime import Interrupted, interrupt_on_signals
from uavswarm.core.constants import MAX_POSITION
from uavswarm.core.formation import Formation, Shape, farthest_coordinate
from uavswarm.core.position_control import ObserverParams
from uavswarm.core.timelines import ScenarioParams, paper_2
from uavswarm.sim.batchresult import BatchResult, fallback_notice
from uavswarm.sim.batchsim import (
    BatchSpec,
    Disturbance,
    Engine,
    engine_for,
    join_runs,
    shares_stream,
    simulate_batch,
    split_runs,
)
from uavswarm.sim.cluster import (
    ConnectInterrupted,
    SchedulerLostError,
    add_scheduler_flags,
    connect,
    disconnect,
    run_all,
    size,
)
from uavswarm.world.layout import Layout

MAX_SIM_AGENTS = 1024


class OfflineError(ValueError):
    """A refused argument: the message names it and the allowed range."""


def add_sim_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    text = "fly N simulated agents in this process on a simulated clock (no network), and measure"
    p = sub.add_parser("sim", help=text, description=text)
    p.add_argument("--agents", type=int, required=True, help=f"number of agents N, in [2, {MAX_SIM_AGENTS}]")
    form = p.add_mutually_exclusive_group()
    form.add_argument("--shape", choices=[s.value for s in Shape], default=None, help="one formation")
    form.add_argument(
        "--scenario",
        choices=["paper-2"],
        default=None,
        help="the paper's scenario-2 timeline (circle, line, sector) from hover",
    )
    add_law_flags(p)
    add_phase_reading_flags(p)
    add_vehicle_flag(p, flies="of every robot, flown and designed for")
    p.add_argument("--radius", type=float, default=0.8, help="R [m] (default: %(default)s)")
    p.add_argument("--alpha", type=float, default=None, help="alpha_F / alpha_S [rad]")
    p.add_argument("--target", type=float, nargs=2, default=[0.0, 0.0], metavar=("X", "Y"))
    p.add_argument("--altitude", type=float, default=0.8, help="[m] (default: %(default)s)")
    p.add_argument("--duration", type=float, default=None, help="[s] (default: 40, or the scenario's)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--runs", type=int, default=1, help="flights, seeds seed..seed+runs-1 (default: 1)")
    p.add_argument(
        "--layout",
        choices=[x.value for x in Layout],
        default=None,
        help="start positions (default: paper with --scenario, else random)",
    )
    p.add_argument("--rho-comm", type=float, default=2.0, help="radio range [m] (default: %(default)s)")
    p.add_argument("--loss", type=float, default=0.0, help="radio loss probability (default: 0)")
    p.add_argument("--latency", type=float, default=0.0, help="radio latency [s] (default: 0)")
    p.add_argument("--gusts", type=float, default=0.0, help="peak gust acceleration [m/s^2] (default: 0)")
    p.add_argument(
        "--engine",
        choices=[e.value for e in Engine],
        default=None,
        help="compiled: the engine's loop compiled with the law's kernel; interpreted: the same loop "
        "as Python, the law's rate called per robot per tick (default: compiled, or interpreted for "
        "a law the engine cannot compile, which a line on stderr says)",
    )
    add_scheduler_flags(p, "the runs, in chunks of consecutive seeds")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _check(ok: bool, message: str) -> None:
    if not ok:
        raise OfflineError(message)


def sim_spec(args: argparse.Namespace) -> BatchSpec:
    _check(
        2 <= args.agents <= MAX_SIM_AGENTS, f"--agents must be in [2, {MAX_SIM_AGENTS}], got {args.agents}"
    )
    _check(1 <= args.runs <= 10_000, f"--runs must be in [1, 10000], got {args.runs}")
    for name in ("radius", "altitude", "rho_comm"):
        v = getattr(args, name)
        _check(
            math.isfinite(v) and v > 0.0, f"--{name.replace('_', '-')} must be positive and finite, got {v}"
        )
    _check(args.seed >= 0, f"--seed must be >= 0, got {args.seed}")
    _check(0.0 <= args.loss < 1.0, f"--loss must be in [0, 1), got {args.loss}")
    _check(0.0 <= args.latency <= 2.0, f"--latency must be in [0, 2] s, got {args.latency}")
    _check(0.0 <= args.gusts <= 5.0, f"--gusts must be in [0, 5] m/s^2, got {args.gusts}")
    try:
        law = law_from_args(args)
    except ValueError as exc:
        raise OfflineError(str(exc)) from None
    _check(
        args.gust_observer == 0.0 or (math.isfinite(args.gust_observer) and args.gust_observer > 0.0),
        f"--gust-observer must be 0 or a positive time constant, got {args.gust_observer}",
    )
    observer = ObserverParams(time_constant=args.gust_observer) if args.gust_observer else None
    try:
        lead = reference_lead_of(args)
    except ValueError as exc:
        raise OfflineError(str(exc)) from None
    target = (float(args.target[0]), float(args.target[1]))
    if args.scenario == "paper-2":
        alpha_f = math.pi / 4 if args.alpha is None else args.alpha
        try:
            events = paper_2(
                ScenarioParams(radius=args.radius, altitude=args.altitude, target=target, line_alpha=alpha_f)
            ).events
        except ValueError as exc:  # the scenario's formations' own checks
            raise OfflineError(f"paper-2's formations: {exc}") from None
        t0 = events[0][0]
        timeline = tuple((t - t0, f) for t, f in events if isinstance(f, Formation))
        duration = args.duration if args.duration is not None else paper_2().end - t0
        layout = Layout(args.layout) if args.layout else Layout.PAPER
    else:
        shape = Shape(args.shape or "circle")
        alpha = args.alpha
        if alpha is None:
            alpha = 3 * math.pi / 2 if shape is Shape.SECTOR else 0.0
        try:
            f = Formation(shape, args.radius, alpha, target=target, altitude=args.altitude)
        except ValueError as exc:
            raise OfflineError(str(exc)) from None
        timeline = ((0.0, f),)
        duration = args.duration if args.duration is not None else 40.0
        layout = Layout(args.layout) if args.layout else Layout.RANDOM
    for _, f in timeline:  # the world's arena (core/constants.py), which no flight may leave
        far = max(farthest_coordinate(f.shape, f.radius, f.target), f.altitude)
        _check(
            far <= MAX_POSITION,
            f"--radius, --target and --altitude: the {f.shape.value}'s references would reach {far:g} m"
            f" along an axis, beyond the arena's +-{MAX_POSITION:g} m",
        )
    too_short = f"--duration must be a control period or more past {timeline[-1][0]:g} s, got {duration}"
    _check(math.isfinite(duration) and duration > timeline[-1][0], too_short)
    gusts = Disturbance(
        loss=args.loss, latency=args.latency, gust_accel=args.gusts, gust_rate=0.1 if args.gusts else 0.0
    )
    spec = BatchSpec(
        agents=args.agents,
        timeline=timeline,
        duration=duration,
        runs=args.runs,
        seed=args.seed,
        controller=AgentConfig(id=1, law=law, observer=observer, vehicle=args.vehicle, reference_lead=lead),
        layout=layout,
        rho_comm=args.rho_comm,
        disturbance=gusts,
        vehicle=args.vehicle,
    )
    _check(duration >= timeline[-1][0] + 1.0 / spec.control_rate, too_short)
    return spec


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
"""The signals that stop ``operator sim``'s flights and ``study``'s sweep (``interruptible``)."""


@contextlib.contextmanager
def interruptible() -> Iterator[None]:
    """Inside, SIGINT, SIGTERM and SIGHUP raise ``Interrupted`` in the main thread
    (common/runtime.py ``interrupt_on_signals``): a flight stops between two calls of the
    compiled loop (sim/enginelaw.py ``fly_phase``), where SIGTERM would otherwise end the
    process at once and SIGINT wait for the formation's last tick.  The handlers before
    are set again after."""
    previous = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    interrupt_on_signals()
    try:
        yield
    finally:
        for s, handler in previous.items():
            if handler is not None:  # None: a handler not set from Python, left as it is
                signal.signal(s, handler)


def sim(args: argparse.Namespace) -> int:
    spec = sim_spec(args)
    notice = fallback_notice(spec.controller.law)
    if notice is not None:
        print(notice, file=sys.stderr)
    engine = engine_for(spec.controller.law) if args.engine is None else Engine(args.engine)
    if engine is Engine.COMPILED and notice is not None:
        raise OfflineError(f"--engine compiled: {notice}")
    try:
        with interruptible():
            result, wall, jit, cluster = _fly(spec, engine, args)
    except Interrupted as exc:
        what = ": the flights are stopped"
        if isinstance(exc, ConnectInterrupted):
            what = f" {exc.during}: no flight had started"
        print(f"operator sim: interrupted by {exc.name}{what}, nothing is printed", file=sys.stderr)
        return 128 + exc.signum
    except SchedulerLostError as lost:
        runs = sum(part.spec.runs for part in lost.done.values())
        done = f": {len(lost.done)} of {lost.total} chunks of runs had come back ({runs} of {spec.runs} runs)"
        when = done if lost.total else " before the runs were sent"  # as the cluster's size was asked
        print(f"operator sim: {lost}{when}; nothing is printed", file=sys.stderr)
        return 1
    runs = [result.to_json(r) for r in range(spec.runs)]
    speed = {"wall_s": round(wall, 3), "x_real_time": round(result.sim_seconds * spec.runs / wall, 1)}
    if jit is not None:
        # The compiled engine's first call (compiled, or loaded from numba's cache), not in wall_s.
        speed["jit_s"] = round(jit, 3)
    if args.json:
        out = dict(runs[0]) if spec.runs == 1 else {"agents": spec.agents, "runs": runs}
        out.update(speed)
        out["law_path"] = result.engine
        if cluster:
            out["cluster"] = cluster
        if notice is not None:
            out["notice"] = notice
        print(json.dumps(out))
        return 0
    print(render_sim(result, runs, speed))
    return 0


def _fly(
    spec: BatchSpec, engine: Engine, args: argparse.Namespace
) -> tuple[BatchResult, float, float | None, dict[str, object]]:
    """The flights, here or on the cluster: the result, its wall time [s], the compiled
    engine's first call [s] (None: not here, or interpreted) and the cluster's size."""
    if args.scheduler is not None:
        t0 = time.perf_counter()
        result, cluster = _on_cluster(spec, engine, args.scheduler, args.scheduler_timeout)
        return result, time.perf_counter() - t0, None, cluster
    _check_memory(spec)
    jit = None
    if engine is Engine.COMPILED:
        from uavswarm.sim.engine import warm_up

        jit = warm_up(spec)
    t0 = time.perf_counter()
    result = simulate_batch(spec, engine=engine)
    return result, time.perf_counter() - t0, jit, {}


def _check_memory(spec: BatchSpec) -> None:
    """OfflineError, before anything flies, for a batch whose tables over pairs would take
    more than half of this machine's memory (numpy's MemoryError, else, or the swap)."""
    from uavswarm.sim.engine import pair_tables_bytes

    need, have = pair_tables_bytes(spec), os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    _check(
        need <= have / 2,
        f"--runs {spec.runs} of --agents {spec.agents}: their tables over pairs take about"
        f" {need / 1e9:.1f} GB, over half of this machine's {have / 1e9:.1f} GB; fly fewer runs"
        " at a time, or send them to a cluster (--scheduler)",
    )


def fly_chunk(spec: BatchSpec, engine: Engine) -> BatchResult:
    """One chunk of runs, on a worker: one core (the worker's threads are its parallelism)."""
    return simulate_batch(spec, engine=engine, parallel=False)


def _on_cluster(
    spec: BatchSpec, engine: Engine, address: str, timeout: float
) -> tuple[BatchResult, dict[str, object]]:
    """Fly ``spec`` on the Dask cluster at ``address``: its runs split into chunks of
    consecutive seeds (two per worker thread), each a batch of its own, joined in seed
    order; the same numbers as one call here (sim/batchsim.py ``split_runs``)."""
    client = connect(address, timeout)
    try:
        workers, threads = size(client, timeout=timeout)
        chunks = split_runs(spec, 2 * threads)
        if len(chunks) == 1 and spec.runs > 1 and shares_stream(spec):
            print(
                "the runs draw their losses and gusts from one random stream, so they fly as one "
                "chunk on one worker (split, their numbers would change)",
                file=sys.stderr,
            )
        items = [
            (f"runs {c.seed}..{c.seed + c.runs - 1} of {spec.agents} agents", (c, engine)) for c in chunks
        ]
        parts = run_all(client, fly_chunk, items)
    finally:
        disconnect(client)
    return join_runs(spec, parts), {"workers": workers, "chunks": len(chunks)}


def render_sim(result: BatchResult, runs: list[dict[str, object]], speed: dict[str, float]) -> str:
    lines = []
    for k, ph in enumerate(result.phases):
        lines.append(
            f"{ph.formation.shape.value:<7} from {ph.start:5.1f} s  lambda {ph.lam:.3f} m  "
            f"spread max {ph.spread.max() * 100:6.2f} %  "
            f"within 5 % {_worst(ph.converge_s(0.05))}, 2 % "
            f"{_worst(ph.converge_s(0.02))} (worst run)  min distance {ph.min_distance.min():.3f} m"
        )
        if len(runs) == 1:
            phases = runs[0]["phases"]
            assert isinstance(phases, list)
            lines.append(f"        adjacent distances: {phases[k]['adjacent_distances']}")
    viol = int(result.rho_c_violations.sum())
    lines.append(
        f"min distance over the run {result.min_distance.min():.3f} m; pairs closer than rho_c: {viol}; "
        f"{speed['x_real_time']}x real time ({speed['wall_s']} s"
        + (f", and {speed['jit_s']} s to compile or load the engine)" if "jit_s" in speed else ")")
    )
    return "\n".join(lines)


def _worst(times: np.ndarray) -> str:
    """After the slowest run's convergence time, or "never" if some run did not converge
    (``PhaseResult.converge_s``: within the band to the end, held for the settle window)."""
    return "never" if not np.isfinite(times).all() else f"after {float(times.max()):.1f} s"
