"""``uav-agent``: one UAV's distributed controller as an OS process."""

from __future__ import annotations

import argparse
import math
import sys
import threading

from uavswarm.agent import native
from uavswarm.agent.config import AgentConfig
from uavswarm.agent.controller import AgentController
from uavswarm.agent.flags import (
    add_law_flags,
    add_phase_reading_flags,
    add_vehicle_flag,
    law_from_args,
    reference_lead_of,
)
from uavswarm.agent.node import AgentNode, NodeOptions, RadioMode
from uavswarm.common.clock import ClockMode
from uavswarm.common.keys import Keys
from uavswarm.common.runtime import (
    RealtimeError,
    RealtimePriority,
    add_rt_priority_argument,
    add_scheduling_argument,
    default_scheduling,
    install_stop_handlers,
    run_batched,
    setup_logging,
)
from uavswarm.common.session import add_network_arguments, open_session, options_from_args
from uavswarm.core.constants import RHO_0
from uavswarm.core.position_control import LqrWeights, ObserverParams
from uavswarm.core.repulsion import RepulsionParams


def _floats(n: int):  # type: ignore[no-untyped-def]
    def parse(text: str) -> tuple[float, ...]:
        parts = [p for p in text.replace(",", " ").split() if p]
        if len(parts) != n:
            raise argparse.ArgumentTypeError(f"expected {n} comma-separated numbers, got {len(parts)}")
        try:
            return tuple(float(p) for p in parts)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a list of numbers: {text!r}") from None

    return parse


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="uav-agent",
        description="One UAV's distributed formation controller (Skantzikas et al.).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--id", type=int, required=True, help="this UAV's id, 1-based")
    p.add_argument("--rate", type=float, default=100.0, help="control rate [Hz]")
    add_law_flags(p)
    _add_radio_arguments(p)
    p.add_argument(
        "--takeoff-altitude", type=float, default=0.8, help="hover altitude before any formation [m]"
    )
    add_vehicle_flag(p, flies="this agent flies: its LQR, hover thrust and limits")
    default_lqr = LqrWeights()
    p.add_argument(
        "--lqr-q", type=_floats(9), default=default_lqr.q, help="LQR Q diagonal: x,y,z,vx,vy,vz,ix,iy,iz"
    )
    p.add_argument("--lqr-r", type=_floats(4), default=default_lqr.r, help="LQR R diagonal: phi,theta,psi,T")
    _add_repulsion_arguments(p)
    p.add_argument(
        "--reference-speed",
        type=float,
        default=None,
        help="bound on the reference speed the phase law moves [m/s] (0: none; default: the law's)",
    )
    add_phase_reading_flags(p)
    p.add_argument(
        "--max-tracking-error",
        type=float,
        default=AgentConfig(id=1).max_tracking_error,
        help="horizontal error the LQR sees at most [m] (0: unbounded)",
    )
    p.add_argument(
        "--clock",
        choices=[c.value for c in ClockMode],
        default=ClockMode.REALTIME.value,
        help="realtime: tick on the monotonic clock; lockstep: tick on each measurement, on its "
        "timestamp, and reply to every tick (the world needs --clock lockstep too)",
    )
    add_rt_priority_argument(p)
    add_scheduling_argument(p)
    p.add_argument("--log-level", default="INFO", help="logging level")
    add_network_arguments(p)
    return p


def _add_radio_arguments(p: argparse.ArgumentParser) -> None:
    """How the agent hears its neighbours, and when it forgets them."""
    p.add_argument(
        "--radio",
        choices=[m.value for m in RadioMode],
        default=RadioMode.WORLD.value,
        help="hear neighbours through the world's radio medium, or directly",
    )
    p.add_argument(
        "--range",
        type=float,
        default=None,
        dest="direct_range",
        help="direct radio only: ignore peers farther than this 2-D distance [m]",
    )
    p.add_argument(
        "--neighbour-timeout", type=float, default=0.3, help="drop a neighbour not heard for this long [s]"
    )


def _add_repulsion_arguments(p: argparse.ArgumentParser) -> None:
    """The repulsion of eqs. (18)-(21) and its influence distance (core/repulsion.py)."""
    rep = RepulsionParams()
    p.add_argument("--k-rep", type=float, default=rep.k_rep, help="K_rep of eq. (18)")
    p.add_argument("--k-rep-v", type=float, default=rep.k_rep_v, help="K_rep^v of eq. (20)")
    p.add_argument(
        "--closing-damping",
        type=float,
        default=rep.k_rep_close,
        help="damp the closing speed of a pair within the influence distance at this rate, "
        "on top of K_rep^v [1/s] (0: eq. (20) as printed)",
    )
    p.add_argument("--rho0", type=float, default=RHO_0, help="repulsion influence distance rho_0 [m]")
    p.add_argument(
        "--rho0-spacing",
        type=float,
        default=rep.spacing_fraction,
        help="shrink rho_0 to this fraction of the spacing being formed (0: the paper's fixed rho_0)",
    )
    p.add_argument(
        "--transit-gain",
        type=float,
        default=rep.transit_gain,
        help="grow the influence distance by this times the distance to the robot's reference (0: off)",
    )
    p.add_argument(
        "--braking-time",
        type=float,
        default=rep.braking_time,
        help="grow the influence distance by this times the robot's horizontal speed [s] (0: off)",
    )


def max_tracking_error_of(args: argparse.Namespace) -> float | None:
    """--max-tracking-error as ``AgentConfig.max_tracking_error`` (0: None, unbounded);
    ValueError when negative or not finite (nan would silently mean unbounded too)."""
    bound = float(args.max_tracking_error)
    if not (math.isfinite(bound) and bound >= 0.0):
        given = args.max_tracking_error
        raise ValueError(f"--max-tracking-error must be 0 (unbounded) or a positive distance, got {given}")
    return bound or None


def scheduling_of(args: argparse.Namespace) -> str:
    """``--scheduling``, or its default for the agent's ``--clock`` and ``--rt-priority``."""
    return str(args.scheduling or default_scheduling(args.clock, args.rt_priority))


def main(argv: list[str] | None = None, *, step: str | None = None) -> int:
    """The agent; ``step``: which build of its control step agent/start.py selected
    (agent/native.py), logged."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        net = options_from_args(args)
        law = law_from_args(args)
        config = AgentConfig(
            id=args.id,
            law=law,
            lqr=LqrWeights(q=tuple(args.lqr_q), r=tuple(args.lqr_r)),
            repulsion=RepulsionParams(
                k_rep=args.k_rep,
                k_rep_v=args.k_rep_v,
                k_rep_close=args.closing_damping,
                rho_0=args.rho0,
                spacing_fraction=args.rho0_spacing or None,
                transit_gain=args.transit_gain,
                braking_time=args.braking_time,
            ),
            takeoff_altitude=args.takeoff_altitude,
            max_tracking_error=max_tracking_error_of(args),
            reference_lead=reference_lead_of(args),
            observer=ObserverParams(time_constant=args.gust_observer) if args.gust_observer else None,
            vehicle=args.vehicle,
        )
        options = NodeOptions(
            rate_hz=args.rate,
            neighbour_timeout=args.neighbour_timeout,
            radio=RadioMode(args.radio),
            direct_range=args.direct_range,
            clock=ClockMode(args.clock),
            rt_priority=args.rt_priority,
        )
        controller = AgentController(config)
        RealtimePriority(args.rt_priority).check()
    except (ValueError, RealtimeError) as exc:
        parser.error(str(exc))
    log = setup_logging(f"agent{args.id}", args.log_level)
    log.info("control step %s", step if step is not None else native.running())
    if scheduling_of(args) == "batch" and not run_batched():
        log.warning("no SCHED_BATCH on this system: the agent's threads stay at the normal policy")
    stop = threading.Event()
    install_stop_handlers(stop)
    with open_session(net) as session:
        code = AgentNode(session, Keys(net.swarm), controller, options).run(stop)
    log.debug("exit %d", code)
    return code


if __name__ == "__main__":
    sys.exit(main())
