"""``operator bench``'s runs of a swarm from its start to the circle, and the closest
approach on the way: the lockstep clock paced at real time (``--real-time-factor 1``),
or the real-time clock at the defaults, however slow the machine makes it
(lab/benchruns.py has the other runs of the swarm)."""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from uavswarm.common.session import NetworkOptions, as_peer
from uavswarm.core.types import VehicleStatus
from uavswarm.lab.benchruns import _stop, circle, hovering, observed, progress, spaced
from uavswarm.lab.procstat import cpu_steal, steal_percent
from uavswarm.operator.launcher import ROUTER_FROM, LocalRouter, LocalSwarm, scheduling_args
from uavswarm.operator.observer import SwarmObserver
from uavswarm.operator.timing import controls_summary

if TYPE_CHECKING:
    from uavswarm.lab.bench import BenchOptions


PACED_FACTOR = 1.0
"""The real-time factor of the paced runs: real time, or slower when the agents are."""


def paced_run(
    n: int,
    base: NetworkOptions,
    opts: BenchOptions,
    realtime: bool = False,
    world_args: Sequence[str] = (),
) -> dict[str, Any]:
    """N agent processes and a lockstep world paced at real time (``--real-time-factor 1``),
    or with ``realtime`` every process at its defaults (the real-time clock): from the
    start, when every process is alive, every vehicle airborne and every agent hovering
    [s, wall]; after the command, the circle (simulated and wall seconds), the pace
    (simulated over wall seconds) and the closest approach of two flying vehicles. As
    ``operator up`` runs them: from ROUTER_FROM agents every process a client of a
    router of the run's own (operator/launcher.py ``LocalRouter``). ``world_args``: more
    of the world's options. In real time the result has the world's ``controls``
    (``controls_summary``) after the command."""
    tag = "course" if realtime else "paced"
    out = opts.runs_dir / f"{tag}-{n}"
    with LocalRouter(out) if n >= ROUTER_FROM else contextlib.nullcontext() as router:
        net = dataclasses.replace(base, swarm=f"bench{os.getpid()}-{tag}{n}")
        result = _from_start_to_circle(
            n, as_peer(net) if router is None else router.client_options(net), out, opts, realtime, world_args
        )
    return {**result, "topology": "mesh" if router is None else "router"}


def _from_start_to_circle(
    n: int, net: NetworkOptions, out: Path, opts: BenchOptions, realtime: bool, world_args: Sequence[str]
) -> dict[str, Any]:
    formation = circle(n)
    if realtime:
        progress(f"real time at the defaults, N = {n}, from the start to the circle")
        world_clock: list[str] = []
        agent_clock: list[str] = []
        clock: dict[str, Any] = {"clock": "realtime"}
        wait = opts.course_duration
    else:
        progress(f"lockstep paced at {PACED_FACTOR:g}x real time, N = {n}")
        world_clock = ["--clock", "lockstep", f"--real-time-factor={PACED_FACTOR:g}"]
        agent_clock = ["--clock", "lockstep"]
        clock = {"real_time_factor": PACED_FACTOR}
        wait = opts.paced_duration
    closest = [math.inf]

    def flying(o: SwarmObserver) -> list[tuple[float, float, float]]:
        truth = o.truth
        vehicles = () if truth is None else truth.truth.vehicles
        return [v.pos for v in vehicles if v.status is VehicleStatus.FLYING]

    def watched(predicate: Callable[[SwarmObserver], bool]) -> Callable[[SwarmObserver], bool]:
        """``predicate``, the closest approach of the vehicles flying updated on every check."""

        def check(o: SwarmObserver) -> bool:
            ps = flying(o)
            for i, p in enumerate(ps):
                for q in ps[i + 1 :]:
                    closest[0] = min(closest[0], math.dist(p, q))
            return predicate(o)

        return check

    with observed(net) as (obs, col):
        swarm = LocalSwarm(
            agents=n,
            net=net,
            out_dir=out,
            world_args=[*world_clock, *world_args, "--log-level", "WARNING"],
            agent_args=[*agent_clock, "--log-level", "WARNING", *scheduling_args(opts.scheduling)],
        )
        steal0 = cpu_steal()
        t0 = time.monotonic()
        swarm.__enter__()
        try:
            since: dict[str, float | None] = {}
            for name, predicate in (
                ("all_alive_s", lambda o: o.world_alive and len(o.alive_agents) >= n),
                ("all_airborne_s", lambda o: len(flying(o)) == n),
                ("all_hovering_s", hovering(n)),
            ):
                ok = obs.wait_until(watched(predicate), 60.0)
                since[name] = round(time.monotonic() - t0, 1) if ok else None
                if not ok or swarm.crashed():
                    what = name.removesuffix("_s").replace("_", " ")
                    raise RuntimeError(f"{what} not reached within 60 s:\n{swarm.tail_logs()}")
            sim0 = obs.truth.truth.t if obs.truth is not None else 0.0
            w0 = time.monotonic()
            obs.command(formation)
            formed = obs.wait_until(watched(spaced(formation, n)), wait)
            wall = time.monotonic() - w0
            sim = (obs.truth.truth.t if obs.truth is not None else sim0) - sim0
            steal = steal_percent(steal0, cpu_steal())
            worlds = [d for t, d in col.diags if d.role == "world" and t > w0]
        finally:
            codes = _stop(swarm, obs)
    return {
        "agents": n,
        **clock,
        **since,
        "formed": formed,
        "formed_after_wall_s": round(wall, 1) if formed else None,
        "formed_after_simulated_s": round(sim, 1) if formed else None,
        "x_real_time": round(sim / wall, 3) if wall > 0 else None,
        "closest_approach_m": round(closest[0], 3) if math.isfinite(closest[0]) else None,
        "cpu_steal_percent": steal,
        "exit_codes_ok": all(c == 0 for c in codes.values()),
        **({"controls": controls_summary(worlds)} if realtime else {}),
    }
