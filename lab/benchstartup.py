"""Start-up by zenoh topology, measured by ``operator bench``: how long N agent processes
and the world take from their start until an observer sees them all alive, and until
all hover, for each way the sessions can find each other.

Topologies (``TOPOLOGIES``): ``peer`` (the default: a full peer mesh, multicast
scouting on the loopback interface), ``peer-router`` (peers that find each other
through a router, multicast off: the router's gossip, then direct links), ``client``
(every process a client of one router, which routes every message: ``operator up``'s
topology from N = 32), ``world-router`` (the world's own session is the router, every
agent its client: one process fewer, one hop fewer, but the agents can only start once
the world listens).  The router is ``uav-router`` on loopback (operator/launcher.py
``LocalRouter``); the observer opens its session the same way as the swarm (with
``world-router``, once the world listens: its opening counts in the times).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import statistics
import time
from pathlib import Path
from typing import Any

from uavswarm.common.session import NetworkOptions, as_peer
from uavswarm.lab.benchruns import _start, _stop, hovering, observed, progress
from uavswarm.lab.procstat import cpu_seconds, cpu_steal, steal_percent
from uavswarm.operator.launcher import (
    Child,
    LocalRouter,
    LocalSwarm,
    free_port,
    listening,
    write_router_config,
)
from uavswarm.operator.observer import SwarmObserver

TOPOLOGIES = ("peer", "peer-router", "client", "world-router")
ALIVE_TIMEOUT = 120.0
"""Longest wait for every process to be seen alive [s]."""
HOVER_TIMEOUT = 60.0
"""Longest wait, after that, for every agent to hover [s]."""


def _network(topology: str, base: NetworkOptions, router: LocalRouter | None) -> NetworkOptions:
    if router is None:
        return as_peer(base)  # the mesh, whatever router listens on this machine
    if topology == "client":
        return router.client_options(base)
    return dataclasses.replace(base, mode="peer", connect=(router.endpoint,), no_multicast=True)


def _world_router(base: NetworkOptions, out: Path) -> tuple[NetworkOptions, NetworkOptions, int]:
    """``world-router``: the world's network options (a zenoh configuration of mode router on a
    free port of 127.0.0.1, scouting on the loopback interface, as ``uav-router``'s), the
    agents' and the observer's (its clients, scouting off), and the port."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    config = write_router_config(out / "world-router.json5", endpoint)
    world = dataclasses.replace(
        base, config=str(config), mode=None, connect=(), listen=(), no_multicast=False
    )
    clients = dataclasses.replace(base, mode="client", connect=(endpoint,), no_multicast=True)
    return world, clients, port


def _cpu_until_now(swarm: LocalSwarm) -> dict[str, float | None]:
    """CPU seconds the processes have used since their start: the median agent's and the
    world's (what 65 processes starting at once on two cores share)."""
    agents = [c for c in (_cpu(a) for a in swarm.agent_children) if c is not None]
    world = _cpu(swarm.child("world"))
    return {
        "agent_cpu_s": round(statistics.median(agents), 3) if agents else None,
        "world_cpu_s": None if world is None else round(world, 3),
    }


def _cpu(child: Child) -> float | None:
    try:
        return cpu_seconds(child.pid)
    except OSError:  # it has exited
        return None


def startup_run(n: int, topology: str, base: NetworkOptions, runs_dir: Path) -> dict[str, Any]:
    """The world and ``n`` agents started at once in ``topology``: seconds until an observer
    sees every one alive (their liveliness tokens), and until every agent hovers; and the
    CPU time the median agent and the world had used when all were alive."""
    if topology not in TOPOLOGIES:
        raise ValueError(f"topology must be one of {TOPOLOGIES}, got {topology!r}")
    progress(f"start-up of {n} agent processes and the world, {topology}")
    out = runs_dir / f"startup-{n}-{topology}"
    out.mkdir(parents=True, exist_ok=True)
    base = dataclasses.replace(base, swarm=f"bench{os.getpid()}-up{n}{topology}")
    steal0 = cpu_steal()
    if topology == "world-router":
        result = _world_router_run(n, base, out)
    else:
        with LocalRouter(out) if topology != "peer" else contextlib.nullcontext() as router:
            net = _network(topology, base, router)
            with observed(net) as (obs, _col):
                swarm = _start(n, net, out, "realtime")
                t0 = time.monotonic()
                swarm.__enter__()
                result = _watch(obs, swarm, n, t0)
    return {
        "agents": n,
        "topology": topology,
        **result,
        **({} if "error" in result else {"cpu_steal_percent": steal_percent(steal0, cpu_steal())}),
    }


def _world_router_run(n: int, base: NetworkOptions, out: Path) -> dict[str, Any]:
    """``world-router``: the world started, then, once it listens, the agents and the observer."""
    world_net, net, port = _world_router(base, out)
    swarm = _start(n, net, out, "realtime")
    swarm.world_net = world_net
    t0 = time.monotonic()
    try:
        world = swarm.start_world()
        if not listening(port, world.process):
            logs = swarm.tail_logs()
            swarm.stop()
            return {"error": f"the world did not listen on 127.0.0.1:{port}:\n{logs}"}
        for i in range(1, n + 1):
            swarm.start_agent(i)
    except BaseException:
        swarm.stop()
        raise
    with observed(net) as (obs, _col):
        return _watch(obs, swarm, n, t0)


def _watch(obs: SwarmObserver, swarm: LocalSwarm, n: int, t0: float) -> dict[str, Any]:
    """The started swarm watched until all are alive and all hover (from ``t0``), then stopped."""
    try:
        alive = obs.wait_until(
            lambda o: (o.world_alive and len(o.alive_agents) >= n) or bool(swarm.crashed()), ALIVE_TIMEOUT
        )
        t_alive = time.monotonic() - t0
        started = _cpu_until_now(swarm)
        if not alive or swarm.crashed():
            return {"error": f"{len(obs.alive_agents)} of {n} agents seen alive"}
        hover = obs.wait_until(hovering(n), HOVER_TIMEOUT)
        t_hover = time.monotonic() - t0
    finally:
        codes = _stop(swarm, obs)
    return {
        "all_alive_s": round(t_alive, 2),
        "all_hovering_s": round(t_hover, 2) if hover else None,
        **started,
        "exit_codes_ok": all(c == 0 for c in codes.values()),
    }
