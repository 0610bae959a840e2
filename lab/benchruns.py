"""The runs of ``operator bench``: a world and N agent processes in real time and the
same in lockstep, each measured on this machine (the in-process simulator's runs:
lab/benchsim.py).

lab/bench.py decides which runs to make and writes the document; this module makes
one run and returns what it measured (lab/benchcollect.py reduces the messages).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import os
import statistics
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from uavswarm.common.keys import Keys
from uavswarm.common.runtime import default_scheduling, interrupts_deferred
from uavswarm.common.session import NetworkOptions, as_peer, open_session
from uavswarm.core.formation import Formation, Shape
from uavswarm.core.metrics import spacing
from uavswarm.core.types import AgentMode, VehicleStatus
from uavswarm.lab.benchcollect import (
    Collector,
    HeardStates,
    cost_summary,
    heard_rates,
    raw_summary,
    traffic_summary,
)
from uavswarm.lab.benchdoc import SPACING, tuned
from uavswarm.lab.benchprobe import start_probe
from uavswarm.lab.benchrecord import Beside, nothing_beside
from uavswarm.lab.procstat import Memory, core_probe, cpu_seconds, cpu_steal, memory_mb, steal_percent
from uavswarm.operator.launcher import LocalRouter, LocalSwarm, default_topology, tuning_args
from uavswarm.operator.observer import SwarmObserver
from uavswarm.operator.timing import agent_tick_summary, radio_summary
from uavswarm.world.options import WorldNodeOptions

if TYPE_CHECKING:
    from uavswarm.lab.bench import BenchOptions

LOG = logging.getLogger("operator")

SPACING_TOLERANCE = 0.05
"""The circle counts as formed when every adjacent distance is within this fraction of lambda."""

DEFAULT_DELIVERY = WorldNodeOptions().radio_delivery.value
"""The world's radio delivery when none is given: the runs at the defaults use it."""


def circle(n: int) -> Formation:
    return Formation(shape=Shape.CIRCLE, radius=SPACING / (2.0 * math.sin(math.pi / n)))


def progress(text: str) -> None:
    print(f"[bench {time.strftime('%H:%M:%S')}] {text}", file=sys.stderr, flush=True)


@contextmanager
def observed(net: NetworkOptions) -> Iterator[tuple[SwarmObserver, Collector]]:
    keys = Keys(net.swarm)
    with open_session(net) as session, SwarmObserver(session, keys) as obs:
        col = Collector(keys)
        subs = [
            session.declare_subscriber(keys.diagnostics_any, col.on_diag),
            session.declare_subscriber(keys.bench_raw, col.on_raw),
        ]
        try:
            yield obs, col
        finally:
            for s in subs:
                s.undeclare()


def spaced(formation: Formation, n: int) -> Callable[[SwarmObserver], bool]:
    def check(o: SwarmObserver) -> bool:
        if o.truth is None:
            return False
        flying = [v.pos for v in o.truth.truth.vehicles if v.status is VehicleStatus.FLYING]
        return (
            len(flying) == n
            and spacing(formation, [(p[0], p[1]) for p in flying]).max_error <= SPACING_TOLERANCE
        )

    return check


def formed_after(
    obs: SwarmObserver, formation: Formation, n: int, t_cmd: float, until: float
) -> float | None:
    """The seconds from ``t_cmd`` (the command, ``time.monotonic``) until the ``n``
    vehicles stood in ``formation`` (``spaced``), waited for until ``until``
    (``time.monotonic``); None if they did not by then."""
    formed = obs.wait_until(spaced(formation, n), until - time.monotonic())
    return time.monotonic() - t_cmd if formed else None


def hovering(n: int) -> Callable[[SwarmObserver], bool]:
    def check(o: SwarmObserver) -> bool:
        states = o.live_states()
        return len(states) == n and all(s.mode is AgentMode.HOVERING for s in states.values())

    return check


def _start(
    n: int,
    net: NetworkOptions,
    out: Path,
    clock: str,
    delivery: str = DEFAULT_DELIVERY,
    rt_priority: int | None = None,
    scheduling: str | None = None,
) -> LocalSwarm:
    world, agent = tuning_args(delivery, rt_priority, scheduling)
    swarm = LocalSwarm(
        agents=n,
        net=net,
        out_dir=out,
        world_args=["--clock", clock, "--log-level", "WARNING", *world],
        agent_args=["--clock", clock, "--log-level", "WARNING", *agent],
    )
    return swarm


def _bring_up(obs: SwarmObserver, swarm: LocalSwarm, n: int) -> float:
    """Start the processes; the seconds until all hover."""
    t0 = time.monotonic()
    swarm.__enter__()
    up = obs.wait_until(
        lambda o: (o.world_alive and len(o.alive_agents) >= n) or bool(swarm.crashed()), 30.0 + 3.0 * n
    )
    if not up or swarm.crashed():
        raise RuntimeError(f"the swarm of {n} did not come up:\n{swarm.tail_logs()}")
    if not obs.wait_until(hovering(n), 60.0):
        states = obs.live_states()
        hovered = sum(1 for s in states.values() if s.mode is AgentMode.HOVERING)
        raise RuntimeError(
            f"{hovered} of the {n} agents hovered after 60 s ({len(states)} heard in the last 0.5 s)"
            f"\n{swarm.tail_logs()}"
        )
    return time.monotonic() - t0


def _stop(swarm: LocalSwarm, obs: SwarmObserver) -> dict[str, int]:
    """The swarm stopped as `operator up` stops it: the agents' grace in the world's time
    while it moves (a swarm slower than real time lands in it)."""
    crashed = [c.name for c in swarm.crashed()]
    codes = swarm.stop(clock=lambda: obs.truth.truth.t if obs.truth is not None else 0.0)
    if crashed:
        LOG.warning("processes exited early: %s", crashed)
    return codes


@dataclass(frozen=True, slots=True)
class _Window:
    """What a real-time run measured after its formation command."""

    t_cmd: float
    """When the command went [s, monotonic]."""
    t_end: float
    """The end of the statistics window [s, monotonic]."""
    steal: float | None
    """CPU steal over the window [%]."""
    cpu: dict[str, float]
    """Per process, its CPU use over the window [% of one core]."""
    router_cpu: float | None
    """The router's CPU use over the window [% of one core]; None in the mesh."""
    heard_outside: dict[str, float]
    """Each agent's states as a peer outside the swarm heard them over the window: the
    slowest agent's rate and the median [Hz] (``heard_rates``)."""
    memory: dict[str, Memory]
    """Per process, its memory at the window's end."""
    traffic_s: float
    """How long the messages were counted, after the window [s]."""
    converged: bool
    converge_s: float | None
    """From the command until the circle formed [s]; None if it did not within the wait for it
    (``BenchOptions.converge``)."""


def _measure(
    obs: SwarmObserver,
    col: Collector,
    swarm: LocalSwarm,
    net: NetworkOptions,
    formation: Formation,
    opts: BenchOptions,
    outside: HeardStates,
    router: LocalRouter | None,
) -> _Window:
    """Command the circle to the swarm that hovers, and measure (the probe alongside, and
    ``outside`` counting the states it hears)."""
    n = swarm.agents
    pids = {c.name: c.pid for c in swarm.children}
    router_pid = router.child.pid if router is not None and router.child is not None else None
    probe = None
    try:
        with interrupts_deferred():  # the probe started is the probe the cleanup ends
            probe = start_probe(net, opts.measure)
        cpu0 = {name: cpu_seconds(pid) for name, pid in pids.items()}
        router0 = cpu_seconds(router_pid) if router_pid is not None else 0.0
        steal0 = cpu_steal()
        t_cmd = time.monotonic()
        outside.by_agent.clear()
        outside.counting = True
        obs.command(formation)
        converge_s = formed_after(obs, formation, n, t_cmd, t_cmd + opts.measure)
        # A fixed window on purpose: this is a measurement, not a test condition.
        time.sleep(max(0.0, t_cmd + opts.measure - time.monotonic()))
        t_end = time.monotonic()
        outside.counting = False
        heard = heard_rates(outside.by_agent, t_end - t_cmd, n)
        steal = steal_percent(steal0, cpu_steal())
        cpu = {name: 100.0 * (cpu_seconds(pid) - cpu0[name]) / (t_end - t_cmd) for name, pid in pids.items()}
        router_cpu = (
            100.0 * (cpu_seconds(router_pid) - router0) / (t_end - t_cmd) if router_pid is not None else None
        )
        memory = {name: memory_mb(pid) for name, pid in pids.items()}
        probe.wait(10.0)
    finally:
        if probe is not None and probe.poll() is None:  # the bench interrupted, or the probe late
            probe.kill()
            probe.wait()
    sub = obs.session.declare_subscriber(Keys(net.swarm).all, col.on_any)
    t_traffic = time.monotonic()
    if converge_s is None:  # watched for while the messages are counted
        converge_s = formed_after(obs, formation, n, t_cmd, t_traffic + opts.traffic)
    time.sleep(max(0.0, t_traffic + opts.traffic - time.monotonic()))
    sub.undeclare()
    traffic_s = time.monotonic() - t_traffic
    if converge_s is None:  # not within the window: waited for on, until ``opts.converge``
        converge_s = formed_after(obs, formation, n, t_cmd, t_cmd + opts.converge)
    converged = converge_s is not None
    return _Window(t_cmd, t_end, steal, cpu, router_cpu, heard, memory, traffic_s, converged, converge_s)


def realtime_run(
    n: int,
    base: NetworkOptions,
    opts: BenchOptions,
    delivery: str = DEFAULT_DELIVERY,
    rt_priority: int | None = None,
    beside: Beside | None = None,
) -> dict[str, Any]:
    """``delivery``: the world's ``--radio-delivery``; ``rt_priority``: the agents' ``--rt-priority``;
    ``beside``: one more process on the swarm's network for the whole run (the bench's
    recorder), whose figures the result holds under ``"beside"``. The topology is
    ``opts.topology``, or as ``operator up`` chooses it (operator/launcher.py
    ``default_topology``): from ROUTER_FROM agents every process a client of a router of
    the run's own. A peer outside the swarm (listening on 127.0.0.1, scouting on the
    loopback interface, nothing else configured) counts each agent's states it hears."""
    config = {
        "radio_delivery": delivery,
        "default_radio_delivery": DEFAULT_DELIVERY,
        "rt_priority": rt_priority,
        "agent_scheduling": opts.scheduling or default_scheduling("realtime", rt_priority),
        "default_agent_scheduling": default_scheduling("realtime", rt_priority),
    }
    is_tuned = tuned(config)
    tag = f"{n}{'t' if is_tuned else ''}{'b' if beside else ''}"
    net = dataclasses.replace(base, swarm=f"bench{os.getpid()}-rt{tag}")
    formation = circle(n)
    what = f"radio delivery {delivery}, real-time priority {rt_priority or 'none'}"
    progress(f"real time, N = {n}, {what}: starting a world and {n} agents")
    out = opts.runs_dir / f"realtime-{n}{'-tuned' if is_tuned else ''}{'-beside' if beside else ''}"
    topology = opts.topology or default_topology(n, net, local=False)
    probe = core_probe()
    outside = HeardStates()
    with contextlib.ExitStack() as stack:
        router = stack.enter_context(LocalRouter(out)) if topology == "router" else None
        # The mesh is a mesh, whatever router listens on this machine (common/session.py
        # ``resolved``); the outside peer is one as docs/protocol.md has it.
        net = router.client_options(net) if router is not None else as_peer(net)
        peer = stack.enter_context(open_session(as_peer(NetworkOptions(swarm=net.swarm))))
        heard = peer.declare_subscriber(Keys(net.swarm).agent_state_any, outside.on_state)
        stack.callback(heard.undeclare)
        obs, col = stack.enter_context(observed(net))
        extra = stack.enter_context((beside or nothing_beside)(net, out))
        swarm = _start(n, net, out, "realtime", delivery, rt_priority, opts.scheduling)
        try:
            startup = _bring_up(obs, swarm, n)
            progress(f"N = {n}: all hover after {startup:.1f} s; circle R = {formation.radius:.2f} m")
            window = _measure(obs, col, swarm, net, formation, opts, outside, router)
        finally:
            codes = _stop(swarm, obs)
    return {
        "agents": n,
        **config,
        "topology": topology,
        "cpu_steal_percent": window.steal,
        # Each core's speed just before the run (lab/procstat.py ``core_probe``).
        "core_probe_ms": probe,
        "lambda_m": SPACING,
        "radius_m": round(formation.radius, 3),
        "startup_to_hover_s": round(startup, 1),
        **_realtime_figures(col, window),
        "converged": window.converged,
        "converge_s": round(window.converge_s, 1) if window.converge_s is not None else None,
        # Timed when it formed (a bench before timed a circle formed within the window at its end).
        "converge_timed": True,
        "exit_codes_ok": all(c == 0 for c in codes.values()),
        **({"beside": extra} if beside else {}),
    }


def _realtime_figures(col: Collector, w: _Window) -> dict[str, Any]:
    """The ticks, the world's work, CPU and memory, latencies and traffic of a real-time run."""
    agents = col.windows("agent", w.t_cmd, w.t_end)
    agent_cpu = [v for k, v in w.cpu.items() if k != "world"]
    agent_rss = [v.rss for k, v in w.memory.items() if k != "world"]
    agent_pss = [v.pss for k, v in w.memory.items() if k != "world"]
    radio = radio_summary(agents)
    raw = raw_summary(col.raw)
    return {
        "agent_ticks": agent_tick_summary(agents),
        "cost_us": {
            "agent": cost_summary(agents),
            "world": cost_summary(col.windows("world", w.t_cmd, w.t_end)),
        },
        "world": col.world_figures(w.t_cmd, w.t_end)
        | {
            "cpu_percent": round(w.cpu["world"], 1),
            "rss_mb": round(w.memory["world"].rss, 1),
            "pss_mb": round(w.memory["world"].pss, 1),
        },
        "agent_cpu_percent": {"mean": round(statistics.fmean(agent_cpu), 1), "max": round(max(agent_cpu), 1)},
        "agent_rss_mb": {"mean": round(statistics.fmean(agent_rss), 1), "max": round(max(agent_rss), 1)},
        "agent_pss_mb": {"mean": round(statistics.fmean(agent_pss), 1), "max": round(max(agent_pss), 1)},
        "swarm_pss_mb": round(sum(v.pss for v in w.memory.values()), 1),
        "radio_latency": radio,
        "raw_zenoh_latency": raw,
        "radio_over_raw": {
            "p50": round(radio["p50_ms"] / raw["p50_ms"], 2) if raw["deliveries"] else None,
            "p99": round(radio["p99_ms"] / raw["p99_ms"], 2) if raw["deliveries"] else None,
        },
        "router_cpu_percent": round(w.router_cpu, 1) if w.router_cpu is not None else None,
        "states_heard_outside_hz": w.heard_outside,
        "traffic_per_s": traffic_summary(col, w.traffic_s, len(agent_cpu)),
    }


def lockstep_run(n: int, base: NetworkOptions, opts: BenchOptions) -> dict[str, Any]:
    net = dataclasses.replace(base, swarm=f"bench{os.getpid()}-ls{n}")
    formation = circle(n)
    progress(f"lockstep, N = {n}")
    probe = core_probe()
    with observed(net) as (obs, _col):
        swarm = _start(n, net, opts.runs_dir / f"lockstep-{n}", "lockstep", scheduling=opts.scheduling)
        try:
            _bring_up(obs, swarm, n)
            truth = obs.truth
            sim0 = truth.truth.t if truth is not None else 0.0
            pids = {c.name: c.pid for c in swarm.children}
            cpu0 = {name: cpu_seconds(pid) for name, pid in pids.items()}
            steal0 = cpu_steal()
            t0 = time.monotonic()
            obs.command(formation)
            formed = obs.wait_until(spaced(formation, n), opts.lockstep_duration)
            formed_sim = (obs.truth.truth.t - sim0) if formed and obs.truth is not None else None
            time.sleep(max(0.0, t0 + opts.lockstep_duration - time.monotonic()))
            wall = time.monotonic() - t0
            truth = obs.truth
            sim = (truth.truth.t if truth is not None else sim0) - sim0
            cpu = {name: cpu_seconds(pid) - cpu0[name] for name, pid in pids.items()}
            steal = steal_percent(steal0, cpu_steal())
        finally:
            codes = _stop(swarm, obs)
    ticks = max(1.0, sim * 100.0)
    agent_cpu = [v for k, v in cpu.items() if k != "world"]
    return {
        "agents": n,
        "wall_s": round(wall, 1),
        "simulated_s": round(sim, 1),
        "x_real_time": round(sim / wall, 2),
        "cpu_steal_percent": steal,
        # Each core's speed just before the run (lab/procstat.py ``core_probe``).
        "core_probe_ms": probe,
        "formed": formed,
        "formed_after_simulated_s": round(formed_sim, 1) if formed_sim is not None else None,
        "cpu_ms_per_tick": {
            "world": round(1e3 * cpu["world"] / ticks, 3),
            "agent_mean": round(1e3 * statistics.fmean(agent_cpu) / ticks, 3),
            "all": round(1e3 * sum(cpu.values()) / ticks, 3),
        },
        "wall_ms_per_tick": round(1e3 * wall / ticks, 3),
        "exit_codes_ok": all(c == 0 for c in codes.values()),
    }
