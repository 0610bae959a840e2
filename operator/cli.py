"""``operator``: reconfigure, inspect and run a swarm.

Network flags (--swarm, --connect, --listen, --config, ...) are accepted before
or after the subcommand.  Negative numbers are values: ``--target 0.5 -0.3``.
"""

from __future__ import annotations

import argparse
import math
import sys

from uavswarm.common.session import add_network_arguments
from uavswarm.core.formation import Shape
from uavswarm.core.laws import LawName
from uavswarm.world.sim import Layout

MIN_ALTITUDE = 0.2
MAX_ALTITUDE = 10.0
MAX_RADIUS = 100.0
MAX_TARGET = 1000.0


class ArgumentError(ValueError):
    pass


def _finite(name: str):  # type: ignore[no-untyped-def]
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {text!r}")
        return v

    return parse


def _positive_id(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"ID must be a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"ID must be a positive integer (>= 1), got {value}")
    return value


def _add_formation_args(
    p: argparse.ArgumentParser, *, prefix: str = "", altitude: float | None = 0.8
) -> None:
    p.add_argument(
        f"--{prefix}radius",
        type=_finite("--radius"),
        default=0.8,
        help=f"formation radius R [m], in (0, {MAX_RADIUS}] (default: %(default)s)",
    )
    p.add_argument(
        f"--{prefix}target",
        type=_finite("--target"),
        nargs=2,
        metavar=("X", "Y"),
        default=[0.0, 0.0],
        help="formation centre p_T [m] (default: 0 0)",
    )
    p.add_argument(
        f"--{prefix}altitude",
        type=_finite("--altitude"),
        default=altitude,
        help="hover altitude [m], within --safe-altitude "
        + ("(default: %(default)s)" if altitude is not None else "(default: the paper's for the scenario)"),
    )
    p.add_argument(
        f"--{prefix}safe-altitude",
        type=_finite("--safe-altitude"),
        nargs=2,
        metavar=("LO", "HI"),
        default=[MIN_ALTITUDE, MAX_ALTITUDE],
        help=f"the altitudes this operator may command [m] (default: {MIN_ALTITUDE} {MAX_ALTITUDE})",
    )


def check_formation_args(
    radius: float,
    target: list[float],
    altitude: float | None,
    alpha: float | None,
    shape: Shape,
    safe_altitude: tuple[float, float] = (MIN_ALTITUDE, MAX_ALTITUDE),
) -> None:
    lo, hi = safe_altitude
    if not (MIN_ALTITUDE <= lo < hi <= MAX_ALTITUDE):
        raise ArgumentError(
            f"--safe-altitude must be LO < HI within [{MIN_ALTITUDE}, {MAX_ALTITUDE}] m, got {lo} {hi}"
        )
    if not 0.0 < radius <= MAX_RADIUS:
        raise ArgumentError(f"--radius must be in (0, {MAX_RADIUS}] m, got {radius}")
    if altitude is not None and not lo <= altitude <= hi:
        raise ArgumentError(f"--altitude must be in [{lo}, {hi}] m (the safe range), got {altitude}")
    if any(abs(c) > MAX_TARGET for c in target):
        raise ArgumentError(f"--target coordinates must be within +-{MAX_TARGET} m, got {target}")
    if alpha is not None and shape is Shape.SECTOR and not 0.0 < alpha <= 2 * math.pi:
        raise ArgumentError(f"--alpha (alpha_S of a sector) must be in (0, 2 pi] rad, got {alpha}")
    if alpha is not None and abs(alpha) > 4 * math.pi:
        raise ArgumentError(f"--alpha must be within +-4 pi rad, got {alpha}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="operator",
        description="Command and watch a distributed UAV formation swarm over zenoh.",
    )
    add_network_arguments(parser)
    parser.add_argument("--log-level", default="WARNING", help="logging level (default: %(default)s)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def subcommand(name: str, help_text: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_text, description=help_text)
        add_network_arguments(p, suppress_defaults=True)
        return p

    p = subcommand("set-formation", "put one formation command with a fresh epoch")
    p.add_argument("shape", choices=[s.value for s in Shape])
    p.add_argument(
        "--alpha",
        type=_finite("--alpha"),
        default=None,
        help="alpha_F of a line (default 0) or alpha_S of a sector (default 3 pi/2) [rad]",
    )
    _add_formation_args(p)
    p.add_argument(
        "--wait",
        type=float,
        default=5.0,
        help="how long to look for live agents before giving up [s] (default: %(default)s)",
    )

    p = subcommand("status", "show the live agents and how far the formation is from even spacing")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--wait", type=float, default=2.0, help="how long to listen [s] (default: %(default)s)")

    for name, text in (
        ("fail", "fault injection: kill vehicle ID's radio; it lands in place"),
        ("recover", "restore vehicle ID's radio; it takes off and rejoins"),
    ):
        p = subcommand(name, text)
        p.add_argument("id", type=_positive_id, metavar="ID", help="vehicle id, >= 1")
        p.add_argument(
            "--wait",
            type=float,
            default=5.0,
            help="how long to look for the world [s] (default: %(default)s)",
        )

    def scenario_args(p: argparse.ArgumentParser) -> None:
        _add_formation_args(p, altitude=None)
        p.add_argument(
            "--line-alpha",
            type=_finite("--line-alpha"),
            default=math.pi / 4,
            help="alpha_F of the line phase [rad] (default: pi/4)",
        )
        p.add_argument(
            "--sector-alpha",
            type=_finite("--sector-alpha"),
            default=3 * math.pi / 2,
            help="alpha_S of the sector phase [rad] (default: 3 pi/2)",
        )
        p.add_argument("--json", action="store_true", help="print the report as JSON")
        p.add_argument(
            "--clock",
            choices=["realtime", "lockstep"],
            default="realtime",
            help="realtime: the timeline runs on the wall clock; lockstep: on the world's simulated "
            "time (up starts the world and agents with --clock lockstep) (default: %(default)s)",
        )

    p = subcommand("scenario", "run a paper scenario against a running swarm and report")
    p.add_argument("name", choices=["paper-1", "paper-2"])
    p.add_argument("--out", default=None, help="directory for the report, flight.json.gz and run.rrd")
    scenario_args(p)
    p.add_argument(
        "--agents",
        type=int,
        default=None,
        help="wait for this many live agents before starting (default: those alive)",
    )

    p = subcommand("up", "start a world and N agent processes here; optionally run a scenario")
    p.add_argument("--agents", type=int, required=True, help="number of agent processes N")
    p.add_argument(
        "--scenario", choices=["paper-1", "paper-2"], default=None, help="scenario to run, then stop"
    )
    p.add_argument("--out", default=None, help="directory for logs and the report (default: runs/<time>)")
    p.add_argument(
        "--layout",
        choices=[x.value for x in Layout],
        default=Layout.PAPER.value,
        help="take-off layout (default: %(default)s)",
    )
    p.add_argument("--seed", type=int, default=0, help="world seed (default: %(default)s)")
    p.add_argument(
        "--law",
        choices=[n.value for n in LawName],
        default=None,
        help="virtual-phase law of every agent (default: the agents' default)",
    )
    p.add_argument(
        "--ready-timeout",
        type=float,
        default=90.0,
        help="how long to wait for every process to come up [s] (default: %(default)s)",
    )
    p.add_argument(
        "--radio-delivery",
        choices=["immediate", "period"],
        default="immediate",
        help="the world's radio: each state as it comes, or a period's states with the next "
        "measurements, one message per agent per period (default: %(default)s)",
    )
    p.add_argument(
        "--rt-priority",
        type=int,
        default=None,
        metavar="P",
        help="agents' control loops at SCHED_FIFO priority P, the world's at P - 1 (2-99; Linux, "
        "root or CAP_SYS_NICE; default: time-shared)",
    )
    scenario_args(p)

    p = subcommand("watch", "stream the swarm to a rerun viewer (needs the viz extra)")
    p.add_argument("--spawn", action="store_true", help="start a local viewer")
    p.add_argument(
        "--connect-viewer",
        metavar="URL",
        default=None,
        help="a viewer elsewhere, rerun+http://HOST:9876/proxy",
    )
    p.add_argument(
        "--serve-web", action="store_true", help="serve the web viewer (for a machine without a display)"
    )
    p.add_argument("--web-port", type=int, default=9090, help="web viewer port (default: %(default)s)")
    p.add_argument(
        "--grpc-port", type=int, default=9876, help="gRPC port the web viewer reads (default: %(default)s)"
    )
    p.add_argument("--save", metavar="FILE.rrd", default=None, help="also record to this file")
    p.add_argument("--duration", type=float, default=None, help="stop after this long [s] (default: Ctrl-C)")

    text = "the paper's figures (Figs. 6-10) as PNGs and a summary from a recorded run"
    p = sub.add_parser("report", help=text, description=text)
    p.add_argument("run", metavar="RUN", help="a run directory (with flight.json.gz) or a flight.json.gz")
    p.add_argument("--out", default=None, help="directory for the figures (default: RUN/figures)")
    p.add_argument("--vehicle", type=int, default=None, help="the vehicle of Fig. 10 (default: the first)")

    from uavswarm.operator.offline import add_sim_parser, add_study_parser

    add_sim_parser(sub)
    add_study_parser(sub)
    from uavswarm.operator.bench import add_bench_parser

    add_bench_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from uavswarm.operator import commands, offline

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "sim":
            return offline.sim(args)
        if args.command == "study":
            return offline.study(args)
        if args.command == "report":
            from uavswarm.operator.watch import report

            return report(args)
        return commands.dispatch(args)
    except (ArgumentError, offline.OfflineError) as exc:
        parser.error(str(exc))
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
