"""``operator up``: a world and N agent processes started here, optionally a scenario
played against them, the run's report, flight log and recordings written."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import threading
from pathlib import Path

import zenoh

from uavswarm.agent.lawspec import LawSpecError, load_law, parse_parameters
from uavswarm.common.clock import ClockMode
from uavswarm.common.keys import Keys
from uavswarm.common.runtime import RealtimeError, RealtimePriority, StopSignal, install_stop_handlers
from uavswarm.common.session import NetworkOptions, as_peer, network_given, open_session, resolved
from uavswarm.core.vehicles import PROFILES, ProfileError, fleet_profiles, fleet_specs
from uavswarm.operator.args import ArgumentError
from uavswarm.operator.commands import (
    _err,
    _incomplete,
    _print_report,
    _save_run,
    _scenario_params,
    _status_table,
)
from uavswarm.operator.inuse import SwarmRunningError, refuse_running
from uavswarm.operator.launcher import LocalRouter, LocalSwarm, default_topology, tuning_args
from uavswarm.operator.observer import SwarmObserver
from uavswarm.operator.rundir import PROCESSES, default_run_dir, prepare_run_dir
from uavswarm.operator.scenario import SCENARIOS, WorldStalledError, run_scenario
from uavswarm.operator.timing import Hint, brief
from uavswarm.operator.verdict import RunReport
from uavswarm.record.flightlog import FlightLog
from uavswarm.world.options import WorldNodeOptions, check_agents


def topology(args: argparse.Namespace, net: NetworkOptions) -> str:
    """``mesh`` or ``router``: ``--topology`` if given, else ``router`` from ROUTER_FROM
    agents when no zenoh network option (``--mode``, ``--connect``, ``--listen``,
    ``--config`` or $ZENOH_CONFIG, ``--no-multicast``, ``--user``) is given (the user's
    own network wins) and no router listens on this machine's 127.0.0.1:7447 (every
    process is then that router's client, ``mesh`` here: none of up's own is started)."""
    if args.topology == "router" and network_given(net):
        raise ArgumentError("--topology router starts its own router: give no zenoh network options with it")
    if args.topology is not None:
        return str(args.topology)
    return default_topology(args.agents, net)


def _up_vehicles(args: argparse.Namespace) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Each agent's profile and the world's --vehicle values, every file read and checked
    here first (a bad one stops ``up`` before any process starts), paths made absolute."""

    def absolute(spec: str) -> str:
        return spec if spec in PROFILES else str(Path(spec).resolve())

    try:
        agents = tuple(absolute(s) for s in fleet_specs(args.vehicle, args.agents))
        world_specs = args.world_vehicle or args.vehicle
        flag = "--world-vehicle" if args.world_vehicle else "--vehicle"
        world = tuple(absolute(s) for s in fleet_specs(world_specs, args.agents, flag))
        fleet_profiles(agents, args.agents)
        fleet_profiles(world, args.agents)
    except ProfileError as exc:
        raise ArgumentError(str(exc)) from None
    return agents, tuple(f"{i}={s}" for i, s in enumerate(world, start=1))


def _process_args(args: argparse.Namespace) -> tuple[list[str], list[str], tuple[str, ...]]:
    """The world's, every agent's and each agent's own arguments, all checked before
    any process starts (a bad --law or --rt-priority fails here)."""
    try:
        check_agents(args.agents)
    except ValueError as exc:
        raise ArgumentError(str(exc)) from None
    if not (math.isfinite(args.ready_timeout) and args.ready_timeout > 0.0):
        raise ArgumentError(f"--ready-timeout must be > 0 s, got {args.ready_timeout}")
    try:
        tuned_world, tuned_agent = tuning_args(args.radio_delivery, args.rt_priority, args.scheduling)
        RealtimePriority(args.rt_priority).check()
    except (ValueError, RealtimeError) as exc:
        raise ArgumentError(str(exc)) from None
    try:
        law = load_law(args.law) if args.law else None
        if law is not None:
            parse_parameters(law, args.law_param)
        elif args.law_param:
            raise LawSpecError("--law-param needs --law")
    except LawSpecError as exc:
        raise ArgumentError(str(exc)) from None
    if args.real_time_factor is not None:
        if args.clock != "lockstep":
            raise ArgumentError("--real-time-factor needs --clock lockstep")
        try:  # the world's own check, before any process starts
            WorldNodeOptions(clock=ClockMode.LOCKSTEP, real_time_factor=args.real_time_factor)
        except ValueError as exc:
            raise ArgumentError(f"--real-time-factor: {exc}") from None
        tuned_world = [*tuned_world, f"--real-time-factor={args.real_time_factor}"]
    if args.answer_wait is not None:
        if args.clock != "realtime":
            raise ArgumentError("--answer-wait is for --clock realtime")
        try:
            WorldNodeOptions(answer_wait=args.answer_wait)
        except ValueError as exc:
            raise ArgumentError(f"--answer-wait: {exc}") from None
        tuned_world = [*tuned_world, f"--answer-wait={args.answer_wait}"]
    world_args = ["--layout", args.layout, "--seed", str(args.seed), "--clock", args.clock, *tuned_world]
    law_args = [*(["--law", args.law] if args.law else []), *(f"--law-param={p}" for p in args.law_param)]
    agent_args = [*law_args, "--clock", args.clock, *tuned_agent]
    agent_vehicles, world_vehicles = _up_vehicles(args)
    world_args += [f"--vehicle={v}" for v in world_vehicles]
    return world_args, agent_args, agent_vehicles


def _watch(obs: SwarmObserver, swarm: LocalSwarm, stop: threading.Event) -> None:
    """Print the swarm's state every 2 s until Ctrl-C or a process crashes."""
    print("running; Ctrl-C lands the agents and stops", file=sys.stderr)
    hint = Hint()
    while not stop.wait(2.0):
        t = _status_table(obs)
        f = t["formation"]
        extra = "" if f is None else f", {f['shape']} max spacing error {100 * f['max_spacing_error']:.1f} %"
        if keeping := brief(t["timing"]):
            extra += f"; {keeping}"
        print(f"agents alive {t['alive']}{extra}", file=sys.stderr, flush=True)
        if said := hint.after(t["timing"], swarm.agents):
            print(said, file=sys.stderr, flush=True)
        if swarm.crashed():
            return


def _unused_swarm(stack: contextlib.ExitStack, net: NetworkOptions, keep: bool) -> zenoh.Session | None:
    """A session on ``net`` that has found no world or agent of ``net``'s swarm answering
    (SwarmRunningError if it did: operator/inuse.py), left open on ``stack`` when ``keep``
    (the mesh's: the observer's then), else closed."""
    if keep:
        session = stack.enter_context(open_session(net))
        refuse_running(session, Keys(net.swarm))
        return session
    with open_session(net) as probe:
        refuse_running(probe, Keys(net.swarm))
    return None


def _start_router(
    stack: contextlib.ExitStack, net: NetworkOptions, out: Path, stop: threading.Event, signalled: StopSignal
) -> tuple[NetworkOptions, LocalRouter] | int:
    """The router started on ``stack`` and ``net`` as its client; else the exit status, said in one line."""
    try:
        router = stack.enter_context(LocalRouter(out, stop=stop))
    except (RuntimeError, OSError) as exc:
        if stop.is_set():  # the router's wait ended by a signal; it is stopped
            _err(f"stopped by {signalled.name} while the router started")
            return signalled.exit_status
        _err(str(exc))
        return 1
    print(f"every process a client of the router on {router.endpoint}", file=sys.stderr)
    return router.client_options(net), router


def up(args: argparse.Namespace, net: NetworkOptions) -> int:
    world_args, agent_args, agent_vehicles = _process_args(args)
    if args.topology == "mesh":
        net = as_peer(net)  # the mesh asked for, whatever router listens on this machine
    through_router = topology(args, net) == "router"
    if not through_router and (local := resolved(net)) is not net:
        # Every process is given the router found, so that the swarm's network is decided
        # once here, not by each process as it starts.
        print(f"every process a client of the router on {local.connect[0]}, found listening", file=sys.stderr)
        net = local
    sc = SCENARIOS[args.scenario](_scenario_params(args)) if args.scenario else None
    code = 0
    report: RunReport | None = None
    flight: FlightLog | None = None
    with contextlib.ExitStack() as stack:
        # Before the run's directory is made or cleared: a refused start touches no run's files.
        try:
            session = _unused_swarm(stack, net, keep=not through_router)
        except SwarmRunningError as exc:
            _err(str(exc))
            return 2
        out = prepare_run_dir(Path(args.out)) if args.out else default_run_dir()
        stop = threading.Event()
        signalled = install_stop_handlers(stop)
        router = None
        if session is None:
            started = _start_router(stack, net, out, stop, signalled)
            if isinstance(started, int):
                return started
            net, router = started
            session = stack.enter_context(open_session(net))
        obs = stack.enter_context(SwarmObserver(session, Keys(net.swarm)))
        swarm = LocalSwarm(
            agents=args.agents,
            net=net,
            out_dir=out,
            world_args=world_args,
            agent_args=agent_args,
            agent_own_args={i + 1: [f"--vehicle={v}"] for i, v in enumerate(agent_vehicles)},
        )
        try:
            swarm.start()
        except OSError as exc:
            # start() has stopped what it started.
            _err(f"could not start the swarm's processes, those started are stopped: {exc}")
            return 1
        try:
            pids = {c.name: c.pid for c in swarm.children}
            if router is not None and router.child is not None:
                pids["router"] = router.child.pid
            (out / PROCESSES).write_text(json.dumps(pids, indent=2))
            print(
                f"started world and {args.agents} agents (swarm {net.swarm}), pids {list(pids.values())}; "
                f"logs in {out}/",
                file=sys.stderr,
            )
            failed = _came_up(obs, swarm, args.agents, args.ready_timeout, stop, signalled)
            if failed is not None:
                return failed
            if sc is not None:
                try:
                    report, flight = run_scenario(obs, sc, stop, sim_clock=True)
                except WorldStalledError as exc:
                    _err(str(exc))
                    print(swarm.tail_logs(), file=sys.stderr)
                    return 1
                _print_report(report, args.json)
                if report.stalled is not None:  # what the processes said before the world's time stopped
                    print(swarm.tail_logs(), file=sys.stderr)
                code = 0 if report.passed else 1
            else:
                _watch(obs, swarm, stop)
            crashed = [c.name for c in swarm.crashed()]
            # The agents land in the world's time: slower than the wall when the world is.
            codes = swarm.stop(clock=lambda: obs.truth.truth.t if obs.truth is not None else 0.0)
        finally:
            swarm.stop()  # nothing left after the stop above; everything on an early return
        if report is not None and flight is not None:
            # After the stop: the recording of a large swarm takes a while to write.
            if not _save_run(out, report, flight):
                code = 1
            elif report.interrupted:
                code = _incomplete(report, signalled, out)
    return _ended(code, crashed, codes, swarm, out)


def _came_up(
    obs: SwarmObserver,
    swarm: LocalSwarm,
    agents: int,
    timeout: float,
    stop: threading.Event,
    signalled: StopSignal,
) -> int | None:
    """None once the world and every agent are alive; else the exit status, said in one line
    (a signal meanwhile ends the wait at once, not at its timeout)."""
    ready = obs.wait_until(
        lambda o: (o.world_alive and len(o.alive_agents) >= agents) or bool(swarm.crashed()) or stop.is_set(),
        timeout,
    )
    if stop.is_set():
        _err(f"stopped by {signalled.name} while the swarm came up; its processes are stopped")
        return signalled.exit_status
    if not ready or swarm.crashed():
        _err(
            f"the swarm did not come up in {timeout:.0f} s "
            f"(world {'up' if obs.world_alive else 'missing'}, agents {sorted(obs.alive_agents)})"
        )
        print(swarm.tail_logs(), file=sys.stderr)
        return 1
    return None


def _ended(code: int, crashed: list[str], codes: dict[str, int], swarm: LocalSwarm, out: Path) -> int:
    """The run's exit status: ``code``, or 1 when a process crashed or exited with an error."""
    if crashed:
        _err(f"processes exited early: {crashed}")
        print(swarm.tail_logs(), file=sys.stderr)
        code = 1
    bad = {k: v for k, v in codes.items() if v != 0}
    if bad:
        _err(f"processes exited with errors: {bad}")
        return 1
    print(f"stopped: all {len(codes)} processes exited 0; logs in {out}/", file=sys.stderr)
    return code
