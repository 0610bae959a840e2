"""Every message of the protocol: msgpack encoding, decoding and validation.

Nothing else in the project packs or unpacks msgpack.  Encoders map the core's types
(core/types.py, common/diagnostics.py) to the message's Struct in common/wire.py;
decoders check a payload against that Struct, map it back and raise
``MessageError`` (a ValueError) for anything else: larger than MAX_PAYLOAD, not
msgpack, a missing field, a wrong type, a non-finite or absurd number, or what
the core type itself refuses.  Extra map fields are skipped unread, so that the
protocol can grow.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import msgspec
from msgspec import UNSET, Struct

from uavswarm.common import wire
from uavswarm.common.diagnostics import (
    MAX_COST_PARTS,
    MAX_DIAG_KEYS,
    AnswerStats,
    Diagnostics,
    LatencyStats,
    TickStats,
)
from uavswarm.common.wire import MAX_PAYLOAD, MAX_RADIO_BATCH, RADIO_BATCH_BYTES
from uavswarm.core.constants import MAX_POSITION
from uavswarm.core.formation import Formation
from uavswarm.core.types import (
    AgentState,
    ControlInput,
    FaultCommand,
    FormationCommand,
    Truth,
    VehicleMeasurement,
)


class MessageError(ValueError):
    """A payload that is not a valid message of this protocol."""


def _plain_number(obj: Any) -> Any:
    # msgspec encodes exact floats only; a float subclass (numpy.float64) is one too.
    if isinstance(obj, float):
        return float(obj)
    raise TypeError(f"cannot encode {type(obj).__name__} in a message")


# One encoder and one decoder per message for the process: msgspec's are thread-safe,
# and zenoh's callbacks decode on several threads.
_encode = msgspec.msgpack.Encoder(enc_hook=_plain_number).encode


def _formation_struct(cmd: FormationCommand) -> wire.Formation:
    f = cmd.formation
    return wire.Formation(
        epoch=cmd.epoch, shape=f.shape, radius=f.radius, alpha=f.alpha, target=f.target, altitude=f.altitude
    )


def encode_formation_command(cmd: FormationCommand) -> bytes:
    return _encode(_formation_struct(cmd))


def encode_fault_command(c: FaultCommand) -> bytes:
    return _encode(wire.Fault(action=c.action, id=c.id))


def encode_agent_state(s: AgentState, *, sent: float | None = None) -> bytes:
    """``sent`` [s, monotonic], when given, stamps the payload in place of ``s.sent``
    (the publisher stamps each put without copying the state)."""
    sent = s.sent if sent is None else sent
    return _encode(
        wire.State(
            id=s.id,
            t=s.t,
            pos=s.pos,
            vel=s.vel,
            phase=s.phase,
            mode=s.mode,
            epoch=s.epoch,
            ref=s.ref,
            formation=_encoded_command(s.command),
            neighbours=s.neighbours,
            phase_rate=s.phase_rate,
            sent=UNSET if sent is None else sent,
        )
    )


def encode_radio_delivery(states: Sequence[tuple[int, bytes]]) -> bytes:
    """What the world's radio delivers to one agent at once: (sender, state payload) pairs,
    the payloads as the senders put them (the receiver decodes and checks each)."""
    return _encode(wire.RadioDelivery(list(states)))


def radio_batches(states: Sequence[tuple[int, bytes]]) -> list[Sequence[tuple[int, bytes]]]:
    """``states`` cut into consecutive batches that each fit one message (at most
    MAX_RADIO_BATCH states of at most RADIO_BATCH_BYTES in all; states are at most
    MAX_RELAYED_STATE bytes each)."""
    batches: list[Sequence[tuple[int, bytes]]] = []
    start = 0
    while start < len(states):
        end, size = start, 0
        while end < len(states) and end - start < MAX_RADIO_BATCH:
            size += len(states[end][1])
            if size > RADIO_BATCH_BYTES:
                break
            end += 1
        if end == start:
            raise ValueError(f"a state of {len(states[start][1])} bytes does not fit a radio message")
        batches.append(states[start:end])
        start = end
    return batches


def encode_vehicle_measurement(m: VehicleMeasurement, radio: Sequence[tuple[int, bytes]] = ()) -> bytes:
    """``radio``: (sender, state payload) pairs the world's radio delivers with this
    measurement (lockstep: the states sent in the previous tick), as in a radio delivery."""
    return _encode(
        wire.Measurement(
            id=m.id,
            t=m.t,
            pos=m.pos,
            vel=m.vel,
            euler=m.euler,
            status=m.status,
            tick=m.tick,
            radio=list(radio) or None,
        )
    )


def encode_control_input(c: ControlInput, state: bytes | None = None) -> bytes:
    """``state``: the agent's state payload of the tick, which a world delivering per
    period (and in lockstep) relays, so that it needs no other message from the agent."""
    return _encode(wire.Control(id=c.id, u=c.u, tick=c.tick, state=state, t=c.t))


def encode_truth(t: Truth) -> bytes:
    vehicles = [wire.Vehicle(id=v.id, pos=v.pos, vel=v.vel, status=v.status) for v in t.vehicles]
    return _encode(wire.Truth(t=t.t, vehicles=vehicles, links=list(t.links)))


def encode_diagnostics(d: Diagnostics) -> bytes:
    top = sorted(d.rejected, key=lambda kv: -kv[1])[:MAX_DIAG_KEYS]
    ticks = UNSET if d.ticks is None else wire.TickStats(**dataclasses.asdict(d.ticks))
    lat = UNSET if d.radio_latency is None else wire.LatencyStats(**dataclasses.asdict(d.radio_latency))
    sim_time = UNSET if d.sim_time is None else d.sim_time
    return _encode(
        wire.Diagnostics(
            role=d.role,
            id=d.id,
            rejected=top,
            late_ticks=d.late_ticks,
            ticks=ticks,
            radio_latency=lat,
            sim_time=sim_time,
            vehicle=UNSET if d.vehicle is None else d.vehicle,
            fault=UNSET if d.fault is None else d.fault[:512],
            cost=list(d.cost[:MAX_COST_PARTS]) or UNSET,
            answers=UNSET if d.answers is None else _answer_stats(d.answers),
        )
    )


def _answer_stats(a: AnswerStats) -> wire.AnswerStats:
    trip = a.round_trip
    return wire.AnswerStats(
        fresh=a.fresh,
        late=a.late,
        stale=a.stale,
        waits=a.waits,
        waited=a.waited,
        gave_up=a.gave_up,
        round_trip=UNSET if trip is None else wire.LatencyStats(**dataclasses.asdict(trip)),
        slowest=UNSET if a.slowest is None else a.slowest,
    )


_W = TypeVar("_W", bound=Struct)
_T = TypeVar("_T")


def _decoder(schema: type[_W]) -> Callable[[bytes], _W]:
    """``payload -> schema`` that raises MessageError for anything that does not fit it."""
    decode = msgspec.msgpack.Decoder(schema).decode

    def checked(payload: bytes) -> _W:
        if len(payload) > MAX_PAYLOAD:
            raise MessageError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
        try:
            return decode(payload)
        except msgspec.ValidationError as exc:  # msgpack, but not this message
            raise MessageError(str(exc)) from None
        except (msgspec.DecodeError, RecursionError) as exc:  # RecursionError: nested too deep
            raise MessageError(f"not msgpack: {exc}") from None

    return checked


def _as(kind: type[_T], w: Struct) -> _T:
    """The core's ``kind`` with the fields of ``w`` of the same names (and its own checks)."""
    try:
        return msgspec.convert(w, kind, from_attributes=True)
    except msgspec.ValidationError as exc:  # the core type's __post_init__ refused it
        raise MessageError(f"invalid {kind.__name__}: {exc}") from None


_decode_formation = _decoder(wire.Formation)
_decode_fault = _decoder(wire.Fault)
_decode_state = _decoder(wire.State)
_decode_radio = _decoder(wire.RadioDelivery)
_decode_measurement = _decoder(wire.Measurement)
_decode_control = _decoder(wire.Control)
_decode_truth = _decoder(wire.Truth)
_decode_diagnostics = _decoder(wire.Diagnostics)


@functools.lru_cache(maxsize=64)
def _formation_command(w: wire.Formation) -> FormationCommand:
    """The command of ``w``, the few in use remembered (a receiver's states nearly all
    carry the same; ``_state_command`` skips even this for the bytes decoded last)."""
    # Built field by field, not converted by its annotations: in an agent's compiled build
    # (agent/native.py) the core's classes carry mypyc's, which lose their element types.
    try:
        formation = Formation(
            shape=w.shape, radius=w.radius, alpha=w.alpha, target=w.target, altitude=w.altitude
        )
    except ValueError as exc:  # its own checks
        raise MessageError(f"invalid Formation: {exc}") from None
    if (far := formation.farthest) > MAX_POSITION:
        # The states tracking it would carry references every receiver refuses.
        raise MessageError(
            f"invalid Formation: its references reach {far:g} m along an axis, beyond +-{MAX_POSITION:g} m"
        )
    return FormationCommand(epoch=w.epoch, formation=formation)


def decode_formation_command(payload: bytes) -> FormationCommand:
    return _formation_command(_decode_formation(payload))


def decode_fault_command(payload: bytes) -> FaultCommand:
    return _as(FaultCommand, _decode_fault(payload))


_command_encoded: tuple[FormationCommand | None, msgspec.Raw] = (None, wire.NIL)
"""The command a state carried last and its bytes: an agent's own, tick after tick."""


def _encoded_command(cmd: FormationCommand | None) -> msgspec.Raw:
    """A state's ``formation``: ``cmd`` encoded, the one encoded last remembered."""
    global _command_encoded
    latest = _command_encoded
    if latest[0] is cmd:
        return latest[1]
    raw = wire.NIL if cmd is None else msgspec.Raw(_encode(_formation_struct(cmd)))
    _command_encoded = (cmd, raw)
    return raw


_command_heard: tuple[msgspec.Raw, FormationCommand | None] = (wire.NIL, None)
"""The ``formation`` bytes of the state decoded last and the command they decoded to."""


def _state_command(raw: msgspec.Raw) -> FormationCommand | None:
    """A state's ``formation`` (``wire.State``), decoded and checked as a ``Formation`` but
    when its bytes are those of the one decoded last: a receiver hears a state of every
    neighbour at once, nearly all carrying the same command."""
    global _command_heard
    latest = _command_heard
    if latest[0] == raw:
        return latest[1]
    if raw == wire.NIL:
        command = None
    else:
        try:
            command = _formation_command(_decode_formation(bytes(raw)))
        except MessageError as exc:  # as the state's own field
            text = str(exc)
            raise MessageError(
                text.replace("`$", "`$.formation") if "`$" in text else f"{text} - at `$.formation`"
            ) from None
    _command_heard = (raw.copy(), command)
    return command


def decode_agent_state(payload: bytes) -> AgentState:
    w = _decode_state(payload)
    command = _state_command(w.formation)
    if w.epoch != (0 if command is None else command.epoch):
        raise MessageError("field 'epoch' disagrees with the formation it carries - at `$.epoch`")
    return AgentState(
        id=w.id,
        t=w.t,
        pos=w.pos,
        vel=w.vel,
        phase=w.phase,
        mode=w.mode,
        ref=w.pos if w.ref is UNSET else w.ref,
        command=command,
        neighbours=w.neighbours,
        phase_rate=w.phase_rate,
        sent=None if w.sent is UNSET else w.sent,
    )


def decode_radio_delivery(payload: bytes) -> list[tuple[int, bytes]]:
    """The (sender, state payload) pairs of a radio delivery; the payloads are not decoded."""
    return _decode_radio(payload).states


def decode_vehicle_measurement(payload: bytes) -> VehicleMeasurement:
    return decode_measurement_and_radio(payload)[0]


def decode_measurement_and_radio(payload: bytes) -> tuple[VehicleMeasurement, list[tuple[int, bytes]]]:
    """A measurement and the (sender, state payload) pairs delivered with it (none in real
    time); the state payloads are not decoded (the receiver decodes and checks each)."""
    w = _decode_measurement(payload)
    try:  # field by field: a sixth of the cost of ``_as``, on every measurement
        m = VehicleMeasurement(
            id=w.id, t=w.t, pos=w.pos, vel=w.vel, euler=w.euler, status=w.status, tick=w.tick
        )
    except ValueError as exc:  # any check of VehicleMeasurement's own, as ``_as`` maps it
        raise MessageError(f"invalid VehicleMeasurement: {exc}") from None
    return m, w.radio or []


def decode_control_input(payload: bytes) -> ControlInput:
    """A ``u`` of nil is a lockstep reply: without a ``tick`` it is refused (ControlInput checks)."""
    return decode_control_and_state(payload)[0]


def decode_control_and_state(payload: bytes) -> tuple[ControlInput, bytes | None]:
    """A control and the state payload it carries (not decoded: each receiver of the
    radio decodes and checks it); None without one."""
    w = _decode_control(payload)
    try:  # field by field, as a measurement (above), on every control
        return ControlInput(id=w.id, u=w.u, tick=w.tick, t=w.t), w.state
    except ValueError as exc:  # ControlInput's own check
        raise MessageError(f"invalid ControlInput: {exc}") from None


def decode_truth(payload: bytes) -> Truth:
    return _as(Truth, _decode_truth(payload))


def decode_diagnostics(payload: bytes) -> Diagnostics:
    w = _decode_diagnostics(payload)
    if w.ticks and w.ticks.late > w.ticks.count:
        raise MessageError(f"{w.ticks.late} late ticks of {w.ticks.count} - at `$.ticks.late`")
    return Diagnostics(
        role=w.role,
        id=w.id,
        rejected=tuple(w.rejected),
        late_ticks=w.late_ticks,
        ticks=_as(TickStats, w.ticks) if w.ticks else None,
        radio_latency=_as(LatencyStats, w.radio_latency) if w.radio_latency else None,
        sim_time=None if w.sim_time is UNSET else w.sim_time,
        vehicle=None if w.vehicle is UNSET else w.vehicle,
        fault=None if w.fault is UNSET else w.fault,
        cost=tuple(w.cost) if w.cost else (),
        answers=_answers(w.answers) if w.answers else None,
    )


def _answers(w: wire.AnswerStats) -> AnswerStats:
    trip, slowest = w.round_trip, w.slowest
    return AnswerStats(
        fresh=w.fresh,
        late=w.late,
        stale=w.stale,
        waits=w.waits,
        waited=w.waited,
        gave_up=w.gave_up,
        round_trip=_as(LatencyStats, trip) if isinstance(trip, wire.LatencyStats) else None,
        slowest=slowest if isinstance(slowest, int) else None,
    )


def check_sender(claimed: int, from_key: int) -> None:
    """Reject a message whose id disagrees with the id in its key."""
    if claimed != from_key:
        raise MessageError(f"message claims id {claimed} but was sent on the key of id {from_key}")
