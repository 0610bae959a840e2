"""The lockstep clock's and the benchmark's additions to the protocol, and the loop meters."""

from __future__ import annotations

import math

import msgpack
import msgspec
import pytest

from uavswarm.common import messages as msg
from uavswarm.common import wire
from uavswarm.common.diagnostics import Diagnostics, LatencyStats, TickStats
from uavswarm.common.runtime import LatencyMeter, TickMeter
from uavswarm.core.types import AgentMode, AgentState, ControlInput, VehicleMeasurement, VehicleStatus

MEAS = VehicleMeasurement(
    id=2, t=3.0, pos=(1, 2, 3), vel=(0, 0, 0), euler=(0.1, 0, 0), status=VehicleStatus.FLYING
)


def test_measurement_tick_round_trip_and_absent_in_real_time() -> None:
    stamped = msgspec.structs.replace(MEAS, tick=41)
    assert msg.decode_vehicle_measurement(msg.encode_vehicle_measurement(stamped)) == stamped
    assert "tick" not in msgpack.unpackb(msg.encode_vehicle_measurement(MEAS))


def test_measurement_carries_radio_states_and_refuses_bad_ones() -> None:
    stamped = msgspec.structs.replace(MEAS, tick=41)
    states = [(1, b"state of 1"), (3, b"state of 3")]
    payload = msg.encode_vehicle_measurement(stamped, states)
    assert msg.decode_measurement_and_radio(payload) == (stamped, states)
    assert msg.decode_vehicle_measurement(payload) == stamped
    assert msg.decode_measurement_and_radio(msg.encode_vehicle_measurement(stamped)) == (stamped, [])
    assert "radio" not in msgpack.unpackb(msg.encode_vehicle_measurement(stamped, []))
    base = msgpack.unpackb(payload)
    for bad, match in [
        ([], r"length >= 1 - at `\$\.radio`"),
        ([[0, b"x"]], r">= 1 - at `\$\.radio\[0\]\[0\]`"),
        ([[1, "not bytes"]], r"Expected `bytes`, got `str` - at `\$\.radio\[0\]\[1\]`"),
        ([[1, b"x", 2]], r"length 2, got 3 - at `\$\.radio\[0\]`"),
        ("states", r"Expected `array \| null`, got `str` - at `\$\.radio`"),
    ]:
        with pytest.raises(msg.MessageError, match=match):
            msg.decode_measurement_and_radio(msgpack.packb({**base, "radio": bad}))


def test_radio_batches_fit_one_message_each() -> None:
    big = wire.MAX_RELAYED_STATE
    states = [(tx, bytes(big)) for tx in range(1, 8)]
    assert [len(b) for b in msg.radio_batches(states)] == [3, 3, 1]
    small = [(tx, b"s") for tx in range(1, wire.MAX_RADIO_BATCH + 2)]
    assert [len(b) for b in msg.radio_batches(small)] == [wire.MAX_RADIO_BATCH, 1]
    assert msg.radio_batches([]) == []
    with pytest.raises(ValueError, match="does not fit"):
        msg.radio_batches([(1, bytes(wire.RADIO_BATCH_BYTES + 1))])


@pytest.mark.parametrize(
    "control",
    [
        ControlInput(id=4, u=(0.01, -0.02, 0.0, 0.6), tick=7),
        ControlInput(id=4, u=None, tick=0),
        ControlInput(id=4, u=(0.0, 0.0, 0.0, 0.5)),
    ],
)
def test_control_reply_round_trips(control: ControlInput) -> None:
    assert msg.decode_control_input(msg.encode_control_input(control)) == control


def test_a_control_carries_the_state_of_its_tick() -> None:
    c = ControlInput(id=4, u=None, tick=3)
    assert msg.decode_control_and_state(msg.encode_control_input(c, b"state-4")) == (c, b"state-4")
    assert msg.decode_control_and_state(msg.encode_control_input(c)) == (c, None)
    assert msg.decode_control_input(msg.encode_control_input(c, b"state-4")) == c
    real_time = ControlInput(id=4, u=(0.0, 0.0, 0.0, 0.5))  # per-period delivery in real time
    assert msg.decode_control_and_state(msg.encode_control_input(real_time, b"s")) == (real_time, b"s")
    with pytest.raises(msg.MessageError, match=r"got `str` - at `\$\.state`"):
        msg.decode_control_and_state(msgpack.packb({"id": 1, "u": [0.0, 0.0, 0.0, 0.5], "state": "x"}))
    too_large = msgpack.packb({"id": 1, "u": None, "tick": 1, "state": bytes(wire.MAX_RELAYED_STATE + 1)})
    with pytest.raises(msg.MessageError, match=r"at `\$\.state`"):
        msg.decode_control_and_state(too_large)


def test_control_without_u_must_be_a_lockstep_reply() -> None:
    with pytest.raises(ValueError, match="lockstep reply"):
        ControlInput(id=1, u=None)
    with pytest.raises(msg.MessageError, match="without u must be a lockstep reply"):
        msg.decode_control_input(msgpack.packb({"id": 1, "u": None}))
    with pytest.raises(msg.MessageError, match=r">= 0 - at `\$\.tick`"):
        msg.decode_control_input(msgpack.packb({"id": 1, "u": None, "tick": -1}))
    with pytest.raises(msg.MessageError, match=r"got `bool` - at `\$\.tick`"):
        msg.decode_control_input(msgpack.packb({"id": 1, "u": [0.0, 0.0, 0.0, 0.5], "tick": True}))


def test_state_send_stamp_is_optional() -> None:
    state = AgentState(
        id=3,
        t=1.0,
        pos=(0.0, 0.0, 0.8),
        vel=(0.0, 0.0, 0.0),
        phase=0.5,
        mode=AgentMode.HOVERING,
        ref=(0.0, 0.0, 0.8),
        command=None,
    )
    assert "sent" not in msgpack.unpackb(msg.encode_agent_state(state))
    stamped = msgspec.structs.replace(state, sent=12345.678)
    assert msg.decode_agent_state(msg.encode_agent_state(stamped)) == stamped


def test_diagnostics_with_loop_stats_round_trip_and_refusals() -> None:
    d = Diagnostics(
        "world",
        0,
        (),
        ticks=TickStats(
            window=1.0,
            count=99,
            late=1,
            period_p50=0.01,
            period_p99=0.013,
            period_max=0.02,
            work_p50=0.001,
            work_p99=0.002,
        ),
        radio_latency=LatencyStats(count=300, p50=0.0003, p99=0.001, max=0.002),
        sim_time=12.5,
    )
    assert msg.decode_diagnostics(msg.encode_diagnostics(d)) == d
    plain = Diagnostics("agent", 2, (("k", 1),), 3)
    assert msg.decode_diagnostics(msg.encode_diagnostics(plain)) == plain
    obj = msgpack.unpackb(msg.encode_diagnostics(d))
    obj["ticks"]["late"] = 100  # more late ticks than ticks
    with pytest.raises(msg.MessageError, match=r"ticks\.late"):
        msg.decode_diagnostics(msgpack.packb(obj))
    obj = msgpack.unpackb(msg.encode_diagnostics(d))
    del obj["radio_latency"]["p99"]
    with pytest.raises(msg.MessageError, match="p99"):
        msg.decode_diagnostics(msgpack.packb(obj))


def test_tick_meter_counts_late_ticks_and_resets_per_window() -> None:
    meter = TickMeter(0.01)
    assert meter.window(0.0) is None
    t = 0.0
    for gap in [0.01] * 98 + [0.02]:  # one tick 2 periods after the previous one
        meter.start(t)
        meter.done(t + 0.001)
        t += gap
    meter.start(t)
    stats = meter.window(t)
    assert stats is not None
    assert (stats.count, stats.late) == (99, 1)
    assert stats.period_p50 == pytest.approx(0.01)
    assert stats.period_max == pytest.approx(0.02)
    assert stats.work_p50 == pytest.approx(0.001)
    again = meter.window(t + 1.0)
    assert again is not None and again.count == 0 and again.window == pytest.approx(1.0)


def test_tick_meter_counts_no_period_across_a_pause() -> None:
    meter = TickMeter(0.01)
    meter.start(0.0)
    meter.pause()  # the loop waits on something else: the gap is not a period
    meter.start(0.5)
    meter.start(0.51)
    stats = meter.window(0.51)
    assert stats is not None and (stats.count, stats.late) == (1, 0)
    assert stats.period_max == pytest.approx(0.01)


def test_latency_meter() -> None:
    meter = LatencyMeter()
    assert meter.window() is None
    meter.add([k * 1e-5 for k in range(50)])
    meter.add(k * 1e-5 for k in range(50, 100))
    stats = meter.window()
    assert stats is not None
    assert stats.count == 100 and stats.p50 == pytest.approx(50e-5) and stats.max == pytest.approx(99e-5)
    assert meter.window() is None


def test_latency_meter_leaves_out_two_hosts_clocks_compared() -> None:
    """A sender's monotonic clock ahead of or far behind the receiver's: not a latency,
    and the diagnostics that carry the window still encode and decode."""
    meter = LatencyMeter()
    meter.add((-1e12, -1e-6, 0.004, 61.0, 1e12, math.nan))
    stats = meter.window()
    assert stats is not None and (stats.count, stats.max) == (1, 0.004)
    diag = Diagnostics("agent", 1, (), radio_latency=stats)
    assert msg.decode_diagnostics(msg.encode_diagnostics(diag)).radio_latency == stats
