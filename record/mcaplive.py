"""``operator record``: one more zenoh observer that writes a live swarm to an MCAP file;
``operator export``: a recorded run's flight.json.gz as one.

The recorder subscribes to what it writes and nothing else: the world's truth, the
agents' states and the two commands (not the measurements, the controls or the
radio's traffic, which are most of a swarm's messages). Zenoh's callbacks only queue
each sample's bytes; a thread of the recorder's own decodes them
(common/messages.py), maps them (record/mcap.py) and writes, so the session's
threads never wait for the file. The whole recorder, zenoh's threads included, runs
under SCHED_IDLE on Linux unless told otherwise: on the CPU the swarm leaves idle, so
that recording delays no control tick; on a saturated machine it misses states
instead, and says how many (gaps in each agent's state times). Every agent state is
written, with its velocity; log times are the world's (docs/recording.md).
"""

from __future__ import annotations

import argparse
import logging
import math
import queue
import sys
import threading
import time
from collections.abc import Callable
from enum import Enum
from pathlib import Path

import zenoh

from uavswarm.common import messages as msg
from uavswarm.common.keys import KeyExprError, Keys
from uavswarm.common.runtime import RejectCounter, install_stop_handlers, run_when_idle
from uavswarm.common.session import NetworkOptions, open_session
from uavswarm.operator.args import ArgumentError
from uavswarm.record.flightlog import FlightLog, FlightLogError, StateRow, TruthRow, find
from uavswarm.record.mcap import McapFile, RosMapping, event, formation_fields, write_flight

LOG = logging.getLogger("operator")


class Kind(Enum):
    """What a queued sample is, by the subscription that heard it."""

    TRUTH = "truth"
    STATE = "state"
    FORMATION = "formation"
    FAULT = "fault"


class SwarmRecorder:
    """Decodes the samples heard, maps them to ROS 2 messages and writes them to ``out``.

    Runs on the recorder's thread; knows nothing of zenoh but the keys. Commands carry no
    time: they are logged at the newest world time heard (0 before any)."""

    def __init__(self, keys: Keys, out: McapFile) -> None:
        self.keys = keys
        self.out = out
        self.mapping = RosMapping()
        self.rejects = RejectCounter(LOG)
        self.now = 0.0
        """The newest time of a truth or a state heard [s, world]."""
        self._last_t: dict[int, float] = {}
        self._period: dict[int, float] = {}
        """Per agent: the shortest interval seen between its states [s]."""
        self.missed = 0
        """States not heard, estimated from the gaps in each agent's state times."""

    def handle(self, kind: Kind, key: str, raw: bytes) -> None:
        try:
            if kind is Kind.TRUTH:
                self._truth(raw)
            elif kind is Kind.STATE:
                self._state(key, raw)
            elif kind is Kind.FORMATION:
                self._formation(raw)
            else:
                self._fault(raw)
        except (msg.MessageError, KeyExprError) as exc:
            self.rejects.reject(key, str(exc))
        except ValueError as exc:  # a time a log cannot hold (negative, or past 2^31 s)
            self.rejects.reject(key, f"not recordable: {exc}")

    def _truth(self, raw: bytes) -> None:
        truth = msg.decode_truth(raw)
        row = TruthRow(truth.t, tuple((v.id, *v.pos, v.status.value) for v in truth.vehicles), truth.links)
        self.out.write_all(self.mapping.truth(row))
        self.now = max(self.now, truth.t)

    def _state(self, key: str, raw: bytes) -> None:
        sender = self.keys.id_in(key, "agent")
        s = msg.decode_agent_state(raw)
        msg.check_sender(s.id, sender)
        row = StateRow(s.t, s.id, s.phase, s.mode.value, s.pos, s.ref, s.epoch)
        messages = self.mapping.state(row, s.vel)
        self._count_gap(s.id, s.t)  # only for a state recorded: a rejected one changes nothing
        self.out.write_all(messages)
        if s.command is not None:
            # A command the recorder did not hear (it started later) is drawn as applied.
            self.out.write_all(self.mapping.formation(s.t, s.command.formation, s.command.epoch))
        self.now = max(self.now, s.t)

    def _count_gap(self, sender: int, t: float) -> None:
        last = self._last_t.get(sender)
        self._last_t[sender] = t
        if last is None or t <= last:
            return
        dt = t - last
        period = min(self._period.get(sender, dt), dt)
        self._period[sender] = period
        if dt > 1.5 * period and (gaps := dt / period) < math.inf:
            self.missed += round(gaps) - 1

    def _formation(self, raw: bytes) -> None:
        cmd = msg.decode_formation_command(raw)
        f = cmd.formation
        text = f"formation {f.shape.value} R={f.radius:g} (epoch {cmd.epoch})"
        self.out.write(event(self.now, "formation", text, **formation_fields(f, cmd.epoch)))
        self.out.write_all(self.mapping.formation(self.now, f, cmd.epoch))

    def _fault(self, raw: bytes) -> None:
        fault = msg.decode_fault_command(raw)
        text = f"UAV {fault.id}: {fault.action.value}"
        self.out.write(event(self.now, "fault", text, action=fault.action.value, id=fault.id))


class LiveRecorder:
    """The zenoh side: the subscriptions, the queue and the thread. Use as a context manager;
    on leaving, what was queued is written before it returns. A file that cannot be
    written sets ``error`` and ``stop``."""

    def __init__(self, session: zenoh.Session, keys: Keys, out: McapFile, stop: threading.Event) -> None:
        self.session = session
        self.recorder = SwarmRecorder(keys, out)
        self.stop = stop
        self.error: OSError | None = None
        self._queue: queue.SimpleQueue[tuple[Kind, str, bytes] | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._drain, name="mcap-writer", daemon=True)
        self._handles: list[object] = []
        self.idle = False
        """Whether the writing thread runs under SCHED_IDLE (``run_when_idle``)."""
        self._unforeseen = False
        """Whether a message no check foresaw has been logged with its traceback."""

    def _queued(self, kind: Kind) -> Callable[[zenoh.Sample], None]:
        put = self._queue.put

        def callback(sample: zenoh.Sample) -> None:
            put((kind, str(sample.key_expr), sample.payload.to_bytes()))

        return callback

    def __enter__(self) -> LiveRecorder:
        self._thread.start()
        s, k = self.session, self.recorder.keys
        self._handles = [
            s.declare_subscriber(k.truth, self._queued(Kind.TRUTH)),
            s.declare_subscriber(k.agent_state_any, self._queued(Kind.STATE)),
            s.declare_subscriber(k.formation_command, self._queued(Kind.FORMATION)),
            s.declare_subscriber(k.fault_command, self._queued(Kind.FAULT)),
            s.liveliness().declare_token(k.alive_observer(str(s.zid()))),
        ]
        return self

    def __exit__(self, *exc: object) -> None:
        for h in self._handles:
            h.undeclare()  # type: ignore[attr-defined]
        self._handles = []
        self._queue.put(None)
        self._thread.join()

    def _drain(self) -> None:
        # Decoding, mapping and writing is most of the recorder's CPU: under SCHED_IDLE
        # (even when the rest of the recorder is not) it delays no control tick; on a
        # saturated machine the queue grows instead, and is written out at the end.
        self.idle = run_when_idle()
        while (item := self._queue.get()) is not None:
            if self.error is not None:
                continue
            try:
                self.recorder.handle(*item)
            except OSError as exc:
                self.error = exc
                self.stop.set()
            except Exception as exc:  # a message no check foresaw: counted, and the writing goes on
                if not self._unforeseen:
                    self._unforeseen = True  # its traceback once; the counter logs the rest
                    LOG.exception("message on %s not recorded", item[1])
                self.recorder.rejects.reject(item[1], f"not recordable: {exc!r}")


def _err(command: str, text: str) -> None:
    print(f"operator {command}: {text}", file=sys.stderr)


def _summary(path: Path, out: McapFile) -> str:
    span = "no message" if out.span is None else f"t = {out.span[0]:.2f} .. {out.span[1]:.2f} s"
    return (
        f"{path}: {sum(out.counts.values())} messages on {len(out.counts)} topics, {span}, "
        f"{path.stat().st_size} bytes"
    )


def record(args: argparse.Namespace, net: NetworkOptions) -> int:
    """Record the swarm until Ctrl-C (SIGINT or SIGTERM) or ``args.duration`` [s, wall]."""
    if args.duration is not None and not args.duration > 0.0:
        raise ArgumentError(f"--duration must be > 0 s, got {args.duration}")
    path = Path(args.mcap)
    try:
        stream = path.open("wb")
    except OSError as exc:
        _err("record", f"cannot write {path}: {exc.strerror or exc}")
        return 2
    stop = threading.Event()
    install_stop_handlers(stop)
    # Before the session: the threads zenoh starts inherit the policy.
    idle = not args.normal_priority and run_when_idle()
    deadline = None if args.duration is None else time.monotonic() + args.duration
    try:
        with stream, McapFile(stream, metadata={"swarm": net.swarm}) as out:
            with open_session(net) as session, LiveRecorder(session, Keys(net.swarm), out, stop) as live:
                print(
                    f"recording swarm {net.swarm!r} to {path}{' under SCHED_IDLE' if idle else ''}; "
                    "Ctrl-C to stop",
                    file=sys.stderr,
                    flush=True,
                )
                while not stop.wait(0.2):
                    if deadline is not None and time.monotonic() >= deadline:
                        break
            if live.error is not None:
                raise live.error
    except OSError as exc:
        _err("record", f"writing {path} failed: {exc.strerror or exc}")
        return 1
    missed = live.recorder.missed
    print(_summary(path, out) + f"; {missed} agent states missed", file=sys.stderr)
    return 0


def export(args: argparse.Namespace) -> int:
    """The flight log of run ``args.run`` as the MCAP file ``args.mcap``."""
    try:
        source = find(Path(args.run))
        flight = FlightLog.load(source)
    except FlightLogError as exc:
        _err("export", str(exc))
        return 2
    path = Path(args.mcap)
    try:
        out = write_flight(flight, path)
    except OSError as exc:
        _err("export", f"cannot write {path}: {exc.strerror or exc}")
        return 2
    except ValueError as exc:  # a time the log cannot hold (not a number)
        _err("export", f"{source}: malformed flight log ({exc})")
        return 2
    print(_summary(path, out))
    return 0
