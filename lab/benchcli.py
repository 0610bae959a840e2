"""``operator bench``'s command line: its options, each run's sizes by default and with
``--quick``, and the call of lab/bench.py ``run``."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from uavswarm.common.keys import KeyExprError
from uavswarm.common.runtime import Interrupted, add_scheduling_argument, interrupt_on_signals
from uavswarm.common.session import NetworkOptions, add_network_arguments
from uavswarm.lab.bench import (
    COURSE_SIZES,
    HAND_SIZES,
    LOCKSTEP_SCALE,
    PACED_SIZES,
    QUICK_SIM_SIZES,
    QUICK_SIZES,
    RECORDER_AGENTS,
    SCALE_RT_PRIORITY,
    SCALE_SIZES,
    SIM_SIZES,
    SIM_STACKED,
    SIZES,
    STARTUP_SIZES,
    BenchOptions,
    run,
)


def _sizes(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(p) for p in text.replace(",", " ").split())
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a list of integers: {text!r}") from None
    return values


_RUN_LISTS = (
    (
        "--scale-sizes",
        SCALE_SIZES,
        "agent counts of real-time runs tuned for scale (--radio-delivery period, --rt-priority "
        f"{SCALE_RT_PRIORITY} where allowed), until one does not hold",
    ),
    ("--lockstep-scale", LOCKSTEP_SCALE, "further N of lockstep runs"),
    ("--paced-sizes", PACED_SIZES, "N of lockstep runs paced at real time, --real-time-factor 1"),
    (
        "--course-sizes",
        COURSE_SIZES,
        "N of real-time runs at the defaults from the start to the circle: start-up, the circle, "
        "the pace and the closest approach",
    ),
    ("--startup-sizes", STARTUP_SIZES, "N of the start-up runs, one per zenoh topology"),
    (
        "--hand-sizes",
        HAND_SIZES,
        "N of swarms started by hand as the README has it (uav-router, uav-world, uav-agent, no "
        "network flag), on this machine's router port, which must be free",
    ),
)
"""The lists of N of the runs that ``--quick`` leaves out: (flag, default, what they are)."""


def add_bench_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    text = (
        "measure real-time scale, radio latency, message cost and simulator speed; write docs/performance.*"
    )
    p = sub.add_parser("bench", help=text, description=text)
    add_network_arguments(p, suppress_defaults=True)
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"N = {','.join(map(str, QUICK_SIZES))} only, "
        f"simulator at {','.join(map(str, QUICK_SIM_SIZES))}, shorter windows",
    )
    p.add_argument(
        "--sizes",
        type=_sizes,
        default=None,
        help=f"agent counts of the real-time runs (default: {','.join(map(str, SIZES))}; '' for none)",
    )
    p.add_argument(
        "--sim-sizes",
        type=_sizes,
        default=None,
        help=f"agent counts of the in-process simulator (default: {','.join(map(str, SIM_SIZES))})",
    )
    p.add_argument(
        "--lockstep-agents", type=int, default=4, help="N of the lockstep run, 0: skip (default: 4)"
    )
    for flag, default, what in _RUN_LISTS:
        shown = ",".join(map(str, default))
        p.add_argument(
            flag, type=_sizes, default=None, help=f"{what} (default: {shown}; quick: none; '' for none)"
        )
    p.add_argument(
        "--topology",
        choices=("mesh", "router"),
        default=None,
        help="the real-time runs' zenoh topology (default: as `operator up` chooses it, a router "
        "from N = 32)",
    )
    add_scheduling_argument(p, passed_on=True)
    p.add_argument(
        "--measure", type=float, default=None, help="statistics window per N [s] (default: 15, quick 8)"
    )
    p.add_argument(
        "--no-floor",
        action="store_true",
        help="skip the skeleton of the runtime's messages and the idle zenoh process",
    )
    p.add_argument(
        "--recorder-agents",
        type=int,
        default=None,
        help=f"N of the run with `operator record --mcap` beside it, 0: skip "
        f"(default: {RECORDER_AGENTS}; quick: 0)",
    )
    p.add_argument("--out", default="docs", help="directory of performance.md and .json (default: docs)")
    p.add_argument("--runs-dir", default="runs/bench", help="process logs (default: runs/bench)")


def bench(args: argparse.Namespace, net: NetworkOptions) -> int:
    quick = bool(args.quick)
    measure = args.measure if args.measure is not None else (8.0 if quick else 15.0)
    try:
        opts = BenchOptions(
            sizes=args.sizes if args.sizes is not None else (QUICK_SIZES if quick else SIZES),
            scale_sizes=args.scale_sizes if args.scale_sizes is not None else (() if quick else SCALE_SIZES),
            sim_sizes=args.sim_sizes
            if args.sim_sizes is not None
            else (QUICK_SIM_SIZES if quick else SIM_SIZES),
            sim_stacked=SIM_STACKED[:1] if quick else SIM_STACKED,
            lockstep_agents=args.lockstep_agents,
            startup_sizes=args.startup_sizes
            if args.startup_sizes is not None
            else (() if quick else STARTUP_SIZES),
            lockstep_scale=args.lockstep_scale
            if args.lockstep_scale is not None
            else (() if quick else LOCKSTEP_SCALE),
            paced_sizes=args.paced_sizes if args.paced_sizes is not None else (() if quick else PACED_SIZES),
            course_sizes=args.course_sizes
            if args.course_sizes is not None
            else (() if quick else COURSE_SIZES),
            hand_sizes=args.hand_sizes if args.hand_sizes is not None else (() if quick else HAND_SIZES),
            floor=not args.no_floor,
            recorder_agents=args.recorder_agents
            if args.recorder_agents is not None
            else (0 if quick else RECORDER_AGENTS),
            topology=args.topology,
            scheduling=args.scheduling,
            measure=measure,
            converge=max(measure, 30.0 if quick else 60.0),
            lockstep_duration=10.0 if quick else 20.0,
            out_dir=Path(args.out),
            runs_dir=Path(args.runs_dir),
        )
    except ValueError as exc:
        print(f"operator bench: error: {exc}", file=sys.stderr)
        return 2
    interrupt_on_signals()
    try:
        run(opts, net)
    except Interrupted as exc:
        # Raised where the bench was: every run's ``finally`` has stopped its processes.
        print(
            f"operator bench: stopped by {exc.name}: its processes are stopped, nothing written",
            file=sys.stderr,
        )
        return 128 + exc.signum
    except (RuntimeError, subprocess.SubprocessError, KeyExprError) as exc:
        print(f"operator bench: {exc}", file=sys.stderr)
        return 1
    return 0
