"""``operator``: reconfigure, inspect and run a swarm.

Network flags (--swarm, --connect, --listen, --config, ...) are accepted before
or after the subcommand.  Negative numbers are values: ``--target 0.5 -0.3``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from typing import TYPE_CHECKING

from uavswarm.agent.lawspec import add_law_argument
from uavswarm.common.runtime import add_scheduling_argument
from uavswarm.common.session import add_network_arguments
from uavswarm.core.formation import Shape
from uavswarm.core.vehicles import PROFILES
from uavswarm.operator.args import ArgumentError, add_formation_args, finite, positive_id
from uavswarm.operator.launcher import ROUTER_FROM
from uavswarm.world.layout import Layout


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="operator",
        description="Command and watch a distributed UAV formation swarm over zenoh.",
    )
    add_network_arguments(parser)
    parser.add_argument("--log-level", default="WARNING", help="logging level (default: %(default)s)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_set_formation_parser(sub)
    _add_status_parser(sub)
    _add_fault_parsers(sub)
    _add_scenario_parser(sub)
    _add_up_parser(sub)
    _add_watch_parser(sub)
    _add_record_parser(sub)
    _add_report_parser(sub)
    _add_export_parser(sub)

    from uavswarm.lab.studycli import add_study_parser
    from uavswarm.sim.cli import add_sim_parser

    add_sim_parser(sub)
    add_study_parser(sub)
    from uavswarm.lab.benchcli import add_bench_parser

    add_bench_parser(sub)
    return parser


if TYPE_CHECKING:
    Subparsers = argparse._SubParsersAction[argparse.ArgumentParser]


def _subcommand(sub: Subparsers, name: str, help_text: str) -> argparse.ArgumentParser:
    """A subcommand that takes the network flags after its name too."""
    p = sub.add_parser(name, help=help_text, description=help_text)
    add_network_arguments(p, suppress_defaults=True)
    return p


def _add_set_formation_parser(sub: Subparsers) -> None:
    p = _subcommand(sub, "set-formation", "put one formation command with a fresh epoch")
    p.add_argument("shape", choices=[s.value for s in Shape])
    p.add_argument(
        "--alpha",
        type=finite("--alpha"),
        default=None,
        help="alpha_F of a line (default 0) or alpha_S of a sector (default 3 pi/2) [rad]",
    )
    add_formation_args(p)
    p.add_argument(
        "--wait",
        type=float,
        default=5.0,
        help="how long to look for live agents before giving up [s] (default: %(default)s)",
    )


def _add_status_parser(sub: Subparsers) -> None:
    p = _subcommand(sub, "status", "show the live agents and how far the formation is from even spacing")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--wait", type=float, default=2.0, help="how long to listen [s] (default: %(default)s)")


def _add_fault_parsers(sub: Subparsers) -> None:
    for name, text in (
        ("fail", "fault injection: kill vehicle ID's radio; it lands in place"),
        ("recover", "restore vehicle ID's radio; it takes off and rejoins"),
    ):
        p = _subcommand(sub, name, text)
        p.add_argument("id", type=positive_id, metavar="ID", help="vehicle id, >= 1")
        p.add_argument(
            "--wait",
            type=float,
            default=5.0,
            help="how long to look for the world [s] (default: %(default)s)",
        )


def _add_scenario_args(p: argparse.ArgumentParser) -> None:
    """The formation and clock flags of ``scenario`` and ``up``."""
    add_formation_args(p, altitude=None)
    p.add_argument(
        "--line-alpha",
        type=finite("--line-alpha"),
        default=math.pi / 4,
        help="alpha_F of the line phase [rad] (default: pi/4)",
    )
    p.add_argument(
        "--sector-alpha",
        type=finite("--sector-alpha"),
        default=3 * math.pi / 2,
        help="alpha_S of the sector phase [rad] (default: 3 pi/2)",
    )
    p.add_argument(
        "--start",
        type=finite("--start"),
        default=15.0,
        help="when the first formation is commanded [s] (default: the paper's 15)",
    )
    p.add_argument(
        "--hold",
        type=finite("--hold"),
        default=None,
        help="time from one event to the next and from the last to the end [s], for a "
        "shorter run (default: the paper's: 15 s, then 20 s)",
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument(
        "--clock",
        choices=["realtime", "lockstep"],
        default="realtime",
        help="the swarm's clock (up starts the world and agents with it); the timeline runs on "
        "the world's simulated time whenever a world is alive (always in up), on the wall clock "
        "only with no world (real vehicles) and realtime (default: %(default)s)",
    )


def _add_scenario_parser(sub: Subparsers) -> None:
    p = _subcommand(sub, "scenario", "run a paper scenario against a running swarm and report")
    p.add_argument("name", choices=["paper-1", "paper-2"])
    p.add_argument("--out", default=None, help="directory for the report, flight.json.gz and run.rrd")
    _add_scenario_args(p)
    p.add_argument(
        "--agents",
        type=int,
        default=None,
        help="wait for this many live agents before starting (default: those alive)",
    )


def _add_up_parser(sub: Subparsers) -> None:
    p = _subcommand(sub, "up", "start a world and N agent processes here; optionally run a scenario")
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
    add_law_argument(
        p,
        "--law",
        default=None,
        metavar="LAW",
        help_suffix=" of every agent, checked here before any process starts (default: the agents' default)",
    )
    p.add_argument(
        "--law-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set one of the law's parameters on every agent (repeatable; docs/extending.md)",
    )
    p.add_argument(
        "--vehicle",
        action="append",
        default=[],
        metavar="[ID=]PROFILE",
        help="the vehicle profile (" + "|".join(PROFILES) + "|PATH.toml; docs/vehicles.md) of every "
        "agent and the vehicle it flies, or with ID= of one; repeatable: --vehicle crazyflie "
        "--vehicle 3=mambo (default: mambo)",
    )
    p.add_argument(
        "--world-vehicle",
        action="append",
        default=[],
        metavar="[ID=]PROFILE",
        help="the vehicles the world flies, if not those of --vehicle (the agents then believe a "
        "profile that is not their vehicle's: a mismatch; docs/vehicles.md)",
    )
    p.add_argument(
        "--topology",
        choices=["mesh", "router"],
        default=None,
        help="how the processes find each other: a full peer mesh, or every one a client of a "
        f"router started here (uav-router on 127.0.0.1, scouting on lo) (default: router from "
        f"{ROUTER_FROM} agents when no zenoh network option is given, else mesh; with no option and "
        "a router listening on 127.0.0.1:7447, every process a client of that one; docs/scaling.md)",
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
        default="period",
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
    add_scheduling_argument(p, passed_on=True)
    p.add_argument(
        "--real-time-factor",
        type=float,
        default=None,
        metavar="X",
        help="with --clock lockstep: run at most X times real time; 1: real time, slower when the "
        "slowest agent takes longer than a period to answer (default: as fast as they answer)",
    )
    p.add_argument(
        "--answer-wait",
        type=float,
        default=None,
        metavar="S",
        help="real time, the world behind it: before flying a period, wait up to S seconds [wall] "
        "for the controls answering the measurement before; 0: no wait (default: the world's, 0.1)",
    )
    _add_scenario_args(p)


def _add_watch_parser(sub: Subparsers) -> None:
    p = _subcommand(sub, "watch", "stream the swarm to a rerun viewer (needs the viz extra)")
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


def _add_record_parser(sub: Subparsers) -> None:
    p = _subcommand(
        sub, "record", "record a live swarm as ROS 2 messages in an MCAP file (needs the viz extra)"
    )
    p.add_argument("--mcap", metavar="FILE", required=True, help="the MCAP file to write (replaced)")
    p.add_argument("--duration", type=float, default=None, help="stop after this long [s] (default: Ctrl-C)")
    p.add_argument(
        "--normal-priority",
        action="store_true",
        help="receive at the normal CPU priority (default: the recorder under SCHED_IDLE on Linux, "
        "on the CPU the swarm leaves idle; on a saturated machine it misses states instead); "
        "its writer thread stays under SCHED_IDLE",
    )


def _add_report_parser(sub: Subparsers) -> None:
    text = "the paper's figures (Figs. 6-10) as PNGs and a summary from a recorded run"
    p = sub.add_parser("report", help=text, description=text)
    p.add_argument("run", metavar="RUN", help="a run directory (with flight.json.gz) or a flight.json.gz")
    p.add_argument(
        "--out", default=None, help="directory for the figures (default: figures/ beside the flight log)"
    )
    p.add_argument(
        "--id",
        "--vehicle",
        dest="vehicle",
        type=positive_id,
        metavar="ID",
        default=None,
        help="the id of the vehicle of Fig. 10 (default: 4 as in the paper, else the first; "
        "--vehicle is its older name, elsewhere a vehicle profile)",
    )


def _add_export_parser(sub: Subparsers) -> None:
    text = "a recorded run's flight.json.gz as ROS 2 messages in an MCAP file (needs the viz extra)"
    p = sub.add_parser("export", help=text, description=text)
    p.add_argument("run", metavar="RUN", help="a run directory (with flight.json.gz) or a flight.json.gz")
    p.add_argument("--mcap", metavar="FILE", required=True, help="the MCAP file to write (replaced)")


def _export(args: argparse.Namespace) -> int:
    try:
        from uavswarm.record.mcaplive import export
    except ImportError as exc:
        print(f"operator export needs mcap: pip install -e '.[viz]' ({exc})", file=sys.stderr)
        return 1
    return export(args)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command in ("sim", "study"):
        return _offline(parser, args)
    from uavswarm.operator import commands

    try:
        if args.command == "report":
            from uavswarm.record.watch import report

            return report(args)
        if args.command == "export":
            return _export(args)
        return commands.dispatch(args)
    except ArgumentError as exc:
        parser.error(str(exc))
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # its reader went away (`operator status | head`): nothing more to say
        # Python would report the flush at exit failing too: stdout points at nothing instead.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, as a shell's own commands end


def _offline(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """``operator sim`` and ``study``: imported only for them, for they compile the engine."""
    from uavswarm.sim import cli as offline
    from uavswarm.sim.cluster import ClusterError
    from uavswarm.sim.enginelaw import LawError

    try:
        if args.command == "sim":
            return offline.sim(args)
        from uavswarm.lab.studycli import study

        return study(args)
    except (ArgumentError, offline.OfflineError, ClusterError) as exc:
        parser.error(str(exc))
    except LawError as exc:
        print(f"operator {args.command}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
