"""``operator bench``: how many agents in real time, how fast the radio, how fast the simulators.

One run measures, on this machine:

1. real-time scale: for each N, a world and N agent processes at 100 Hz flying from
   the paper's bunched start to a circle of lambda = 1 m: the agents' tick period (median, p99) and late
   ticks (> 1.5 periods) from their diagnostics, the world's work per measurement
   period and real-time factor, CPU and RSS of every process from /proc, and whether
   the circle formed (every adjacent distance within 5 % of lambda);
2. radio latency: agent publish -> neighbour receive through the world (the agents'
   own measurement, from the ``sent`` stamp of the states they hear) against raw
   zenoh publish -> receive of the same payload at the same rate, in the same run;
3. message cost: messages and bytes per second on the swarm's keys, by kind;
4. the in-process simulator (``operator sim``: one flight and stacked batches) and the
   lockstep clock, as x real time.
5. the swarm started by hand as the README has it, no network flag (lab/benchhand.py).

It writes docs/performance.json and docs/performance.md. Linux only (/proc).
This module chooses the runs and writes the document; lab/benchruns.py makes each
run, lab/benchcollect.py reduces what it heard, lab/benchdoc.py renders the page, and
lab/benchcli.py is the command's parser.
"""

from __future__ import annotations

import functools
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from uavswarm.agent import native
from uavswarm.common.runtime import RealtimeError, RealtimePriority
from uavswarm.common.session import NetworkOptions
from uavswarm.lab.benchdoc import held, largest_held, render, tuned
from uavswarm.lab.benchfloor import idle_run, skeleton_run
from uavswarm.lab.benchhand import hand_run
from uavswarm.lab.benchpaced import paced_run
from uavswarm.lab.benchrecord import recording
from uavswarm.lab.benchruns import lockstep_run, progress, realtime_run
from uavswarm.lab.benchsim import sim_run
from uavswarm.lab.benchstartup import TOPOLOGIES, startup_run
from uavswarm.lab.procstat import cpu_steal, machine, steal_percent
from uavswarm.operator.launcher import default_topology

SIZES = (4, 16, 32, 64)
SIM_SIZES = (4, 64, 256, 1024)
QUICK_SIZES = (4,)
QUICK_SIM_SIZES = (4, 64)
SCALE_SIZES = (16, 32, 64)
LOCKSTEP_SCALE = (16, 32, 64)
"""N of the lockstep runs at scale, after the lockstep run of ``lockstep_agents``."""
STARTUP_SIZES = (64,)
PACED_SIZES = (32, 64)
"""N of the lockstep runs paced at real time (``--real-time-factor 1``)."""
COURSE_SIZES = (64,)
"""N of the real-time runs at the defaults from the start to the circle."""
HAND_SIZES = (32,)
"""N of the swarms started by hand as the README has it (lab/benchhand.py)."""
SCALE_RT_PRIORITY = 20
"""The agents' SCHED_FIFO priority in the runs tuned for scale (the world's: one below)."""
SIM_STACKED = ((4, 50), (16, 50))
"""(N, flights) of the stacked in-process batches: how the law study runs its cells
(``--runs`` seeds in one array), at the study's smallest and largest N (its cells have 50 seeds)."""
RECORDER_AGENTS = 16
"""N of the run recorded live (``operator record --mcap``) beside the swarm."""
DOCUMENT = "performance"
"""The name of what the bench writes, as .md and .json (docs/performance.md)."""
BASELINE = "performance-baseline"
"""The recorded baseline beside DOCUMENT: the simulator's deleted numpy engine, measured
beside the compiled one (written by hand from one run of the bench; the bench keeps it)."""


@dataclass(frozen=True, slots=True)
class BenchOptions:
    sizes: tuple[int, ...] = SIZES
    scale_sizes: tuple[int, ...] = SCALE_SIZES
    """N of real-time runs tuned for scale (the world's ``--radio-delivery period``, and
    ``--rt-priority`` where the system allows it), in order, until one does not hold
    (late ticks > 1 % or no circle)."""
    sim_sizes: tuple[int, ...] = SIM_SIZES
    sim_stacked: tuple[tuple[int, int], ...] = SIM_STACKED
    """(N, flights) of the stacked simulator batches."""
    lockstep_agents: int = 4
    """N of the lockstep run; 0 skips it."""
    lockstep_scale: tuple[int, ...] = LOCKSTEP_SCALE
    """Further N of lockstep runs, their x real time at scale."""
    startup_sizes: tuple[int, ...] = STARTUP_SIZES
    """N of the start-up runs, one per zenoh topology (lab/benchstartup.py)."""
    paced_sizes: tuple[int, ...] = PACED_SIZES
    """N of the lockstep runs paced at real time (lab/benchpaced.py ``paced_run``)."""
    course_sizes: tuple[int, ...] = COURSE_SIZES
    """N of the real-time runs at the defaults from the start to the circle (``paced_run``)."""
    hand_sizes: tuple[int, ...] = HAND_SIZES
    """N of the swarms started by hand, no network flag, on this machine's router port
    (lab/benchhand.py ``hand_run``)."""
    floor: bool = True
    """Also the skeleton of the runtime's messages at each N of ``sizes``, and one idle
    zenoh process (lab/benchfloor.py)."""
    recorder_agents: int = RECORDER_AGENTS
    """N of the real-time run at the defaults with ``operator record --mcap`` beside it,
    compared with the run of the same N without; 0 skips it."""
    scheduling: str | None = None
    """The agents' ``--scheduling`` in the real-time, lockstep and paced runs; None: their
    default by the clock (common/runtime.py ``default_scheduling``)."""
    topology: str | None = None
    """The real-time runs' zenoh topology, ``mesh`` or ``router``; None: as ``operator up``
    chooses it (operator/launcher.py ``default_topology``)."""
    measure: float = 15.0
    """Window of tick, latency and CPU statistics after the formation command [s]."""
    traffic: float = 2.0
    """Window of the message count, after the statistics window [s]."""
    converge: float = 60.0
    """Longest wait for the circle to form after the command [s]."""
    lockstep_duration: float = 20.0
    """Wall time of the lockstep run after its command [s]."""
    paced_duration: float = 120.0
    """Longest wait of a paced run for the circle after the command [s, wall]."""
    course_duration: float = 600.0
    """Longest wait of a real-time course for the circle after the command [s, wall]: a
    swarm that slows the world to a quarter of real time takes minutes."""
    out_dir: Path = Path("docs")
    runs_dir: Path = Path("runs/bench")

    def __post_init__(self) -> None:
        sizes = (*self.sizes, *self.scale_sizes, *(c[0] for c in self.sim_stacked))
        if any(not 2 <= n <= 256 for n in sizes):
            raise ValueError("benchmark sizes must be in [2, 256]")
        if any(not 2 <= n <= 1024 for n in self.sim_sizes):
            raise ValueError("simulator sizes must be in [2, 1024]")
        if any(not 1 <= c[1] <= 10_000 for c in self.sim_stacked):
            raise ValueError("stacked simulator batches must have 1 to 10000 flights")
        if self.recorder_agents and not 2 <= self.recorder_agents <= 256:
            raise ValueError(f"--recorder-agents must be 0 or in [2, 256], got {self.recorder_agents}")
        runs = (
            *self.lockstep_scale,
            *self.startup_sizes,
            *self.paced_sizes,
            *self.course_sizes,
            *self.hand_sizes,
        )
        if any(not 2 <= n <= 256 for n in runs):
            raise ValueError(
                "--lockstep-scale, --startup-sizes, --paced-sizes, --course-sizes and --hand-sizes "
                "must be in [2, 256]"
            )
        if self.lockstep_agents and not 2 <= self.lockstep_agents <= 256:
            raise ValueError(f"--lockstep-agents must be 0 or in [2, 256], got {self.lockstep_agents}")
        if not (self.measure > 0.0 and self.traffic > 0.0 and self.converge >= self.measure):
            raise ValueError(
                "--measure and the traffic window must be positive, "
                "the wait for the circle no shorter than --measure"
            )


def _floor_router(n: int, base: NetworkOptions, opts: BenchOptions) -> Path | None:
    """Where the skeleton of ``n`` agents keeps its router, when the runtime's run of ``n``
    has one (lab/benchruns.py ``realtime_run``); None: the peer mesh, as the runtime's."""
    router = (opts.topology or default_topology(n, base, local=False)) == "router"
    return opts.runs_dir / f"floor-{n}" if router else None


def run(opts: BenchOptions, base: NetworkOptions) -> dict[str, Any]:
    """Every run ``opts`` asks for, in turn, then the document; what it holds."""
    t0 = time.monotonic()
    steal0 = cpu_steal()
    doc: dict[str, Any] = {
        "machine": machine(),
        "options": _options(opts),
        "realtime": _default_runs(opts, base),
        "simulator": [],
        "lockstep": None,
        "lockstep_scale": [],
        "startup": [],
        "paced": [],
        "course": [],
        "by_hand": [],
        "recording": None,
        "floor": None,
    }
    if opts.floor:
        doc["floor"] = {
            "idle": idle_run(base),
            "skeleton": [
                skeleton_run(n, base, opts.measure, router_dir=_floor_router(n, base, opts))
                for n in opts.sizes
            ],
        }
    if opts.recorder_agents:
        doc["recording"] = _recording_run(opts, base)
    rt_priority = _scale_rt_priority()
    doc["scale_rt_priority"] = rt_priority
    doc["realtime"] += _scale_runs(opts, base, rt_priority)
    if opts.lockstep_agents:
        try:
            doc["lockstep"] = lockstep_run(opts.lockstep_agents, base, opts)
            progress(json.dumps(doc["lockstep"]))
            if opts.floor:
                doc["lockstep"]["floor"] = skeleton_run(
                    opts.lockstep_agents,
                    base,
                    opts.lockstep_duration / 2,
                    lockstep=True,
                    router_dir=_floor_router(opts.lockstep_agents, base, opts),
                )
        except RuntimeError as exc:
            progress(f"lockstep failed: {exc}")
    for key, label, sizes, run_one in (
        ("lockstep_scale", "lockstep", opts.lockstep_scale, lockstep_run),
        ("paced", "paced lockstep", opts.paced_sizes, paced_run),
        ("course", "real-time course", opts.course_sizes, functools.partial(paced_run, realtime=True)),
        ("by_hand", "started by hand", opts.hand_sizes, hand_run),
    ):
        for n in sizes:
            try:
                doc[key].append(run_one(n, base, opts))
                progress(json.dumps(doc[key][-1]))
            except RuntimeError as exc:
                progress(f"{label} at N = {n} failed: {exc}")
                doc[key].append({"agents": n, "error": str(exc)})
    for n in opts.startup_sizes:
        for topology in TOPOLOGIES:
            doc["startup"].append(startup_run(n, topology, base, opts.runs_dir))
            progress(json.dumps(doc["startup"][-1]))
    for n, runs in [*((n, 1) for n in opts.sim_sizes), *opts.sim_stacked]:
        doc["simulator"].append(sim_run(n, runs))
    doc["wall_s"] = round(time.monotonic() - t0, 1)
    doc["cpu_steal_percent"] = steal_percent(steal0, cpu_steal())
    doc["largest_n_held"] = largest_held(doc["realtime"])
    doc["largest_n_held_by_configuration"] = {
        "default": largest_held([r for r in doc["realtime"] if not tuned(r)]),
        "tuned": largest_held([r for r in doc["realtime"] if tuned(r)]),
    }
    md, js = write_document(doc, opts.out_dir)
    progress(f"wrote {md} and {js.name} in {doc['wall_s']:.0f} s")
    return doc


def _options(opts: BenchOptions) -> dict[str, Any]:
    """What the run was asked for, as the document records it."""
    return {
        "sizes": list(opts.sizes),
        "scale_sizes": list(opts.scale_sizes),
        "sim_sizes": list(opts.sim_sizes),
        "sim_stacked": [list(c) for c in opts.sim_stacked],
        "lockstep_agents": opts.lockstep_agents,
        "lockstep_scale": list(opts.lockstep_scale),
        "startup_sizes": list(opts.startup_sizes),
        "paced_sizes": list(opts.paced_sizes),
        "course_sizes": list(opts.course_sizes),
        "hand_sizes": list(opts.hand_sizes),
        "recorder_agents": opts.recorder_agents,
        "floor": opts.floor,
        "topology": opts.topology,
        "measure": opts.measure,
        "traffic": opts.traffic,
        "converge": opts.converge,
        # What the agents' control step runs as (agent/native.py), without the build's path.
        "agent_step": native.would_run().split(" (/")[0],
        "agent_scheduling": opts.scheduling or "default",
    }


def _default_runs(opts: BenchOptions, base: NetworkOptions) -> list[dict[str, Any]]:
    """The real-time runs at the runtime's defaults, one per N of ``opts.sizes``."""
    results: list[dict[str, Any]] = []
    for n in opts.sizes:
        try:
            results.append(realtime_run(n, base, opts))
        except RuntimeError as exc:
            # Up until it breaks: a size that does not come up is a result too.
            first_line = str(exc).splitlines()[0]
            progress(f"N = {n} failed: {exc}")
            results.append({"agents": n, "error": first_line})
            continue
        progress(json.dumps(results[-1]["agent_ticks"]))
    return results


def _recording_run(opts: BenchOptions, base: NetworkOptions) -> dict[str, Any]:
    """The run of ``opts.recorder_agents`` at the defaults with the recorder beside it."""
    n = opts.recorder_agents
    try:
        r = realtime_run(n, base, opts, beside=recording)
    except RuntimeError as exc:
        progress(f"N = {n} with the recorder failed: {exc}")
        return {"agents": n, "error": str(exc).splitlines()[0]}
    progress(json.dumps(r["agent_ticks"] | {"recorder": r["beside"]}))
    return r


def _scale_rt_priority() -> int | None:
    """SCALE_RT_PRIORITY if this system lets the processes take it, else None."""
    try:
        RealtimePriority(SCALE_RT_PRIORITY).check()
    except RealtimeError as exc:
        progress(f"the runs tuned for scale go without real-time priority: {exc}")
        return None
    return SCALE_RT_PRIORITY


def _scale_runs(opts: BenchOptions, base: NetworkOptions, rt_priority: int | None) -> list[dict[str, Any]]:
    """The real-time runs tuned for scale, in the order of ``opts.scale_sizes``, until one
    does not hold."""
    results: list[dict[str, Any]] = []
    for n in opts.scale_sizes:
        try:
            results.append(realtime_run(n, base, opts, "period", rt_priority))
        except RuntimeError as exc:
            progress(f"N = {n}, tuned for scale, failed: {exc}")
            first_line = str(exc).splitlines()[0]
            failed = {
                "agents": n,
                "radio_delivery": "period",
                "rt_priority": rt_priority,
                "error": first_line,
            }
            results.append(failed)
            break
        progress(json.dumps(results[-1]["agent_ticks"]))
        if not held(results[-1]):
            break  # up until it breaks
    return results


def write_document(doc: dict[str, Any], out_dir: Path) -> tuple[Path, Path]:
    """``doc`` as DOCUMENT.md and DOCUMENT.json in ``out_dir``, the recorded baseline
    (``BASELINE``.json there, if any) rendered beside it; their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    md, js = out_dir / f"{DOCUMENT}.md", out_dir / f"{DOCUMENT}.json"
    js.write_text(json.dumps(doc, indent=2) + "\n")
    md.write_text(render_document(out_dir))
    return md, js


def render_document(out_dir: Path) -> str:
    """DOCUMENT.md as rendered from DOCUMENT.json and ``BASELINE``.json in ``out_dir``."""
    doc = json.loads((out_dir / f"{DOCUMENT}.json").read_text())
    base = out_dir / f"{BASELINE}.json"
    return render(doc, json.loads(base.read_text()) if base.exists() else None)
