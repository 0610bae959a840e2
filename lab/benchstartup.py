"""Start-up by zenoh topology, measured by ``operator bench``: how long N agent processes
and the world take from their start until an observer sees them all alive, and until
all hover, for each way the sessions can find each other.

Topologies (``TOPOLOGIES``): ``peer`` (the default: a full peer mesh, multicast
scouting on the loopback interface), ``peer-router`` (peers that find each other
through a router, multicast off: the router's gossip, then direct links), ``client``
(every process a client of one router, which routes every message).  The router is
``uav-router`` on loopback; the observer opens its session the same way as the swarm.
"""

from __future__ import annotations

import dataclasses
import os
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from uavswarm.common.session import NetworkOptions
from uavswarm.lab.benchruns import _hovering, _observed, _start, _stop, progress
from uavswarm.lab.procstat import cpu_steal, steal_percent

TOPOLOGIES = ("peer", "peer-router", "client")
ALIVE_TIMEOUT = 120.0
"""Longest wait for every process to be seen alive [s]."""
HOVER_TIMEOUT = 60.0
"""Longest wait, after that, for every agent to hover [s]."""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_listening(port: int, timeout: float) -> None:
    """Until something accepts connections on 127.0.0.1:``port``; RuntimeError after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return
        except OSError:
            if time.monotonic() > deadline:
                raise RuntimeError(f"the router did not listen on port {port} within {timeout:g} s") from None
            time.sleep(0.05)


def _network(topology: str, base: NetworkOptions, endpoint: str) -> NetworkOptions:
    if topology == "peer":
        return base
    mode = "client" if topology == "client" else "peer"
    return dataclasses.replace(base, mode=mode, connect=(endpoint,), no_multicast=True)


def startup_run(n: int, topology: str, base: NetworkOptions, runs_dir: Path) -> dict[str, Any]:
    """The world and ``n`` agents started at once in ``topology``: seconds until an observer
    sees every one alive (their liveliness tokens), and until every agent hovers."""
    if topology not in TOPOLOGIES:
        raise ValueError(f"topology must be one of {TOPOLOGIES}, got {topology!r}")
    port = _free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    net = _network(topology, dataclasses.replace(base, swarm=f"bench{os.getpid()}-up{n}{topology}"), endpoint)
    progress(f"start-up of {n} agent processes and the world, {topology}")
    out = runs_dir / f"startup-{n}-{topology}"
    out.mkdir(parents=True, exist_ok=True)
    router = None
    if topology != "peer":
        with (out / "router.log").open("wb") as log:
            router = subprocess.Popen(
                [sys.executable, "-m", "uavswarm.common.router", "-l", endpoint, "--log-level", "WARNING"],
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
            )
    steal0 = cpu_steal()
    try:
        if router is not None:
            _wait_listening(port, 30.0)
        with _observed(net) as (obs, _col):
            swarm = _start(n, net, out, "realtime")
            t0 = time.monotonic()
            swarm.__enter__()
            try:
                alive = obs.wait_until(
                    lambda o: (o.world_alive and len(o.alive_agents) >= n) or bool(swarm.crashed()),
                    ALIVE_TIMEOUT,
                )
                t_alive = time.monotonic() - t0
                if not alive or swarm.crashed():
                    seen = len(obs.alive_agents)
                    return {"agents": n, "topology": topology, "error": f"{seen} of {n} agents seen alive"}
                hover = obs.wait_until(_hovering(n), HOVER_TIMEOUT)
                t_hover = time.monotonic() - t0
            finally:
                codes = _stop(swarm, obs)
    finally:
        if router is not None:
            router.terminate()
            try:
                router.wait(10.0)
            except subprocess.TimeoutExpired:
                router.kill()
                router.wait()
    return {
        "agents": n,
        "topology": topology,
        "all_alive_s": round(t_alive, 2),
        "all_hovering_s": round(t_hover, 2) if hover else None,
        "cpu_steal_percent": steal_percent(steal0, cpu_steal()),
        "exit_codes_ok": all(c == 0 for c in codes.values()),
    }
