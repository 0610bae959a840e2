"""``uav-world``: simulates the quadrotors and is the radio medium."""

from __future__ import annotations

import argparse
import sys
import threading

from uavswarm.common.clock import ClockMode
from uavswarm.common.keys import Keys
from uavswarm.common.runtime import (
    RealtimeError,
    RealtimePriority,
    add_rt_priority_argument,
    install_stop_handlers,
    setup_logging,
)
from uavswarm.common.session import add_network_arguments, open_session, options_from_args
from uavswarm.core.constants import MAX_PHYSICS_RATE, MIN_PHYSICS_RATE, RHO_COMM
from uavswarm.core.radio import RadioParams
from uavswarm.core.vehicles import PROFILES, fleet_profiles, fleet_summary
from uavswarm.world.layout import Layout
from uavswarm.world.node import WorldNode
from uavswarm.world.options import (
    RadioDelivery,
    WorldNodeOptions,
    check_agents,
    check_failsafe,
    check_measure_rate,
)
from uavswarm.world.sim import World, WorldConfig


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="uav-world",
        description="Simulated quadrotors (eqs. (4)-(5)) and the range-limited radio medium.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--agents", type=int, required=True, help="number of vehicles N (ids 1..N)")
    p.add_argument(
        "--layout",
        choices=[x.value for x in Layout],
        default=Layout.PAPER.value,
        help="take-off positions: paper (bunched, disadvantageous), grid or random",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the random layout and of radio loss")
    p.add_argument(
        "--vehicle",
        action="append",
        default=[],
        metavar="[ID=]PROFILE",
        help="the vehicles' profile (" + "|".join(PROFILES) + "|PATH.toml; docs/vehicles.md), or with "
        "ID= one vehicle's; repeatable: --vehicle crazyflie --vehicle 3=mambo (default: mambo)",
    )
    p.add_argument(
        "--physics-rate",
        type=float,
        default=MIN_PHYSICS_RATE,
        help=f"fixed physics step rate [Hz], in [%(default)s, {MAX_PHYSICS_RATE:g}]",
    )
    p.add_argument(
        "--measure-rate",
        type=float,
        default=100.0,
        help="rate of measured states to agents [Hz]; divides --physics-rate",
    )
    p.add_argument("--truth-rate", type=float, default=50.0, help="rate of world/truth [Hz]")
    p.add_argument("--rho-comm", type=float, default=RHO_COMM, help="radio range, 2-D [m]")
    p.add_argument("--loss", type=float, default=0.0, help="probability that a radio delivery is lost")
    p.add_argument("--latency", type=float, default=0.0, help="latency added to radio deliveries [s]")
    p.add_argument(
        "--failsafe-timeout",
        type=float,
        default=0.5,
        help="a vehicle without commands for this long lands itself [s]",
    )
    p.add_argument(
        "--clock",
        choices=[c.value for c in ClockMode],
        default=ClockMode.REALTIME.value,
        help="realtime: pace the physics to the wall clock; lockstep: advance one control period "
        "when every live agent has replied to it (agents need --clock lockstep too)",
    )
    # Left unset unless given, so that one given with the real-time clock is refused.
    p.add_argument(
        "--lockstep-timeout",
        type=float,
        default=argparse.SUPPRESS,
        help="lockstep: go on without a live agent's reply after this long [s, wall] "
        f"(default: {WorldNodeOptions().lockstep_timeout:g})",
    )
    p.add_argument(
        "--real-time-factor",
        type=float,
        default=None,
        metavar="X",
        help="lockstep: run at most X times real time (1: real time while every agent answers "
        "within a period, slower at the pace of the slowest answer, bounded by --lockstep-timeout) "
        "(default: as fast as the agents answer)",
    )
    p.add_argument(
        "--answer-wait",
        type=float,
        default=WorldNodeOptions().answer_wait,
        metavar="S",
        help="real time: before flying a period, wait up to S seconds [wall] for the controls "
        "answering the measurement before that have not come, so that no vehicle "
        "flies on a control more than a period old and the world runs at the pace of the "
        "slowest answer; 0: no wait (default: %(default)s)",
    )
    p.add_argument(
        "--radio-delivery",
        choices=[d.value for d in RadioDelivery],
        default=WorldNodeOptions().radio_delivery.value,
        help="period: the states of each measurement period with the receivers' next "
        "measurements, one message per agent per period (lockstep always delivers so); "
        "immediate: relay each state as it comes, one message per state heard (up to a "
        "period less latency, N - 1 times the messages) (default: %(default)s)",
    )
    add_rt_priority_argument(p)
    p.add_argument("--log-level", default="INFO", help="logging level")
    add_network_arguments(p)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        check_agents(args.agents)
        net = options_from_args(args)
        config = WorldConfig(
            agents=args.agents,
            layout=Layout(args.layout),
            seed=args.seed,
            physics_rate=args.physics_rate,
            failsafe_timeout=args.failsafe_timeout,
            radio=RadioParams(rho_comm=args.rho_comm, loss=args.loss, latency=args.latency),
            vehicle=fleet_profiles(args.vehicle, args.agents),
        )
        clock = ClockMode(args.clock)
        lockstep_timeout: float | None = getattr(args, "lockstep_timeout", None)
        if clock is not ClockMode.LOCKSTEP:
            for flag, given in (
                ("--real-time-factor", args.real_time_factor),
                ("--lockstep-timeout", lockstep_timeout),
            ):
                if given is not None:
                    raise ValueError(
                        f"{flag} needs --clock lockstep (the real-time clock paces the physics to the wall)"
                    )
        options = WorldNodeOptions(
            measure_rate=args.measure_rate,
            truth_rate=args.truth_rate,
            clock=clock,
            lockstep_timeout=WorldNodeOptions().lockstep_timeout
            if lockstep_timeout is None
            else lockstep_timeout,
            real_time_factor=args.real_time_factor,
            radio_delivery=RadioDelivery(args.radio_delivery),
            rt_priority=args.rt_priority,
            answer_wait=args.answer_wait,
        )
        check_measure_rate(options.measure_rate, config.physics_rate)
        check_failsafe(config.failsafe_timeout, options.measure_rate)
        RealtimePriority(args.rt_priority).check()
    except (ValueError, RealtimeError) as exc:
        parser.error(str(exc))
    log = setup_logging("world", args.log_level)
    log.info("vehicles: %s", fleet_summary(config.profiles))
    stop = threading.Event()
    install_stop_handlers(stop)
    with open_session(net) as session:
        return WorldNode(session, Keys(net.swarm), World(config), options).run(stop)


if __name__ == "__main__":
    sys.exit(main())
