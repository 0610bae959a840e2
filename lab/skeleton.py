"""The floor under this runtime's per-tick cost, measured by ``operator bench``: its
message pattern with no control maths. One relay puts a state-sized message to each
agent process every control period (as the world puts the measurements), and each
agent does WORK seconds of busy work and puts one state-sized reply (as an agent puts
its state); same zenoh configuration (common/session.py), one process per agent.

Roles, as ``python -m uavswarm.lab.skeleton ROLE``: ``relay --agents N [--lockstep]``,
``agent --id I`` and ``idle`` (a zenoh session doing nothing: the cost of being a zenoh
process). Each prints one JSON line of what it measured when it ends.
"""

from __future__ import annotations

import argparse
import json
import os
import threading
import time

import zenoh

from uavswarm.common.clock import PeriodicClock
from uavswarm.common.keys import Keys
from uavswarm.common.runtime import TickMeter
from uavswarm.common.session import NetworkOptions, add_network_arguments, open_session, options_from_args

PAYLOAD = 300
"""Bytes of each message: an agent state's size."""
WORK = 100e-6
"""An agent's busy work per message [s]."""
PERIOD = 0.01
"""The relay's period [s] (100 Hz)."""


def _cpu() -> float:
    return time.process_time()


def relay(
    keys: Keys, session: zenoh.Session, agents: int, duration: float, ready: float, lockstep: bool = False
) -> dict[str, object]:
    """Wait for ``agents`` agents, then a message to each every PERIOD for ``duration`` [s];
    ``lockstep``: the next messages as soon as every agent has replied (as the lockstep
    clock waits for every agent), and the ticks per second as x real time."""
    alive: set[str] = set()
    replies = dict.fromkeys(range(1, agents + 1), 0)
    lock = threading.Lock()
    answered = threading.Condition(lock)
    awaited = [0]
    """Lockstep: the replies the tick still waits for."""

    def on_alive(sample: zenoh.Sample) -> None:
        with lock:
            (alive.add if sample.kind == zenoh.SampleKind.PUT else alive.discard)(str(sample.key_expr))

    def on_reply(sample: zenoh.Sample) -> None:
        i = int(str(sample.key_expr).rsplit("/", 1)[1])
        with lock:
            replies[i] = replies.get(i, 0) + 1
            awaited[0] -= 1
            if awaited[0] == 0:
                answered.notify()

    handles = [
        session.liveliness().declare_subscriber(keys.skeleton_alive_any, on_alive, history=True),
        session.declare_subscriber(keys.skeleton_from_any, on_reply),
    ]
    pubs = [session.declare_publisher(keys.skeleton_to(i)) for i in range(1, agents + 1)]
    t0 = time.monotonic()
    while len(alive) < agents:
        if time.monotonic() - t0 > ready:
            return {"role": "relay", "agents": agents, "error": f"{len(alive)} of {agents} agents alive"}
        time.sleep(0.05)
    startup = time.monotonic() - t0
    payload = bytes(PAYLOAD)
    clock = PeriodicClock(PERIOD)
    meter = TickMeter(PERIOD)
    """Late ticks as the runtime counts them: > 1.5 periods after the previous one."""
    cpu0, wall0, ticks = _cpu(), time.monotonic(), 0
    with lock:
        for i in replies:
            replies[i] = 0
    while time.monotonic() - wall0 < duration:
        if lockstep:
            with lock:
                awaited[0] = agents
            for p in pubs:
                p.put(payload)
            with lock:
                if not answered.wait_for(lambda: awaited[0] <= 0, timeout=1.0):
                    return {"role": "relay", "agents": agents, "error": f"tick {ticks}: a reply missing"}
            ticks += 1
            continue
        meter.start(clock.wait())
        for p in pubs:
            p.put(payload)
        ticks += 1
    wall, cpu = time.monotonic() - wall0, _cpu() - cpu0
    stats = meter.window(time.monotonic())
    session.put(keys.skeleton_stop, b"stop")
    time.sleep(0.2)
    for h in handles:
        h.undeclare()
    with lock:
        counts = sorted(replies.values())
    rates = [n / wall for n in counts]
    if lockstep:
        return {
            "role": "relay",
            "agents": agents,
            "startup_s": round(startup, 2),
            "ticks": ticks,
            "x_real_time": round(ticks * PERIOD / wall, 2),
            "tick_ms": round(1000 * wall / ticks, 3),
            "cpu_percent": round(100 * cpu / wall, 1),
        }
    return {
        "role": "relay",
        "agents": agents,
        "startup_s": round(startup, 2),
        "ticks": ticks,
        "late_ticks": stats.late if stats is not None else 0,
        "cpu_percent": round(100 * cpu / wall, 1),
        "replies_min": counts[0],
        "reply_hz_min": round(rates[0], 1),
        "reply_hz_median": round(rates[len(rates) // 2], 1),
    }


def agent(keys: Keys, session: zenoh.Session, agent_id: int) -> dict[str, object]:
    """Answer each message with WORK of busy work and a reply, until the relay says stop."""
    stop = threading.Event()
    pub = session.declare_publisher(keys.skeleton_from(agent_id))
    payload = bytes(PAYLOAD)
    window: list[float] = []
    """CPU and wall clock at the first message."""

    def on_message(_sample: zenoh.Sample) -> None:
        if not window:
            window.extend((_cpu(), time.monotonic()))
        end = time.perf_counter() + WORK
        while time.perf_counter() < end:
            pass
        pub.put(payload)

    handles = [
        session.declare_subscriber(keys.skeleton_to(agent_id), on_message),
        session.declare_subscriber(keys.skeleton_stop, lambda _s: stop.set()),
        session.liveliness().declare_token(keys.skeleton_alive(agent_id)),
    ]
    stop.wait()
    cpu, wall = _cpu(), time.monotonic()
    for h in handles:
        h.undeclare()  # type: ignore[attr-defined]
    if not window:
        return {"role": "agent", "id": agent_id, "error": "no message"}
    return {
        "role": "agent",
        "id": agent_id,
        "cpu_percent": round(100 * (cpu - window[0]) / (wall - window[1]), 2),
    }


def idle(duration: float) -> dict[str, object]:
    """CPU of a process whose zenoh session is open and has nothing to do."""
    time.sleep(1.0)  # past the session's start-up
    cpu0, wall0 = _cpu(), time.monotonic()
    time.sleep(duration)
    return {"role": "idle", "cpu_percent": round(100 * (_cpu() - cpu0) / (time.monotonic() - wall0), 2)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="skeleton", description=__doc__.splitlines()[0])
    p.add_argument("role", choices=("relay", "agent", "idle"))
    p.add_argument("--agents", type=int, default=4, help="relay: agents to wait for")
    p.add_argument("--id", type=int, default=1, help="agent: its id")
    p.add_argument("--duration", type=float, default=15.0, help="relay, idle: how long to measure [s]")
    p.add_argument("--ready-timeout", type=float, default=90.0, help="relay: wait for the agents [s]")
    p.add_argument("--lockstep", action="store_true", help="relay: each tick as soon as every agent replied")
    add_network_arguments(p)
    args = p.parse_args(argv)
    net: NetworkOptions = options_from_args(args)
    keys = Keys(net.swarm)
    with open_session(net) as session:
        if args.role == "relay":
            out = relay(keys, session, args.agents, args.duration, args.ready_timeout, args.lockstep)
        elif args.role == "agent":
            out = agent(keys, session, args.id)
        else:
            out = idle(args.duration)
    print(json.dumps(out | {"pid": os.getpid()}), flush=True)
    return 0 if "error" not in out else 1


if __name__ == "__main__":
    raise SystemExit(main())
