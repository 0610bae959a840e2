"""The in-process simulator's runs of ``operator bench``: ``operator sim`` in a process of
its own, on the compiled engine, timed by itself."""

from __future__ import annotations

import json
import subprocess
import sys
from typing import Any

from uavswarm.lab.benchruns import circle, progress
from uavswarm.lab.procstat import core_probe, cpu_steal, steal_percent

SIM_DURATION = {4: 20.0, 64: 10.0}
"""Simulated seconds per in-process run (larger N: 5 s, the simulator being slower there)."""

STACKED_DURATION = {4: 20.0, 16: 5.0}
"""Simulated seconds per flight of a stacked batch (others: 5 s)."""


SIM_REPEATS = 5
"""Runs of each simulator cell, each in a process of its own.  A run lasts 0.01-0.5 s of
wall, and on a shared VM two runs in a row can differ in speed by half (50 stacked
flights of N = 4: 4,068x and 5,990x); the page gives the median run and the range of all."""


def sim_run(
    n: int,
    runs: int = 1,
    engine: str = "compiled",
    duration: float | None = None,
    repeats: int = SIM_REPEATS,
) -> dict[str, Any]:
    """``repeats`` runs of ``operator sim`` of ``runs`` stacked flights of N = n on a circle of
    lambda = 1 m, on ``engine`` (``--engine``: compiled, or interpreted), ``duration``
    simulated seconds per flight (None: the bench's): the run of the median speed, with
    every run's speed in ``x_real_time_runs`` (in the order run), the probe of each core's
    speed taken just before each in ``core_probe_ms_runs``, and the steal over all."""
    if duration is None:
        duration = STACKED_DURATION.get(n, 5.0) if runs > 1 else SIM_DURATION.get(n, 5.0 if n > 64 else 10.0)
    progress(
        f"in-process simulator ({engine}), N = {n}, {runs} flight(s), {duration:g} s simulated,"
        f" {repeats} times"
    )
    steal0 = cpu_steal()
    outs, probes = [], []
    for _ in range(repeats):
        probes.append(core_probe())
        outs.append(_sim_once(n, runs, engine, duration))
    median = sorted(outs, key=lambda o: float(o["x_real_time"]))[len(outs) // 2]
    return {
        "agents": n,
        "runs": runs,
        "engine": engine,
        "cpu_steal_percent": steal_percent(steal0, cpu_steal()),
        "simulated_s": duration,
        "wall_s": median["wall_s"],
        # Simulated seconds of all the flights per wall second.
        "x_real_time": median["x_real_time"],
        "x_real_time_runs": [o["x_real_time"] for o in outs],
        # Each core's speed just before each run (lab/procstat.py ``core_probe``).
        "core_probe_ms_runs": probes,
        # The compiled engine's first call in the process (loaded from the cache), not in wall_s.
        "jit_s": median.get("jit_s"),
    }


def _sim_once(n: int, runs: int, engine: str, duration: float) -> dict[str, Any]:
    """One ``operator sim --json`` in a process of its own, as ``sim_run`` describes it."""
    f = circle(n)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "uavswarm.operator.cli",
            "sim",
            "--agents",
            str(n),
            "--shape",
            "circle",
            "--radius",
            f"{f.radius:.6f}",
            "--duration",
            str(duration),
            "--runs",
            str(runs),
            "--engine",
            engine,
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        stdin=subprocess.DEVNULL,
        check=True,
    )
    out: dict[str, Any] = json.loads(proc.stdout)
    return out
