"""The agent's kernels interpreted or compiled: what compiling them would buy an agent process.

    python -m uavswarm.lab.agentjit [--agents 16] [--duration 20] [--repeat 2]
    python -m uavswarm.lab.agentjit --write-site DIR

The agent runs the kernels of core/ as plain Python, or compiled by mypyc
(agent/native.py), and never imports numba. This measures another alternative: each
kernel the agent calls (sim/kernels.py ``KERNELS``) compiled with numba and called one
by one from the agent's step, as it would be in an agent process. It flies the
in-process closed loop (sim/closedloop.py, paper scenario 2) with each, in a process of
its own, and prints per mode: the CPU of importing numpy and numba, the agent's step in
CPU microseconds on the first flight (which pays for loading the kernels from numba's
cache) and on the second, the private memory (Private_Dirty of /proc/self/smaps_rollup)
that the import adds to an interpreter holding the agent's modules, and whether the
flights agree.

A compiled kernel takes its arguments through numba's dispatcher, which costs about
what the kernel's own arithmetic does; the phase rate's lists go as arrays.

The same in the real processes: ``--write-site DIR`` writes DIR/sitecustomize.py, which
compiles the kernels so (``compile_kernels``) in every agent process started with DIR
on PYTHONPATH, e.g. ``PYTHONPATH=DIR UAVSWARM_NO_NATIVE=1 operator bench --sizes 16,64 ...``
beside the same bench without it (numba compiles the kernels' Python, which an agent
running the mypyc build does not import).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from uavswarm.sim.closedloop import SimResult

AGENT_MODULES = (
    "uavswarm.core.control_kernels",
    "uavswarm.core.position_control",
    "uavswarm.core.repulsion",
    "uavswarm.core.laws",
    "uavswarm.core.formation",
    "uavswarm.core.lawapi",
    "uavswarm.agent.controller",
)
"""The modules whose names the agent's step calls its kernels by."""


def _private_mb() -> float:
    with open("/proc/self/smaps_rollup") as f:
        for line in f:
            if line.startswith("Private_Dirty:"):
                return int(line.split()[1]) / 1024
    return 0.0


SITE = """\
# Written by python -m uavswarm.lab.agentjit --write-site: in an agent process (uav-agent,
# python -m uavswarm.agent.start), the agent's kernels compiled with numba.
import sys

if "uavswarm.agent.start" in sys.orig_argv or any(a.endswith("uav-agent") for a in sys.orig_argv):
    from uavswarm.lab.agentjit import compile_kernels

    compile_kernels()
"""


def compile_kernels() -> None:
    """Rebind every kernel the agent calls to its numba-compiled form."""
    import numba
    import numpy as np

    import uavswarm.core.jit  # noqa: F401  (numba's cache directory: imported before numba)
    from uavswarm.core import lawkernels
    from uavswarm.sim.kernels import KERNELS

    compiled: dict[int, Callable[..., Any]] = {id(fn): numba.njit(cache=True)(fn) for fn in KERNELS}
    rate = compiled[id(lawkernels.phase_rate)]

    def phase_rate(*args: Any) -> float:
        # (kuramoto, count_self, gain, hops, own_id, own_phase, ids, phases, count,
        #  fixed_phase, has_fixed, fronts, backs): own_id a float, the lists arrays.
        a = list(args)
        a[4] = float(a[4])
        for i in (6, 7, 11, 12):
            a[i] = np.asarray(a[i], dtype=np.float64)
        return float(rate(*a))

    for name in AGENT_MODULES:
        module = importlib.import_module(name)
        for attr, value in list(vars(module).items()):
            if callable(value) and id(value) in compiled:
                setattr(module, attr, phase_rate if value is lawkernels.phase_rate else compiled[id(value)])


@contextlib.contextmanager
def step_replaced(
    wrap: Callable[[Callable[..., Any]], Callable[..., Any]],
) -> Iterator[None]:
    """``AgentController.step`` replaced by ``wrap(step)`` while the block runs (a timed step
    for the in-process closed loop), the class's own step back after it."""
    import uavswarm.agent.controller as controller

    step = controller.AgentController.step
    setattr(controller.AgentController, "step", wrap(step))  # noqa: B010 (the class's own step, wrapped)
    try:
        yield
    finally:
        setattr(controller.AgentController, "step", step)  # noqa: B010


def final_positions(result: SimResult) -> list[list[float]]:
    """The vehicles' positions at a closed-loop flight's last sample, as plain floats (JSON)."""
    return [list(map(float, p)) for p in result.positions[-1]]


def print_largest_difference(rows: list[dict[str, Any]]) -> None:
    """Print how far apart the ``final_positions`` of the flights ``rows`` are, at most [m]."""
    ref = rows[0]["final_positions"]
    worst = max(
        abs(x - y)
        for r in rows
        for p, q in zip(r["final_positions"], ref, strict=True)
        for x, y in zip(p, q, strict=True)
    )
    print(f"\nLargest difference of the final positions between the flights: {worst:.1e} m")


def _fly(mode: str, agents: int, duration: float) -> dict[str, Any]:
    """One mode's figures, in this process."""
    import uavswarm.agent.controller as controller

    before = _private_mb()
    cpu = time.process_time()
    if mode == "compiled":
        compile_kernels()
    imported = time.process_time() - cpu
    added_mb = _private_mb() - before

    from uavswarm.sim.closedloop import SimSpec, paper_scenario_2, simulate

    spec = SimSpec(agents=agents, timeline=paper_scenario_2(), duration=duration)
    spent = [0, 0]

    def timing(step: Callable[..., Any]) -> Callable[..., Any]:
        def timed(self: controller.AgentController, *args: Any) -> Any:
            t = time.thread_time_ns()
            out = step(self, *args)
            spent[0] += time.thread_time_ns() - t
            spent[1] += 1
            return out

        return timed

    with step_replaced(timing):
        simulate(spec)
        first_step = spent[0] / spent[1] / 1e3
        spent[:] = [0, 0]
        result = simulate(spec)
    step_us = spent[0] / spent[1] / 1e3
    return {
        "mode": mode,
        "import_cpu_s": round(imported, 3),
        "first_flight_step_us": round(first_step, 1),
        "step_us": round(step_us, 1),
        "import_private_mb": round(added_mb, 1),
        "final_positions": final_positions(result),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--agents", type=int, default=16)
    p.add_argument("--duration", type=float, default=20.0, help="simulated seconds per flight")
    p.add_argument("--repeat", type=int, default=2, help="processes per mode, alternating")
    p.add_argument("--write-site", metavar="DIR", help="write DIR/sitecustomize.py (above) and exit")
    p.add_argument("--mode", choices=("interpreted", "compiled"), help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.write_site:
        site = Path(a.write_site)
        site.mkdir(parents=True, exist_ok=True)
        (site / "sitecustomize.py").write_text(SITE)
        print(f"wrote {site / 'sitecustomize.py'}: agents with {site} on PYTHONPATH compile their kernels")
        return 0
    if a.mode:
        print(json.dumps(_fly(a.mode, a.agents, a.duration)))
        return 0
    rows = []
    for _ in range(a.repeat):
        for mode in ("interpreted", "compiled"):
            flags = ["--mode", mode, "--agents", str(a.agents), "--duration", str(a.duration)]
            out = subprocess.run(
                [sys.executable, "-m", "uavswarm.lab.agentjit", *flags],
                check=True,
                capture_output=True,
                text=True,
            )
            rows.append(json.loads(out.stdout.splitlines()[-1]))
    print(f"N = {a.agents}, paper scenario 2, {a.duration:g} s simulated per flight\n")
    print(
        "| agent's kernels | import (CPU s) | step, first flight (us) | step (us) "
        "| private memory of the import (MB) |"
    )
    print("|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['mode']} | {r['import_cpu_s']} | {r['first_flight_step_us']} | {r['step_us']} "
            f"| {r['import_private_mb']} |"
        )
    print_largest_difference(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
