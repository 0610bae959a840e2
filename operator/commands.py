"""The operator's subcommands; operator/cli.py parses, this module acts."""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import threading
from pathlib import Path
from typing import Any

from uavswarm.common.keys import Keys
from uavswarm.common.runtime import StopSignal, install_stop_handlers, setup_logging
from uavswarm.common.session import NetworkOptions, open_session, options_from_args
from uavswarm.core.formation import Formation, Shape, expected_spacing
from uavswarm.core.metrics import spacing
from uavswarm.core.types import AgentMode, FaultAction, FaultCommand, VehicleStatus
from uavswarm.operator.args import ArgumentError, check_formation_args
from uavswarm.operator.observer import EpochsExhaustedError, SwarmObserver
from uavswarm.operator.rundir import (
    FLIGHT_LOG,
    FLIGHT_MCAP,
    REPORT_JSON,
    REPORT_TXT,
    RERUN,
    prepare_run_dir,
)
from uavswarm.operator.scenario import SCENARIOS, ScenarioParams, WorldStalledError, run_scenario
from uavswarm.operator.timing import render as render_timing
from uavswarm.operator.timing import swarm_timing
from uavswarm.operator.verdict import RunReport
from uavswarm.record.flightlog import FlightLog

LOG = logging.getLogger("operator")

STATUS_DIAGNOSTICS_WAIT = 2.5
"""How long ``status`` waits for the processes' diagnostics [s]: each publishes them once
a second, and the world's pace is between two of its own."""


def dispatch(args: argparse.Namespace) -> int:
    setup_logging("operator", args.log_level)
    try:
        net = options_from_args(args)
    except ValueError as exc:
        raise ArgumentError(str(exc)) from None
    handler = {
        "set-formation": set_formation,
        "status": status,
        "scenario": scenario,
        "up": _up,
        "fail": fault,
        "recover": fault,
        "watch": _watch,
        "record": _record,
        "bench": _bench,
    }[args.command]
    return handler(args, net)


def _formation(args: argparse.Namespace) -> Formation:
    shape = Shape(args.shape)
    check_formation_args(
        args.radius, args.target, args.altitude, args.alpha, shape, tuple(args.safe_altitude)
    )
    alpha = args.alpha
    if alpha is None:
        alpha = 3 * math.pi / 2 if shape is Shape.SECTOR else 0.0
    return Formation(
        shape=shape, radius=args.radius, alpha=alpha, target=tuple(args.target), altitude=args.altitude
    )


def _scenario_params(args: argparse.Namespace) -> ScenarioParams:
    safe = tuple(args.safe_altitude)
    check_formation_args(args.radius, args.target, args.altitude, args.line_alpha, Shape.LINE, safe)
    check_formation_args(args.radius, args.target, args.altitude, args.sector_alpha, Shape.SECTOR, safe)
    try:
        return ScenarioParams(
            radius=args.radius,
            altitude=args.altitude,
            target=tuple(args.target),
            line_alpha=args.line_alpha,
            sector_alpha=args.sector_alpha,
            start=args.start,
            hold=args.hold,
        )
    except ValueError as exc:
        raise ArgumentError(str(exc)) from None


def _err(text: str) -> None:
    print(f"operator: {text}", file=sys.stderr)


def set_formation(args: argparse.Namespace, net: NetworkOptions) -> int:
    formation = _formation(args)
    with open_session(net) as session, SwarmObserver(session, Keys(net.swarm)) as obs:
        if not obs.wait_until(lambda o: bool(o.alive_agents), args.wait):
            _err(f"no live agent in swarm {net.swarm!r} after {args.wait:.1f} s; nothing was sent")
            return 1
        # Hear every live agent, so that the new epoch is newer than any applied.
        n = len(obs.discover(timeout=args.wait))
        try:
            cmd = obs.command(formation)
        except EpochsExhaustedError as exc:
            _err(str(exc))
            return 1
        applied = obs.wait_until(lambda o: o.applied_by(cmd.epoch) >= o.alive_agents, 3.0)
        ids = sorted(obs.applied_by(cmd.epoch))
        lam = expected_spacing(formation, n) if n >= 2 else math.nan
        print(
            f"epoch {cmd.epoch}: {formation.shape.value} R={formation.radius:g} m "
            f"alpha={formation.alpha:.4g} rad "
            f"target=({formation.target[0]:g}, {formation.target[1]:g}) altitude={formation.altitude:g} m; "
            f"lambda for N={n}: {lam:.3f} m; applied by {len(ids)}/{n} agents {ids}"
        )
        if not ids:  # e.g. the router's access control refused this user's put
            _err(f"no agent reported epoch {cmd.epoch} in 3 s: the command was not applied")
            return 1
        if not applied:
            _err(
                f"warning: agents {sorted(obs.alive_agents - set(ids))} "
                f"did not report epoch {cmd.epoch} in 3 s"
            )
    return 0


def fault(args: argparse.Namespace, net: NetworkOptions) -> int:
    action = FaultAction(args.command)
    with open_session(net) as session, SwarmObserver(session, Keys(net.swarm)) as obs:
        if not obs.wait_until(lambda o: o.world_alive and o.truth is not None, args.wait):
            _err(f"no world in swarm {net.swarm!r} after {args.wait:.1f} s; nothing was sent")
            return 1
        if obs.vehicle_status(args.id) is None:
            _err(f"the world has no vehicle {args.id}; nothing was sent")
            return 2
        obs.fault(FaultCommand(action=action, id=args.id))
        failed = VehicleStatus.FAILED
        done = obs.wait_until(
            lambda o: (o.vehicle_status(args.id) is failed) == (action is FaultAction.FAIL), 3.0
        )
        status_now = obs.vehicle_status(args.id)
    if not done:
        _err(f"vehicle {args.id} still {status_now.value if status_now else 'unknown'} after 3 s")
        return 1
    print(f"vehicle {args.id}: {action.value} applied, status {status_now.value if status_now else '?'}")
    return 0


def _status_table(obs: SwarmObserver) -> dict[str, Any]:
    states = obs.live_states()
    with obs._cond:
        diags = dict(obs.diagnostics)
        worlds = list(obs.world_diagnostics)
    agents = []
    for i in sorted(states):
        s = states[i]
        diag = diags.get(("agent", i))
        agents.append(
            {
                "id": i,
                "mode": s.mode.value,
                "pos": [round(c, 3) for c in s.pos],
                "phase": round(s.phase, 4),
                "epoch": s.epoch,
                "neighbours": list(s.neighbours),
                # z - z_ref: what the agent's altitude loop has not corrected [m].
                "altitude_error": round(s.pos[2] - s.ref[2], 3),
                "vehicle": diag.vehicle if diag is not None else None,
                "fault": diag.fault if diag is not None else None,
            }
        )
    in_formation = [s for s in states.values() if s.mode is AgentMode.IN_FORMATION and s.command is not None]
    formation: dict[str, Any] | None = None
    if len(in_formation) >= 2:
        newest = max(in_formation, key=lambda s: s.epoch).command
        assert newest is not None
        sp = spacing(newest.formation, [(s.pos[0], s.pos[1]) for s in in_formation])
        formation = {
            "epoch": newest.epoch,
            "shape": newest.formation.shape.value,
            "agents": len(in_formation),
            "lambda": round(sp.expected, 4),
            "adjacent_distances": [round(d, 4) for d in sp.distances],
            "max_spacing_error": round(sp.max_error, 4),
            "max_altitude_error": round(
                max(abs(s.pos[2] - newest.formation.altitude) for s in in_formation), 3
            ),
        }
    dropped = {
        f"{role} {pid}" if role == "agent" else role: {
            "total": sum(n for _, n in d.rejected),
            "by_key": dict(d.rejected),
            "late_ticks": d.late_ticks,
        }
        for (role, pid), d in sorted(diags.items())
    }
    return {
        "swarm": obs.keys.swarm,
        "world": obs.world_alive,
        "alive": sorted(obs.alive_agents),
        "agents": agents,
        "formation": formation,
        "dropped": dropped,
        "timing": swarm_timing(
            {i: diags[("agent", i)] for i in sorted(obs.alive_agents) if ("agent", i) in diags},
            worlds if obs.world_alive else [],
        ),
    }


def status(args: argparse.Namespace, net: NetworkOptions) -> int:
    with open_session(net) as session, SwarmObserver(session, Keys(net.swarm)) as obs:
        if obs.wait_until(lambda o: bool(o.alive_agents), args.wait):
            obs.discover(timeout=args.wait)

        def counted(o: SwarmObserver) -> bool:
            # Every process publishes its diagnostics once a second: wait for them all, and
            # for the world's second, between which is its pace.
            return all(("agent", i) in o.diagnostics for i in o.alive_agents) and (
                not o.world_alive or len(o.world_diagnostics) == 2
            )

        obs.wait_until(counted, STATUS_DIAGNOSTICS_WAIT)
        table = _status_table(obs)
    if args.json:
        print(json.dumps(table, indent=2))
        return 0
    print(
        f"swarm {table['swarm']}: world {'up' if table['world'] else 'not seen'}, "
        f"agents alive {table['alive']}"
    )
    print(
        f"{'id':>3} {'mode':<13}{'x':>8}{'y':>8}{'z':>7}{'z-ref':>7}{'phase':>9}{'epoch':>18}  "
        f"{'vehicle':<10} neighbours"
    )
    for a in table["agents"]:
        x, y, z = a["pos"]
        print(
            f"{a['id']:>3} {a['mode']:<13}{x:>8.3f}{y:>8.3f}{z:>7.3f}{a['altitude_error']:>7.3f}"
            f"{a['phase']:>9.3f}{a['epoch']:>18}  {a['vehicle'] or '?':<10} {a['neighbours']}"
        )
    f = table["formation"]
    if f is None:
        print("formation: none (fewer than two agents in formation)")
    else:
        print(
            f"formation: {f['shape']} (epoch {f['epoch']}), N={f['agents']}, lambda {f['lambda']:.3f} m, "
            f"adjacent {f['adjacent_distances']}, max error {100 * f['max_spacing_error']:.1f} %, "
            f"altitude error max {100 * f['max_altitude_error']:.1f} cm"
        )
    print(render_timing(table["timing"]))
    for a in table["agents"]:
        if a["fault"]:
            print(f"FAULT agent {a['id']}: {a['fault']}")
    dropped = table["dropped"]
    if dropped:
        parts = [f"{who} {d['total']}" for who, d in dropped.items()]
        print("messages dropped (malformed, out of range, wrong sender): " + ", ".join(parts))
        for who, d in dropped.items():
            if d["total"]:
                worst = sorted(d["by_key"].items(), key=lambda kv: -kv[1])[:3]
                print(f"  {who}: " + ", ".join(f"{k} {n}" for k, n in worst))
    return 0


def _print_report(report: RunReport, as_json: bool) -> None:
    if as_json:
        print(json.dumps(report.to_json(), indent=2, default=str))
        print(report.render(), file=sys.stderr)  # the verdict for whoever reads the log
    else:
        print(report.render())


WORLD_DISCOVERY = 2.0
"""How long ``scenario`` looks for a world once the agents are alive [s]; none: real vehicles."""


def scenario(args: argparse.Namespace, net: NetworkOptions) -> int:
    if args.agents is not None and args.agents < 1:
        raise ArgumentError(f"--agents must be >= 1, got {args.agents}")
    sc = SCENARIOS[args.name](_scenario_params(args))
    out = prepare_run_dir(Path(args.out)) if args.out else None  # before anything is flown
    stop = threading.Event()
    signalled = install_stop_handlers(stop)
    with open_session(net) as session, SwarmObserver(session, Keys(net.swarm)) as obs:
        want = args.agents
        # A signal ends the waits at once, not when they time out.
        ok = obs.wait_until(lambda o: len(o.alive_agents) >= (want or 1) or stop.is_set(), 30.0)
        if not ok:
            _err(f"no {want or 1} live agents in swarm {net.swarm!r} after 30 s")
            return 1
        # On the world's time when there is one (a simulated swarm), else the wall clock.
        # Liveliness tokens arrive one by one: the agents' may come before the world's.
        world = obs.wait_until(lambda o: o.world_alive or stop.is_set(), WORLD_DISCOVERY)
        if stop.is_set():
            _err(f"stopped by {signalled.name} before the scenario started; nothing was sent")
            return signalled.exit_status
        sim_clock = args.clock == "lockstep" or world
        try:
            report, flight = run_scenario(obs, sc, stop, sim_clock=sim_clock)
        except WorldStalledError as exc:
            _err(str(exc))
            return 1
    _print_report(report, args.json)
    if out is not None and not _save_run(out, report, flight):
        return 1
    if report.interrupted:
        return _incomplete(report, signalled, out)
    return 0 if report.passed else 1


def _incomplete(report: RunReport, signalled: StopSignal, out: Path | str | None) -> int:
    """The line that says an interrupted or stalled scenario's report is not a complete
    run's, and the exit status: 128 + the signal's number, or 1 when the world's time stopped."""
    marked = "interrupted" if report.stalled is None else "stalled"
    saved = f"; what was flown is saved in {out}/, marked {marked}" if out else ""
    if report.stalled is not None:
        _err(f"scenario stalled ({report.stalled}): not a complete run{saved}")
        return 1
    _err(f"scenario interrupted by {signalled.name}: not a complete run{saved}")
    return signalled.exit_status


def _bench(args: argparse.Namespace, net: NetworkOptions) -> int:
    from uavswarm.lab.benchcli import bench

    return bench(args, net)


def _watch(args: argparse.Namespace, net: NetworkOptions) -> int:
    from uavswarm.record.watch import watch

    return watch(args, net)


def _up(args: argparse.Namespace, net: NetworkOptions) -> int:
    from uavswarm.operator.up import up  # it uses this module's helpers

    return up(args, net)


def _record(args: argparse.Namespace, net: NetworkOptions) -> int:
    try:
        from uavswarm.record.mcaplive import record
    except ImportError as exc:
        _err(f"record needs mcap: pip install -e '.[viz]' ({exc})")
        return 1
    return record(args, net)


def _save_mcap(flight: FlightLog, path: Path) -> None:
    try:
        from uavswarm.record.mcap import write_flight
    except ImportError:  # pragma: no cover - the viz extra is not installed
        print(f"install '.[viz]' for {path.name}", file=sys.stderr)
        return
    try:
        write_flight(flight, path)
    except OSError as exc:
        _err(f"could not write {path}: {exc.strerror or exc}")


def _save_run(out: Path, report: RunReport, flight: FlightLog) -> bool:
    """REPORT_JSON, REPORT_TXT, FLIGHT_LOG and, with the viz extra installed, FLIGHT_MCAP
    and RERUN (operator/rundir.py); False, said in one line, when they cannot be written
    (the directory was checked before the run: a full disk, a directory removed meanwhile)."""
    try:
        _write_run(out, report, flight)
    except OSError as exc:
        _err(f"the run could not be saved in {out}/: {exc}")
        return False
    return True


def _write_run(out: Path, report: RunReport, flight: FlightLog) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / REPORT_JSON).write_text(json.dumps(report.to_json(), indent=2, default=str))
    (out / REPORT_TXT).write_text(report.render() + "\n")
    flight.save(out / FLIGHT_LOG)
    _save_mcap(flight, out / FLIGHT_MCAP)
    try:
        from uavswarm.record.rerun import write_rrd
    except ImportError:  # pragma: no cover - the viz extra is not installed
        print(f"flight log in {out}/{FLIGHT_LOG} (install '.[viz]' for {RERUN})", file=sys.stderr)
        return
    write_rrd(flight, out / RERUN)
