"""The agent's control step on warm caches and on cold ones: what an agent process pays.

    python -m uavswarm.lab.coldstep [--agents 32] [--duration 15] [--flush-mb 1,4,32] [--repeat 2]

In the swarm an agent steps once per 10 ms tick, and between two of its ticks the
other processes on the two cores (N - 1 agents, the world, the router, zenoh's
threads) go through far more memory than the caches hold: each tick finds the
step's code and data gone from them. This measures that in one process, with no
zenoh and no other process: it flies the in-process closed loop (sim/closedloop.py,
the circle of radius ``--radius`` from the paper's start) and times agent 1's
``AgentController.step`` on its thread's CPU clock from the ``--warm-up``-th simulated
second on. Every other step is cold: before it the process goes through
``--flush-mb`` MB of memory (``evict``); the steps between are warm, after only the
other agents' steps and the world's. Warm and cold so alternate within the
process, whose core may change its speed meanwhile. Each size runs in a process of
its own, with the agent's compiled build (agent/native.py, as agent processes select
it) and interpreted, alternating, each core's speed probed before it (lab/procstat.py
``core_probe``). The flights are the same whatever is done between the steps.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

from uavswarm.lab.agentjit import final_positions, print_largest_difference, step_replaced
from uavswarm.lab.procstat import core_probe

MODES = ("compiled", "interpreted")
"""The agent's step as its processes run it (the mypyc build), and as plain Python."""


def evictor(mb: float) -> bytearray:
    """``mb`` MB of memory, every page written (a page never written reads as the kernel's one
    zero page and evicts nothing)."""
    return bytearray(b"\x01") * int(mb * 1024 * 1024)


def evict(buf: bytearray) -> None:
    """Copy the first half of ``buf`` over the second, as another process reads and writes its
    memory: as much of the caches (and of the page table's cache) as its size goes out for it."""
    half = len(buf) // 2
    buf[half:] = buf[:half]


def _stats(us: list[float]) -> tuple[float, float]:
    """The median and the 90th percentile of ``us``."""
    s = sorted(us)
    return round(s[len(s) // 2], 1), round(s[int(len(s) * 0.9)], 1)


def fly(agents: int, duration: float, radius: float, flush_mb: float, warm_up: float) -> dict[str, Any]:
    """One flight in this process: agent 1's steps from ``warm_up`` [s, simulated] on, timed
    [us of the thread's CPU], every other one after ``evict`` of ``flush_mb`` MB."""
    import uavswarm.agent.controller as controller
    from uavswarm.core.formation import Formation, Shape
    from uavswarm.core.types import FormationCommand
    from uavswarm.sim.closedloop import SimSpec, simulate

    buf = evictor(flush_mb)
    spent: tuple[list[float], list[float]] = ([], [])
    """The warm steps' CPU, and the cold ones'."""

    def timing(step: Callable[..., Any]) -> Callable[..., Any]:
        def timed(self: controller.AgentController, now: float, *args: Any) -> Any:
            if self.config.id != 1 or now < warm_up:
                return step(self, now, *args)
            cold = len(spent[0]) > len(spent[1])
            if cold:
                evict(buf)
            t = time.thread_time_ns()
            out = step(self, now, *args)
            spent[cold].append((time.thread_time_ns() - t) / 1e3)
            return out

        return timed

    circle = Formation(shape=Shape.CIRCLE, radius=radius, altitude=0.8)
    spec = SimSpec(
        agents=agents, timeline=((0.0, FormationCommand(epoch=1, formation=circle)),), duration=duration
    )
    with step_replaced(timing):
        result = simulate(spec)
    warm, cold = spent
    return {
        "warm_steps": len(warm),
        "cold_steps": len(cold),
        "warm_us": _stats(warm) if warm else None,
        "cold_us": _stats(cold) if cold else None,
        "final_positions": final_positions(result),
    }


def _one(mode: str, a: argparse.Namespace, flush_mb: float) -> dict[str, Any]:
    """One size in a process of its own: the step compiled or interpreted is chosen at import."""
    env = dict(os.environ)
    env.pop("UAVSWARM_NO_NATIVE", None)
    if mode == "interpreted":
        env["UAVSWARM_NO_NATIVE"] = "1"
    flags = [
        f"--agents={a.agents}",
        f"--duration={a.duration}",
        f"--radius={a.radius}",
        f"--warm-up={a.warm_up}",
    ]
    out = subprocess.run(
        [sys.executable, "-m", "uavswarm.lab.coldstep", *flags, f"--flush-mb={flush_mb}", "--one"],
        env=env,
        check=True,
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
    )
    row: dict[str, Any] = json.loads(out.stdout.splitlines()[-1])
    return row


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--agents", type=int, default=32)
    p.add_argument("--duration", type=float, default=15.0, help="simulated seconds per flight")
    p.add_argument("--radius", type=float, default=5.1, help="the circle's radius [m]")
    p.add_argument("--warm-up", type=float, default=5.0, help="simulated seconds before the timing starts")
    p.add_argument("--flush-mb", default="1,4,32", help="MB gone through before each cold step, comma list")
    p.add_argument("--repeat", type=int, default=2, help="processes per size and step, alternating")
    p.add_argument("--one", action="store_true", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    sizes = [float(s) for s in a.flush_mb.split(",") if s.strip()]
    if a.one:
        from uavswarm.agent import native

        chosen = native.select()
        row = fly(a.agents, a.duration, a.radius, sizes[0], a.warm_up)
        print(json.dumps({"step": native.running(), "chosen": chosen, **row}))
        return 0
    rows = []
    for _ in range(a.repeat):
        for mode in MODES:
            for mb in sizes:
                probe = core_probe()
                rows.append({"flush_mb": mb, "core_probe_ms": probe, **_one(mode, a, mb)})
    timed = f"agent 1's steps after {a.warm_up:g} s of {a.duration:g} s"
    print(f"N = {a.agents}, the circle of {a.radius:g} m, {timed}, every other one cold\n")
    print("| step | MB gone through | warm steps | warm: median / p90 (us of CPU) | cold | probes (ms) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        probes = " / ".join(f"{x:.0f}" for x in r["core_probe_ms"])
        warm, cold = (" / ".join(map(str, r[k])) if r[k] else "-" for k in ("warm_us", "cold_us"))
        print(f"| {r['step']} | {r['flush_mb']:g} | {r['warm_steps']} | {warm} | {cold} | {probes} |")
    print_largest_difference(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
