"""The protocol codec: round trips and rejections (its fuzzing: tests/test_messages_fuzz.py)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import msgpack
import msgspec
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uavswarm.common import messages as msg
from uavswarm.common import wire
from uavswarm.common.diagnostics import AnswerStats, Diagnostics, LatencyStats
from uavswarm.core.constants import MAX_POSITION, MAX_SPEED
from uavswarm.core.formation import Formation, Shape
from uavswarm.core.types import (
    AgentMode,
    AgentState,
    ControlInput,
    FaultAction,
    FaultCommand,
    FormationCommand,
    Truth,
    VehicleMeasurement,
    VehicleStatus,
    VehicleTruth,
)

CMD = FormationCommand(
    epoch=17, formation=Formation(shape=Shape.LINE, radius=0.8, alpha=0.785, target=(0.5, -0.3), altitude=0.9)
)
STATE = AgentState(
    id=3,
    t=12.5,
    pos=(0.1, 0.2, 0.8),
    vel=(0.0, -0.1, 0.0),
    phase=1.2,
    mode=AgentMode.IN_FORMATION,
    ref=(0.1, 0.25, 0.8),
    command=CMD,
    neighbours=(1, 2),
    phase_rate=-0.25,
)
MEAS = VehicleMeasurement(
    id=2, t=3.0, pos=(1, 2, 3), vel=(0, 0, 0), euler=(0.1, 0, 0), status=VehicleStatus.FLYING
)
TRUTH = Truth(
    t=4.0,
    vehicles=(VehicleTruth(id=1, pos=(0, 0, 0.8), vel=(0, 0, 0), status=VehicleStatus.FLYING),),
    links=((1, 2),),
)


def test_states_carrying_different_commands_each_decode_to_their_own() -> None:
    """The command decoded last is remembered: one that differs in any field is not it."""
    other = FormationCommand(epoch=17, formation=dataclasses.replace(CMD.formation, radius=0.9))
    later = FormationCommand(epoch=18, formation=CMD.formation)
    for cmd in (CMD, other, CMD, later, CMD, None):
        state = msgspec.structs.replace(STATE, command=cmd)
        assert msg.decode_agent_state(msg.encode_agent_state(state)).command == cmd


def test_a_state_s_formation_is_checked_whenever_it_is_not_the_one_decoded_last() -> None:
    """The bytes of the formation decoded last are remembered, not trusted: one that differs
    is decoded and checked as a command, its errors placed in the state's field, and a
    refused one is not remembered."""
    good = msg.encode_agent_state(STATE)
    assert msg.decode_agent_state(good).command == CMD
    bad_radius = dict(msgpack.unpackb(msg.encode_formation_command(CMD)), radius=-1.0)
    for formation, match in (
        (bad_radius, r"Expected `float` > 0.0 - at `\$\.formation\.radius`"),
        ({"epoch": 17}, r"missing required field `shape` - at `\$\.formation`"),
        (3, r"Expected `object`, got `int` - at `\$\.formation`"),
    ):
        with pytest.raises(msg.MessageError, match=match):
            msg.decode_agent_state(_state_map(formation=formation))
        assert msg.decode_agent_state(good).command == CMD
    assert msgpack.unpackb(good)["formation"] == msgpack.unpackb(msg.encode_formation_command(CMD))


def test_round_trips() -> None:
    assert msg.decode_formation_command(msg.encode_formation_command(CMD)) == CMD
    assert msg.decode_agent_state(msg.encode_agent_state(STATE)) == STATE
    assert msg.decode_vehicle_measurement(msg.encode_vehicle_measurement(MEAS)) == MEAS
    c = ControlInput(id=4, u=(0.01, -0.02, 0.0, 0.6))
    assert msg.decode_control_input(msg.encode_control_input(c)) == c
    answering = ControlInput(id=4, u=(0.01, -0.02, 0.0, 0.6), t=12.34)
    assert msg.decode_control_input(msg.encode_control_input(answering)) == answering
    assert msg.decode_truth(msg.encode_truth(TRUTH)) == TRUTH
    state = msg.encode_agent_state(STATE)
    assert msg.decode_radio_delivery(msg.encode_radio_delivery([(3, state), (5, b"\xc1")])) == [
        (3, state),
        (5, b"\xc1"),
    ]


def test_encodings_are_the_documented_maps() -> None:
    """Byte for byte the msgpack maps of docs/protocol.md, keys in this order."""
    formation = {
        "epoch": 17,
        "shape": "line",
        "radius": 0.8,
        "alpha": 0.785,
        "target": [0.5, -0.3],
        "altitude": 0.9,
    }
    state = {
        "id": 3,
        "t": 12.5,
        "pos": [0.1, 0.2, 0.8],
        "vel": [0.0, -0.1, 0.0],
        "phase": 1.2,
        "mode": "in_formation",
        "epoch": 17,
        "ref": [0.1, 0.25, 0.8],
        "formation": formation,
        "neighbours": [1, 2],
        "phase_rate": -0.25,
    }
    assert msg.encode_formation_command(CMD) == msgpack.packb(formation)
    assert msg.encode_agent_state(STATE) == msgpack.packb(state)
    assert msg.encode_agent_state(STATE, sent=7.5) == msgpack.packb({**state, "sent": 7.5})
    idle = msgspec.structs.replace(STATE, command=None, neighbours=(), phase_rate=0.0)
    assert msg.encode_agent_state(idle) == msgpack.packb(
        {**state, "epoch": 0, "formation": None, "neighbours": [], "phase_rate": 0.0}
    )
    meas = {"id": 2, "t": 3.0, "pos": [1, 2, 3], "vel": [0, 0, 0], "euler": [0.1, 0, 0], "status": "flying"}
    assert msg.encode_vehicle_measurement(MEAS) == msgpack.packb(meas)
    stamped = msgspec.structs.replace(MEAS, tick=5)
    assert msg.encode_vehicle_measurement(stamped, [(4, b"s")]) == msgpack.packb(
        {**meas, "tick": 5, "radio": [[4, b"s"]]}, use_bin_type=True
    )
    assert msg.encode_control_input(ControlInput(id=4, u=(0.0, 0.1, 0.0, 0.6))) == msgpack.packb(
        {"id": 4, "u": [0.0, 0.1, 0.0, 0.6]}
    )
    assert msg.encode_control_input(ControlInput(id=4, u=None, tick=9)) == msgpack.packb(
        {"id": 4, "u": None, "tick": 9}
    )
    assert msg.encode_control_input(ControlInput(id=4, u=(0.0, 0.1, 0.0, 0.6), t=2.5), b"s") == msgpack.packb(
        {"id": 4, "u": [0.0, 0.1, 0.0, 0.6], "state": b"s", "t": 2.5}, use_bin_type=True
    )
    assert msg.encode_fault_command(FaultCommand(FaultAction.FAIL, 2)) == msgpack.packb(
        {"action": "fail", "id": 2}
    )
    assert msg.encode_radio_delivery([(3, b"x")]) == msgpack.packb({"states": [[3, b"x"]]}, use_bin_type=True)
    assert msg.encode_diagnostics(Diagnostics("world", 0, (("k", 2),))) == msgpack.packb(
        {"role": "world", "id": 0, "rejected": [["k", 2]], "late_ticks": 0}
    )


coordinate = st.floats(-MAX_POSITION, MAX_POSITION)
speed = st.floats(-MAX_SPEED, MAX_SPEED)


@settings(max_examples=200, deadline=None)
@given(
    pos=st.tuples(coordinate, coordinate, coordinate),
    vel=st.tuples(speed, speed, speed),
    phase=st.floats(-math.pi, math.pi),
    mode=st.sampled_from(AgentMode),
    neighbours=st.lists(st.integers(1, wire.MAX_ID), max_size=8).map(tuple),
    command=st.none() | st.just(CMD),
    sent=st.none() | st.floats(0.0, 1e9),
)
def test_any_valid_state_round_trips(
    pos: tuple[float, float, float],
    vel: tuple[float, float, float],
    phase: float,
    mode: AgentMode,
    neighbours: tuple[int, ...],
    command: FormationCommand | None,
    sent: float | None,
) -> None:
    s = msgspec.structs.replace(
        STATE, pos=pos, vel=vel, phase=phase, mode=mode, neighbours=neighbours, command=command, sent=sent
    )
    assert msg.decode_agent_state(msg.encode_agent_state(s)) == s


def test_nil_is_absent_for_optional_fields() -> None:
    obj = msgpack.unpackb(msg.encode_agent_state(STATE, sent=7.5))
    assert msg.decode_agent_state(msgpack.packb({**obj, "sent": None})) == STATE
    del obj["ref"]
    assert msg.decode_agent_state(msgpack.packb(obj)).ref == STATE.pos
    meas = msgpack.unpackb(msg.encode_vehicle_measurement(MEAS))
    assert msg.decode_measurement_and_radio(msgpack.packb({**meas, "tick": None, "radio": None})) == (
        MEAS,
        [],
    )
    diag = {"role": "agent", "id": 1, "rejected": [], "ticks": None, "radio_latency": None, "sim_time": None}
    assert msg.decode_diagnostics(msgpack.packb(diag)) == Diagnostics("agent", 1, ())


def test_float_subclasses_encode_as_floats() -> None:
    state = msgspec.structs.replace(STATE, t=np.float64(12.5), pos=(np.float64(0.1), 0.2, 0.8))
    assert msg.encode_agent_state(state) == msg.encode_agent_state(STATE)
    with pytest.raises(TypeError, match="cannot encode"):
        msg.encode_agent_state(msgspec.structs.replace(STATE, id=np.int64(3)))  # type: ignore[arg-type]


def _nested(field: str, depth: int) -> bytes:
    """The state with ``field`` set to ``depth`` nested one-item arrays around a nil."""
    obj = msgpack.unpackb(msg.encode_agent_state(STATE))
    last = {k: v for k, v in obj.items() if k != field} | {field: None}  # its nil the last byte
    return msgpack.packb(last)[:-1] + b"\x91" * depth + b"\xc0"


@pytest.mark.parametrize("depth", [1, 1000, 30_000])
def test_deep_nesting_is_refused_not_fatal(depth: int) -> None:
    with pytest.raises(msg.MessageError, match=r"length 3, got 1 - at `\$\.pos`"):
        msg.decode_agent_state(_nested("pos", depth))
    with pytest.raises(msg.MessageError, match="not msgpack"):
        msg.decode_agent_state(_nested("extra", 30_000))
    assert msg.decode_agent_state(_nested("extra", 10)) == STATE  # an extra field is skipped


DECODERS: list[Callable[[bytes], object]] = [
    msg.decode_formation_command,
    msg.decode_fault_command,
    msg.decode_agent_state,
    msg.decode_vehicle_measurement,
    msg.decode_control_input,
    msg.decode_truth,
    msg.decode_diagnostics,
    msg.decode_radio_delivery,
]
"""Every decoder of the codec (common/messages.py); tests/test_messages_fuzz.py fuzzes them."""


@pytest.mark.parametrize(
    "payload",
    [
        b"\x81\xa4mode\xa1\xff",  # a field's string is not UTF-8
        msgpack.packb({"id": 1, "t": msgpack.ExtType(1, b"x")}),
        b"\xdd\xff\xff\xff\xff",  # an array that claims 2**32 - 1 items
        b"\x80\x80",  # a second object after the map
    ],
)
def test_malformed_payloads_are_refused(payload: bytes) -> None:
    for decode in DECODERS:
        with pytest.raises(msg.MessageError):
            decode(payload)


@pytest.mark.parametrize(
    ("value", "match"),
    [
        ({"states": []}, r"length >= 1 - at `\$\.states`"),
        ({"states": [[2, b""]] * 129}, r"length <= 128 - at `\$\.states`"),
        ({"states": "x"}, r"Expected `array`, got `str` - at `\$\.states`"),
        ({"states": [[2, "text"]]}, r"Expected `bytes`, got `str` - at `\$\.states\[0\]\[1\]`"),
        ({"states": [[2, b"", 3]]}, r"length 2, got 3 - at `\$\.states\[0\]`"),
        ({"states": [[0, b""]]}, r">= 1 - at `\$\.states\[0\]\[0\]`"),
        ({"states": [[True, b""]]}, r"got `bool` - at `\$\.states\[0\]\[0\]`"),
        ({"state": [[2, b""]]}, "missing required field `states`"),
    ],
)
def test_radio_delivery_rejections(value: object, match: str) -> None:
    with pytest.raises(msg.MessageError, match=match):
        msg.decode_radio_delivery(msgpack.packb(value))


def test_truth_contract_shape() -> None:
    obj = msgpack.unpackb(msg.encode_truth(TRUTH))
    assert set(obj) == {"t", "vehicles", "links"}
    assert obj["vehicles"][0] == {"id": 1, "pos": [0, 0, 0.8], "vel": [0, 0, 0], "status": "flying"}
    assert obj["links"] == [[1, 2]]


def test_state_without_phase_rate_decodes_as_zero() -> None:
    obj = msgpack.unpackb(msg.encode_agent_state(STATE))
    del obj["phase_rate"]
    assert msg.decode_agent_state(msgpack.packb(obj)).phase_rate == 0.0


def test_state_contract_has_required_fields() -> None:
    obj = msgpack.unpackb(msg.encode_agent_state(STATE))
    assert {"id", "t", "pos", "vel", "phase"} <= set(obj)


def _state_map(**changes: object) -> bytes:
    obj = msgpack.unpackb(msg.encode_agent_state(STATE))
    for k, v in changes.items():
        if v is KeyError:
            del obj[k]
        else:
            obj[k] = v
    return msgpack.packb(obj)


@pytest.mark.parametrize(
    ("payload", "match"),
    [
        (b"\xc1", "not msgpack"),
        (msgpack.packb([1, 2]), "Expected `object`, got `array`"),
        (_state_map(id=KeyError), "missing required field `id`"),
        (_state_map(id=0), r"Expected `int` >= 1 - at `\$\.id`"),
        (_state_map(id=True), r"Expected `int`, got `bool` - at `\$\.id`"),
        (_state_map(pos=[0.0, math.nan, 0.0]), r"Expected `float` >= -1000.0 - at `\$\.pos\[1\]`"),
        (_state_map(pos=[1e9, 0.0, 0.0]), r"Expected `float` <= 1000.0 - at `\$\.pos\[0\]`"),
        (_state_map(pos=[0.0, 0.0]), r"Expected `array` of length 3, got 2 - at `\$\.pos`"),
        (_state_map(mode="dancing"), r"Invalid enum value 'dancing' - at `\$\.mode`"),
        (_state_map(phase="x"), r"Expected `float`, got `str` - at `\$\.phase`"),
        (_state_map(epoch=99), "disagrees"),
        (_state_map(formation={"epoch": 1, "shape": "blob", "radius": 1.0, "altitude": 1.0}), "shape"),
        (_state_map(formation={"epoch": 17, "shape": "circle", "radius": -1.0, "altitude": 1.0}), "radius"),
        (b"\x00" * (wire.MAX_PAYLOAD + 1), "exceeds"),
    ],
)
def test_agent_state_rejections(payload: bytes, match: str) -> None:
    with pytest.raises(msg.MessageError, match=match):
        msg.decode_agent_state(payload)


def test_sector_alpha_out_of_range_rejected() -> None:
    bad = msgpack.packb({"epoch": 1, "shape": "sector", "radius": 0.8, "alpha": 7.0, "altitude": 0.8})
    with pytest.raises(msg.MessageError, match="alpha_S"):
        msg.decode_formation_command(bad)


@pytest.mark.parametrize(
    ("shape", "radius", "target", "refused"),
    [
        ("circle", 50.0, [950.0, 0.0], False),  # its references reach x = 1000 m: on the wire's bound
        ("circle", 50.0, [1000.0, 0.0], True),  # x = 1050 m
        ("sector", 50.0, [0.0, -960.0], True),
        ("line", 100.0, [680.0, 0.0], False),  # pi R = 314 m from the target at most
        ("line", 100.0, [700.0, 0.0], True),
    ],
)
def test_a_formation_whose_references_leave_the_wire_is_refused(
    shape: str, radius: float, target: list[float], refused: bool
) -> None:
    """The states tracking it would carry references (up to R from the target, pi R on a
    line) that no receiver accepts: the command is refused as it comes, and so is a state
    carrying it."""
    f = {"epoch": 1, "shape": shape, "radius": radius, "alpha": 1.0, "target": target, "altitude": 0.8}
    for decode, payload in (
        (msg.decode_formation_command, msgpack.packb(f)),
        (msg.decode_agent_state, _state_map(formation=f, epoch=1)),
    ):
        if refused:
            with pytest.raises(msg.MessageError, match=r"reach [\d.]+ m along an axis, beyond \+-1000 m"):
                decode(payload)
        else:
            decode(payload)


def test_check_sender() -> None:
    msg.check_sender(3, 3)
    with pytest.raises(msg.MessageError, match="claims id 3"):
        msg.check_sender(3, 4)


def test_diagnostics_round_trip_and_refusals() -> None:
    d = Diagnostics("agent", 3, (("swarm/s/radio/3/from/2", 12), ("swarm/s/command/formation", 1)), 4)
    assert msg.decode_diagnostics(msg.encode_diagnostics(d)) == d
    w = Diagnostics("world", 0, ())
    assert msg.decode_diagnostics(msg.encode_diagnostics(w)) == w
    costed = Diagnostics("agent", 2, (), cost=(("control", 1.5e-4), ("put", 2.25e-5)))
    assert msg.decode_diagnostics(msg.encode_diagnostics(costed)) == costed
    answers = Diagnostics(
        "world", 0, (), answers=AnswerStats(fresh=310, late=4, stale=2, waits=1, waited=0.004, gave_up=0)
    )
    assert msg.decode_diagnostics(msg.encode_diagnostics(answers)) == answers
    trips = LatencyStats(count=3100, p50=0.012, p99=0.021, max=0.027)
    assert answers.answers is not None
    timed = dataclasses.replace(
        answers, answers=dataclasses.replace(answers.answers, round_trip=trips, slowest=17)
    )
    assert msg.decode_diagnostics(msg.encode_diagnostics(timed)) == timed
    for bad in (
        {
            "role": "world",
            "id": 0,
            "rejected": [],
            "answers": {"fresh": -1, "late": 0, "stale": 0, "waits": 0, "waited": 0.0, "gave_up": 0},
        },
        {
            "role": "world",
            "id": 0,
            "rejected": [],
            "answers": {"fresh": 1, "late": 0, "stale": 0, "waits": 0, "waited": -1.0, "gave_up": 0},
        },
        {"role": "agent", "id": 1, "rejected": [], "cost": [["control", -1.0]]},
        {"role": "agent", "id": 1, "rejected": [], "cost": [["x" * 33, 1.0]]},
        {"role": "agent", "id": 1, "rejected": [], "cost": [["p", 1.0]] * 17},
        {"role": "operator", "id": 1, "rejected": []},
        {"role": "agent", "id": -1, "rejected": []},
        {"role": "agent", "id": 1, "rejected": [["k", -5]]},
        {"role": "agent", "id": 1, "rejected": [[1, 5]]},
        {"role": "agent", "id": 1, "rejected": [["k", 1]] * 65},
    ):
        with pytest.raises(msg.MessageError):
            msg.decode_diagnostics(msgpack.packb(bad))
