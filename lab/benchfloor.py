"""The floor of ``operator bench``: the skeleton of this runtime's messages at each N
(lab/skeleton.py: a relay and N agent processes, no control maths) and the idle cost
of one zenoh process, measured in the same run as the runtime, so that the runtime's
figures can be read as a ratio to what this machine allows."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from uavswarm.common.runtime import interrupts_deferred
from uavswarm.common.session import NetworkOptions, as_argv, as_peer
from uavswarm.lab.benchruns import progress
from uavswarm.lab.procstat import cpu_seconds
from uavswarm.operator.launcher import LocalRouter

START_TIMEOUT = 90.0
"""Longest wait for the skeleton's agents to be alive [s]."""


def _skeleton(role: str, net: NetworkOptions, *flags: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "uavswarm.lab.skeleton", role, *flags, *as_argv(net)],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )


@contextmanager
def _ended() -> Iterator[list[subprocess.Popen[str]]]:
    """A list for the processes a run starts (``_start``): those still running when the block
    ends, however it ends (the bench interrupted among them), are killed."""
    procs: list[subprocess.Popen[str]] = []
    try:
        yield procs
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()


def _start(
    procs: list[subprocess.Popen[str]], role: str, net: NetworkOptions, *flags: str
) -> subprocess.Popen[str]:
    """A skeleton process started and put in ``procs`` at once: a signal that interrupts the
    bench waits until it is there for the cleanup (``interrupts_deferred``)."""
    with interrupts_deferred():
        proc = _skeleton(role, net, *flags)
        procs.append(proc)
    return proc


def _result(proc: subprocess.Popen[str], timeout: float) -> dict[str, Any]:
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        return {"error": "did not finish"}
    lines = [line for line in out.splitlines() if line.startswith("{")]
    return json.loads(lines[-1]) if lines else {"error": f"no result (exit {proc.returncode})"}


SAMPLE_PERIOD = 0.25
"""How often ``_cpu_samples`` reads a process's CPU time [s]."""


@contextmanager
def _cpu_samples(pid: int | None) -> Iterator[list[tuple[float, float]]]:
    """(wall, CPU seconds) of process ``pid``, read every ``SAMPLE_PERIOD`` on a thread of
    its own while the block runs; none for None."""
    samples: list[tuple[float, float]] = []
    done = threading.Event()

    def sample() -> None:
        while pid is not None and not done.wait(SAMPLE_PERIOD):
            try:
                samples.append((time.monotonic(), cpu_seconds(pid)))
            except OSError:  # it exited: what was read stands
                return

    thread = threading.Thread(target=sample, daemon=True)
    thread.start()
    try:
        yield samples
    finally:
        done.set()
        thread.join()


def _cpu_percent(samples: list[tuple[float, float]], seconds: float) -> float | None:
    """% of a core over the last ``seconds`` of ``samples`` (the relay's measurement, which
    ends as the relay does); None without two samples in them."""
    if not samples:
        return None
    last = [s for s in samples if s[0] >= samples[-1][0] - seconds]
    (w0, c0), (w1, c1) = last[0], last[-1]
    return round(100 * (c1 - c0) / (w1 - w0), 1) if w1 > w0 else None


def idle_run(base: NetworkOptions, seconds: float = 10.0) -> dict[str, Any]:
    """CPU of one process with a zenoh session open and nothing to do [% of a core]."""
    net = dataclasses.replace(base, swarm=f"bench{os.getpid()}-idle")
    progress(f"floor: one idle zenoh process for {seconds:g} s")
    with _ended() as procs:
        return _result(_start(procs, "idle", net, "--duration", str(seconds)), seconds + 30.0)


def skeleton_run(
    n: int, base: NetworkOptions, measure: float, lockstep: bool = False, router_dir: Path | None = None
) -> dict[str, Any]:
    """The skeleton at N = ``n`` for ``measure`` [s]: the relay's late ticks and CPU, the
    agents' CPU and the slowest agent's reply rate; ``lockstep``: the relay waits for every
    reply before the next tick, and its ticks per second are the x real time of the floor.
    ``router_dir``: every process a client of a router of its own (its configuration and
    log there), as the runtime's at this N, and the router's CPU over the relay's run;
    None: the peer mesh."""
    net = dataclasses.replace(base, swarm=f"bench{os.getpid()}-skeleton{n}{'-lockstep' if lockstep else ''}")
    clock = " in lockstep" if lockstep else ""
    where = "clients of a router" if router_dir is not None else "a peer mesh"
    progress(f"floor: skeleton of {n} agent processes and a relay{clock}, {where}, for {measure:g} s")
    with contextlib.ExitStack() as stack:
        router = stack.enter_context(LocalRouter(router_dir)) if router_dir is not None else None
        net = router.client_options(net) if router is not None else as_peer(net)
        out = _skeleton_processes(n, net, measure, lockstep, router)
    return out | {"topology": "router" if router is not None else "mesh"}


def _skeleton_processes(
    n: int, net: NetworkOptions, measure: float, lockstep: bool, router: LocalRouter | None
) -> dict[str, Any]:
    """``skeleton_run``'s processes, on ``net``."""
    router_pid = router.child.pid if router is not None and router.child is not None else None
    with _ended() as procs, _cpu_samples(router_pid) as router_samples:
        agents = [_start(procs, "agent", net, "--id", str(i)) for i in range(1, n + 1)]
        relay = _result(
            _start(
                procs,
                "relay",
                net,
                "--agents",
                str(n),
                "--duration",
                str(measure),
                "--ready-timeout",
                str(START_TIMEOUT),
                *(["--lockstep"] if lockstep else []),
            ),
            START_TIMEOUT + measure + 30.0,
        )
        router_cpu = _cpu_percent(router_samples, measure)
        done = [_result(a, 15.0) for a in agents]
    cpu = [d["cpu_percent"] for d in done if "cpu_percent" in d]
    out: dict[str, Any] = {"agents": n, "relay": relay}
    if router_cpu is not None:
        out["router_cpu_percent"] = router_cpu
    if "error" in relay or not cpu:
        return out | {"error": relay.get("error", "no agent measured")}
    if lockstep:
        return out | {
            "x_real_time": relay["x_real_time"],
            "agent_cpu_percent": {"mean": round(statistics.fmean(cpu), 2), "max": round(max(cpu), 2)},
        }
    return out | {
        "late_fraction": round(relay["late_ticks"] / max(1, relay["ticks"]), 5),
        "agent_cpu_percent": {"mean": round(statistics.fmean(cpu), 2), "max": round(max(cpu), 2)},
        "agents_measured": len(cpu),
    }
