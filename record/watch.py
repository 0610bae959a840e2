"""``operator watch``: one more zenoh peer that streams the swarm to a rerun viewer,
and ``operator report``: the paper's figures from a recorded run."""

from __future__ import annotations

import argparse
import logging
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

import zenoh

from uavswarm.common import messages as msg
from uavswarm.common.keys import Keys
from uavswarm.common.runtime import install_stop_handlers
from uavswarm.common.session import NetworkOptions, open_session
from uavswarm.operator.args import ArgumentError
from uavswarm.operator.observer import SwarmObserver
from uavswarm.record.flightlog import FlightLog, FlightLogError, PhaseRow, find, state_row, truth_row

if TYPE_CHECKING:
    import rerun as rr

    from uavswarm.record.rerun import Recorder

LOG = logging.getLogger("operator")


class ViewerError(RuntimeError):
    pass


def watch(args: argparse.Namespace, net: NetworkOptions) -> int:
    if args.duration is not None and not args.duration > 0.0:
        raise ArgumentError(f"--duration must be > 0 s, got {args.duration}")
    try:
        from uavswarm.record.rerun import Recorder  # and rerun with it
    except ImportError:
        print("operator watch needs rerun-sdk: pip install -e '.[viz]'", file=sys.stderr)
        return 1
    if not (args.spawn or args.connect_viewer or args.serve_web or args.save):
        print(
            "operator watch: give at least one of --spawn, --connect-viewer, --serve-web, --save",
            file=sys.stderr,
        )
        return 2
    if args.save:
        try:  # rerun opens the file in its own thread and says little of why it cannot
            Path(args.save).touch()
        except OSError as exc:
            raise ArgumentError(f"--save {args.save}: {exc.strerror or exc}") from None
    rec = _recording(args, net)
    _stream(Recorder(rec), args, net)
    rec.flush()
    return 0


def _recording(args: argparse.Namespace, net: NetworkOptions) -> rr.RecordingStream:
    """The recording, sent to the viewers and the file of ``args``."""
    import rerun as rr

    from uavswarm.record.rerun import blueprint

    rec = rr.RecordingStream("uavswarm", recording_id=f"watch-{net.swarm}-{int(time.time())}")
    sinks: list[object] = []
    if args.save:
        sinks.append(rr.FileSink(args.save))
    if args.connect_viewer:
        sinks.append(rr.GrpcSink(args.connect_viewer))
    if args.serve_web:
        sinks.append(rr.GrpcServerSink(bind_ip="127.0.0.1", port=args.grpc_port))
    if sinks:
        rr.set_sinks(*sinks, default_blueprint=blueprint(), recording=rec)  # type: ignore[arg-type]
    if args.spawn:
        rec.spawn(default_blueprint=blueprint())
    if args.serve_web:
        url = f"rerun+http://127.0.0.1:{args.grpc_port}/proxy"
        rr.serve_web_viewer(web_port=args.web_port, open_browser=False, connect_to=url)
        print(f"web viewer on http://127.0.0.1:{args.web_port}/?url={url}", file=sys.stderr, flush=True)
    return rec


def _stream(recorder: Recorder, args: argparse.Namespace, net: NetworkOptions) -> None:
    """Record the swarm as it flies, until Ctrl-C or ``args.duration``."""
    stop = threading.Event()
    install_stop_handlers(stop)
    keys = Keys(net.swarm)
    events: list[tuple[str, bytes]] = []
    lock = threading.Lock()

    def on_command(sample: zenoh.Sample) -> None:
        with lock:
            events.append((str(sample.key_expr), bytes(sample.payload.to_bytes())))

    start = time.monotonic()
    deadline = None if args.duration is None else start + args.duration
    with open_session(net) as session, SwarmObserver(session, keys) as obs:
        subs = [
            session.declare_subscriber(keys.formation_command, on_command),
            session.declare_subscriber(keys.fault_command, on_command),
        ]
        print(f"watching swarm {net.swarm!r}; Ctrl-C to stop", file=sys.stderr, flush=True)
        last_truth_t = None
        while not stop.is_set() and (deadline is None or time.monotonic() < deadline):
            now = time.monotonic() - start
            with lock:
                pending, events[:] = list(events), []
            for key, raw in pending:
                _record_command(recorder, keys, key, raw, now)
            sample = obs.truth
            if sample is not None and sample.truth.t != last_truth_t:
                last_truth_t = sample.truth.t
                recorder.truth(truth_row(sample.received - start, sample.truth))
            states = obs.live_states()
            if recorder.phase is None:
                cmds = [s.command for s in states.values() if s.command is not None]
                if cmds:
                    cmd = max(cmds, key=lambda c: c.epoch)
                    recorder.formation(
                        PhaseRow(now, now, cmd.formation.shape.value, cmd.formation, cmd.epoch)
                    )
            recorder.states(state_row(now, s) for s in states.values())
            stop.wait(0.05)
        for s in subs:
            s.undeclare()


def _record_command(recorder: Recorder, keys: Keys, key: str, raw: bytes, now: float) -> None:
    """A formation or fault command heard at ``now`` [s], as an event (and a formation)."""
    try:
        if key == keys.formation_command:
            cmd = msg.decode_formation_command(raw)
            f = cmd.formation
            recorder.formation(PhaseRow(now, now, f.shape.value, f, cmd.epoch))
            recorder.event(now, f"formation {f.shape.value} R={f.radius:g} (epoch {cmd.epoch})")
        else:
            fault = msg.decode_fault_command(raw)
            recorder.event(now, f"UAV {fault.id}: {fault.action.value}")
    except msg.MessageError as exc:
        recorder.event(now, f"rejected command on {key}: {exc}")


def report(args: argparse.Namespace) -> int:
    from uavswarm.record.figures import make_figures

    try:
        path = find(Path(args.run))
        flight = FlightLog.load(path)
    except FlightLogError as exc:
        print(f"operator report: {exc}", file=sys.stderr)
        return 2
    if args.vehicle is not None and args.vehicle not in flight.ids:
        print(
            f"operator report: no vehicle {args.vehicle} in this run (ids {list(flight.ids)})",
            file=sys.stderr,
        )
        return 2
    out = Path(args.out) if args.out else path.parent / "figures"
    try:
        figs = make_figures(flight, out, vehicle=args.vehicle)
    except OSError as exc:  # a path that cannot be a directory, or written to
        print(f"operator report: cannot write the figures in {out}/: {exc.strerror or exc}", file=sys.stderr)
        return 2
    for p in figs.paths:
        print(p)
    print(out / "summary.md")
    return 0
