"""The raw-zenoh baseline of ``operator bench``: one process that puts an agent-state
payload at the control rate on a key of its own, stamped like an agent stamps its
state, for the benchmark to receive and time against the radio in the same run.

    python -m uavswarm.lab.benchprobe --swarm S --rate 100 --duration 10
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import threading
import time

from uavswarm.common import messages as msg
from uavswarm.common.clock import PeriodicClock
from uavswarm.common.keys import Keys
from uavswarm.common.runtime import install_stop_handlers, setup_logging
from uavswarm.common.session import (
    NetworkOptions,
    add_network_arguments,
    as_argv,
    open_session,
    options_from_args,
)
from uavswarm.core.formation import Formation, Shape
from uavswarm.core.types import AgentMode, AgentState, FormationCommand

PROBE_ID = 1
"""The id the probe's states carry (the benchmark checks it against nothing but itself)."""

PROBE_STATE = AgentState(
    id=PROBE_ID,
    t=12.34,
    pos=(0.5123456789, -0.2123456789, 0.8000001),
    vel=(0.0123456789, -0.0223456789, 0.0003456789),
    phase=1.2345678901,
    mode=AgentMode.IN_FORMATION,
    ref=(0.5223456789, -0.2023456789, 0.8),
    command=FormationCommand(
        epoch=1765640000123456, formation=Formation(shape=Shape.CIRCLE, radius=0.8, altitude=0.8)
    ),
    neighbours=(2, 4),
)
"""A state of the size an agent in a circle of four publishes."""


def start_probe(net: NetworkOptions, duration: float) -> subprocess.Popen[bytes]:
    """This probe as a process of its own, on ``net``, putting states for ``duration`` [s]."""
    argv = as_argv(net)
    flags = argv[2:] if argv[:1] == ["--swarm"] else argv  # the swarm is given below
    command = [sys.executable, "-m", "uavswarm.lab.benchprobe", "--swarm", net.swarm]
    return subprocess.Popen([*command, "--duration", str(duration), *flags], stdin=subprocess.DEVNULL)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="benchprobe",
        description="Put stamped agent states on swarm/<s>/bench/raw (the benchmark's zenoh baseline).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--rate", type=float, default=100.0, help="puts per second [Hz]")
    p.add_argument("--duration", type=float, default=10.0, help="how long to put [s]")
    p.add_argument("--log-level", default="WARNING", help="logging level")
    add_network_arguments(p)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging("benchprobe", args.log_level)
    net = options_from_args(args)
    stop = threading.Event()
    install_stop_handlers(stop)
    keys = Keys(net.swarm)
    with open_session(net) as session:
        # Like the agent's state publisher (not express in real time).
        pub = session.declare_publisher(keys.bench_raw)
        clock = PeriodicClock(1.0 / args.rate)
        end = time.monotonic() + args.duration
        while not stop.is_set() and clock.wait() < end:
            pub.put(msg.encode_agent_state(PROBE_STATE, sent=time.monotonic()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
