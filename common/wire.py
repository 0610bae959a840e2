"""The wire schema: every message of the protocol as a msgspec Struct.

A Struct's fields are the keys of the message's msgpack map, in their order on the
wire, and its annotations are the validation rules (docs/protocol.md): types (a
boolean is not a number), fixed lengths, bounds (which also refuse NaN and
infinities), enum values and size limits.  common/messages.py encodes the core's
types through these and decodes payloads against them; nothing else uses them.

An optional field the encoder leaves out when it has no value is UNSET (msgspec
omits those); a Struct with ``omit_defaults`` leaves out every field at its
default.  Either way a decoder takes nil for absent.
"""

from __future__ import annotations

from typing import Annotated

from msgspec import UNSET, Meta, Raw, Struct, UnsetType

from uavswarm.common.diagnostics import MAX_COST_PARTS, MAX_DIAG_KEYS, Role
from uavswarm.core.constants import MAX_ANGLE, MAX_POSITION, MAX_PROFILE_NAME, MAX_RADIUS, MAX_SPEED
from uavswarm.core.control_kernels import MAX_PHASE_RATE
from uavswarm.core.formation import Shape
from uavswarm.core.types import AgentMode, FaultAction, VehicleStatus

MAX_THRUST = 100.0
"""Largest accepted thrust [N] (and |angle| [rad] of a control input)."""
MAX_ID = 1_000_000
MAX_EPOCH = 2**63 - 1
MAX_COUNT = 2**62
"""Largest accepted tick number or count."""
MAX_TIME = 1.0e12
"""Largest accepted |time| [s]."""
MAX_NEIGHBOURS = 4096
MAX_PAYLOAD = 64 * 1024
"""Largest accepted payload [bytes]."""
MAX_RADIO_BATCH = 128
"""Most states in one radio delivery."""
MAX_RELAYED_STATE = 16 * 1024
"""The largest state payload the world relays [bytes]; a radio delivery of states
no larger than this, at most ``MAX_RELAYED_STATE * 3`` bytes of them, stays under
MAX_PAYLOAD (the world starts a new delivery before it would not)."""
RADIO_BATCH_BYTES = 3 * MAX_RELAYED_STATE
"""Most bytes of states in one radio delivery."""


Position = Annotated[float, Meta(ge=-MAX_POSITION, le=MAX_POSITION)]
"""A coordinate [m, world frame]."""
Speed = Annotated[float, Meta(ge=-MAX_SPEED, le=MAX_SPEED)]
"""A velocity component [m/s, world frame]."""
Angle = Annotated[float, Meta(ge=-MAX_ANGLE, le=MAX_ANGLE)]
"""[rad]"""
Thrust = Annotated[float, Meta(ge=-MAX_THRUST, le=MAX_THRUST)]
Time = Annotated[float, Meta(ge=0.0, le=MAX_TIME)]
"""[s]"""
Seconds = Annotated[float, Meta(ge=0.0, le=1.0e6)]
"""A duration [s]."""
Id = Annotated[int, Meta(ge=1, le=MAX_ID)]
Count = Annotated[int, Meta(ge=0, le=MAX_COUNT)]
Position3 = tuple[Position, Position, Position]
Speed3 = tuple[Speed, Speed, Speed]
RadioStates = Annotated[list[tuple[Id, bytes]], Meta(min_length=1, max_length=MAX_RADIO_BATCH)]
"""(sender, the sender's state payload as it put it) pairs."""
NIL = Raw(b"\xc0")
"""msgpack's nil, as a ``Raw`` field holds it."""


class Formation(Struct, frozen=True, kw_only=True):
    """command/formation, and the ``formation`` of a state."""

    # Frozen, hence hashable: common/messages.py remembers the few in use. kw_only lets
    # the required altitude follow the optional alpha and target, as on the wire.
    epoch: Annotated[int, Meta(ge=1, le=MAX_EPOCH)]
    shape: Shape
    radius: Annotated[float, Meta(gt=0.0, le=MAX_RADIUS)]
    alpha: Angle = 0.0
    target: tuple[Position, Position] = (0.0, 0.0)
    altitude: Annotated[float, Meta(gt=0.0, le=MAX_POSITION)]


class Fault(Struct):
    """command/fault."""

    action: FaultAction
    id: Id


class State(Struct):
    """agent/<id>/state, relayed unchanged in radio deliveries."""

    id: Id
    t: Annotated[float, Meta(ge=-MAX_TIME, le=MAX_TIME)]
    pos: Position3
    vel: Speed3
    phase: Angle
    mode: AgentMode
    epoch: Annotated[int, Meta(ge=0, le=MAX_EPOCH)] = 0
    ref: Position3 | UnsetType = UNSET
    """Absent: the position."""
    formation: Raw = NIL
    """A ``Formation`` (above) or nil, kept as its bytes: common/messages.py decodes and
    checks it as a ``Formation`` only when it is not the one it decoded last (a receiver
    hears a state of every neighbour each tick, nearly all with the same command), and
    encodes an agent's command once, not each tick."""
    neighbours: Annotated[tuple[Id, ...], Meta(max_length=MAX_NEIGHBOURS)] = ()
    phase_rate: Annotated[float, Meta(ge=-MAX_PHASE_RATE, le=MAX_PHASE_RATE)] = 0.0
    sent: Time | UnsetType | None = UNSET


class RadioDelivery(Struct):
    """radio/<rx>."""

    states: RadioStates


class Measurement(Struct, omit_defaults=True):
    """vehicle/<id>/measured."""

    id: Id
    t: Time
    pos: Position3
    vel: Speed3
    euler: tuple[Angle, Angle, Angle]
    status: VehicleStatus
    tick: Count | None = None
    radio: RadioStates | None = None


class Control(Struct, omit_defaults=True):
    """vehicle/<id>/control: U = [phi, theta, psi, T] [rad, rad, rad, N]."""

    id: Id
    u: tuple[Thrust, Thrust, Thrust, Thrust] | None
    tick: Count | None = None
    state: Annotated[bytes, Meta(max_length=MAX_RELAYED_STATE)] | None = None
    """The agent's state of the tick (the payload it put on agent/<id>/state), for the radio."""
    t: Time | None = None
    """The time of the measurement the control was computed from [s, the measurement source's clock]."""


class Vehicle(Struct):
    """One vehicle in ground truth."""

    id: Id
    pos: Position3
    vel: Speed3
    status: VehicleStatus


class Truth(Struct):
    """world/truth."""

    t: Time
    vehicles: list[Vehicle]
    links: list[tuple[Id, Id]]


class TickStats(Struct):
    """The ``ticks`` of diagnostics."""

    window: Seconds
    count: Count
    late: Count
    period_p50: Seconds
    period_p99: Seconds
    period_max: Seconds
    work_p50: Seconds
    work_p99: Seconds


class LatencyStats(Struct):
    """The ``radio_latency`` of diagnostics."""

    count: Count
    p50: Seconds
    p99: Seconds
    max: Seconds


class AnswerStats(Struct):
    """The world's ``answers`` of diagnostics."""

    fresh: Count
    late: Count
    stale: Count
    waits: Count
    waited: Seconds
    gave_up: Count
    round_trip: LatencyStats | UnsetType | None = UNSET
    slowest: Id | UnsetType | None = UNSET


class Diagnostics(Struct):
    """diag/<role>/<id>."""

    role: Role
    id: Annotated[int, Meta(ge=0, le=MAX_ID)]
    rejected: Annotated[
        list[tuple[Annotated[str, Meta(max_length=256)], Count]], Meta(max_length=MAX_DIAG_KEYS)
    ]
    late_ticks: Count = 0
    ticks: TickStats | UnsetType | None = UNSET
    radio_latency: LatencyStats | UnsetType | None = UNSET
    sim_time: Time | UnsetType | None = UNSET
    vehicle: Annotated[str, Meta(max_length=MAX_PROFILE_NAME)] | UnsetType | None = UNSET
    fault: Annotated[str, Meta(max_length=512)] | UnsetType | None = UNSET
    cost: (
        Annotated[list[tuple[Annotated[str, Meta(max_length=32)], Seconds]], Meta(max_length=MAX_COST_PARTS)]
        | UnsetType
        | None
    ) = UNSET
    answers: AnswerStats | UnsetType | None = UNSET
