"""Command-line flags of the agent's control law that the in-process simulator
(``operator sim``) takes too, so that both read them alike.  No zenoh here."""

from __future__ import annotations

import argparse

from uavswarm.core.position_control import ObserverParams


def add_phase_reading_flags(p: argparse.ArgumentParser) -> None:
    """--predict-phases and --gust-observer, the same on uav-agent and operator sim."""
    p.add_argument(
        "--predict-phases",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="read each heard phase extrapolated to the present (phase + phase_rate * age), which "
        "tolerates radio latency (issue #4); default: the law's (on for ring-unrolled, off for the others)",
    )
    p.add_argument(
        "--gust-observer",
        type=float,
        default=ObserverParams().time_constant,
        metavar="TAU",
        help="time constant of the acceleration-disturbance observer whose estimate the "
        "position loop feeds forward [s] (0: off, eq. (9) alone; default: %(default)s)",
    )
