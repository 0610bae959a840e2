"""The world's radio relay without a network, driven as zenoh drives it (each state
through the state callback, or in lockstep with the agent's reply; the loop's flush of
delayed deliveries and its per-period measurements): who hears whom, what is dropped,
deliveries grouped per receiver and split to fit one message, and in lockstep the
states of a tick delivered with the next tick's measurements."""

from __future__ import annotations

import math
import threading
import time
from typing import Any, cast

import numpy as np
import pytest
import zenoh

from uavswarm.common import messages as msg
from uavswarm.common import wire
from uavswarm.common.clock import ClockMode
from uavswarm.common.keys import Keys
from uavswarm.core.radio import RadioParams
from uavswarm.core.types import AgentMode, AgentState, ControlInput, VehicleMeasurement
from uavswarm.world import lockstep
from uavswarm.world.node import WorldNode
from uavswarm.world.options import RadioDelivery, WorldNodeOptions
from uavswarm.world.sim import World, WorldConfig

from .fakes import FakePayload, FakePublisher, FakeSample, FakeSession

KEYS = Keys("t")


def state_sample(tx: int, size: int | None = None) -> FakeSample:
    state = AgentState(
        id=tx,
        t=1.0,
        pos=(0.0, 0.0, 0.8),
        vel=(0.0, 0.0, 0.0),
        phase=0.1 * tx,
        mode=AgentMode.IN_FORMATION,
        ref=(0.0, 0.0, 0.8),
        command=None,
    )
    data = msg.encode_agent_state(state) if size is None else bytes(size)
    return FakeSample(KEYS.agent_state(tx), FakePayload(data))


def relay_node(
    positions: list[tuple[float, float]],
    radio: RadioParams | None = None,
    clock: ClockMode = ClockMode.REALTIME,
    delivery: RadioDelivery = RadioDelivery.IMMEDIATE,
) -> tuple[WorldNode, FakeSession]:
    session = FakeSession()
    world = World(WorldConfig(agents=len(positions), radio=radio or RadioParams()))
    world.fleet.pos[:, :2] = np.array(positions)
    options = WorldNodeOptions(clock=clock, radio_delivery=delivery)
    node = WorldNode(cast(Any, session), KEYS, world, options)
    for vid in world.ids:
        node._on_agent_liveliness(cast(Any, FakeSample(KEYS.alive_agent(vid), FakePayload(b""))))
    node._measured_pubs = cast(Any, {vid: FakePublisher() for vid in world.ids})
    node._truth_pub = node._diag_pub = cast(Any, FakePublisher())
    node._relaying = True
    node._update_radio()
    return node, session


def measured(node: WorldNode, rx: int) -> list[tuple[VehicleMeasurement, list[tuple[int, bytes]]]]:
    pub = cast(FakePublisher, node._measured_pubs[rx])
    return [msg.decode_measurement_and_radio(p) for p in pub.payloads]


def deliveries(session: FakeSession, rx: int) -> list[list[tuple[int, bytes]]]:
    pub = session.publishers.get(KEYS.radio_delivery(rx))
    return [msg.decode_radio_delivery(p) for p in pub.payloads] if pub is not None else []


def reply(node: WorldNode, tx: int, tick: int, state: bytes | None = None) -> None:
    """Agent ``tx``'s lockstep reply to ``tick``, carrying ``state``, as zenoh hands it to the world."""
    payload = msg.encode_control_input(ControlInput(id=tx, u=None, tick=tick), state)
    node._on_control(cast(Any, FakeSample(KEYS.vehicle_control(tx), FakePayload(payload))))


def hear(node: WorldNode, samples: list[FakeSample]) -> None:
    """The states, one by one, as zenoh hands them to the world's state callback."""
    for sample in samples:
        node._on_state(cast(Any, sample))


def test_each_state_goes_as_it_comes_to_the_receivers_in_range() -> None:
    # 1 and 2 are 1.5 m apart, 2 and 3 1.5 m, 1 and 3 3 m (> rho_comm = 2 m).
    node, session = relay_node([(0.0, 0.0), (1.5, 0.0), (3.0, 0.0)])
    samples = [state_sample(1), state_sample(2), state_sample(3)]
    hear(node, samples)
    payload = {tx: samples[tx - 1].payload.data for tx in (1, 2, 3)}
    assert deliveries(session, 1) == [[(2, payload[2])]]
    assert deliveries(session, 2) == [[(1, payload[1])], [(3, payload[3])]]
    assert deliveries(session, 3) == [[(2, payload[2])]]
    assert node._relayed == 4
    assert node._deliveries == 4


def test_nothing_from_or_to_a_failed_or_absent_agent() -> None:
    node, session = relay_node([(0.0, 0.0), (0.5, 0.0), (1.0, 0.0)])
    node.world.fail(3)
    node._on_agent_liveliness(
        cast(Any, FakeSample(KEYS.alive_agent(2), FakePayload(b""), zenoh.SampleKind.DELETE))
    )
    node._update_radio()
    hear(node, [state_sample(1), state_sample(2), state_sample(3)])
    assert session.publishers == {}


def test_bad_keys_and_oversized_states_are_dropped_and_counted_alone() -> None:
    node, session = relay_node([(0.0, 0.0), (0.5, 0.0)])
    bad_key = FakeSample("t/agent/x/state", FakePayload(b""))
    big = state_sample(2, size=wire.MAX_RELAYED_STATE + 1)
    good = state_sample(1)
    hear(node, [bad_key, big, good])
    assert deliveries(session, 2) == [[(1, good.payload.data)]]
    assert deliveries(session, 1) == []
    assert node.rejects.total == 2


def test_a_large_batch_is_split_into_deliveries_that_fit() -> None:
    # 200 agents on one spot, with latency: each hears 199 states due together, more
    # than one delivery holds.
    node, session = relay_node([(0.0, 0.0)] * 200, RadioParams(latency=0.05))
    hear(node, [state_sample(tx) for tx in range(2, 201)])
    node.flush_delayed(math.inf)
    got = deliveries(session, 1)
    assert [tx for d in got for tx, _ in d] == list(range(2, 201))
    assert len(got) == 2 and all(len(d) <= wire.MAX_RADIO_BATCH for d in got)

    node, session = relay_node([(0.0, 0.0)] * 8, RadioParams(latency=0.05))
    size = wire.MAX_RELAYED_STATE
    hear(node, [state_sample(tx, size=size) for tx in range(2, 9)])
    node.flush_delayed(math.inf)
    pub = session.publishers[KEYS.radio_delivery(1)]
    assert len(pub.payloads) == 3  # 7 states of 16 kB: 3 + 3 + 1
    assert all(len(p) <= wire.MAX_PAYLOAD for p in pub.payloads)
    assert [tx for d in deliveries(session, 1) for tx, _ in d] == list(range(2, 9))


def test_latency_holds_deliveries_until_due_then_batches_them() -> None:
    node, session = relay_node([(0.0, 0.0), (0.5, 0.0), (1.0, 0.0)], RadioParams(latency=0.05))
    hear(node, [state_sample(2), state_sample(3)])
    heard_by = time.monotonic()  # the callback's clock in real time
    assert session.publishers == {}
    due = node.medium.next_due()
    assert due is not None
    node.flush_delayed(due - 0.01)
    assert session.publishers == {}
    node.flush_delayed(heard_by + 0.05)  # both due by then: one delivery
    assert [tx for d in deliveries(session, 1) for tx, _ in d] == [2, 3]
    assert len(deliveries(session, 1)) == 1
    assert node.medium.next_due() is None


def test_loss_drops_each_delivery_independently() -> None:
    node, session = relay_node([(0.0, 0.0), (0.5, 0.0), (1.0, 0.0)], RadioParams(loss=0.5))
    hear(node, [state_sample(1)] * 400)
    heard = {rx: sum(len(d) for d in deliveries(session, rx)) for rx in (2, 3)}
    # Binomial(400, 0.5): within +-60 of 200 with probability > 0.99999.
    assert all(140 <= n <= 260 for n in heard.values()), heard


def test_of_the_states_due_together_only_each_senders_newest_is_delivered() -> None:
    node, session = relay_node([(0.0, 0.0), (0.5, 0.0), (1.0, 0.0)], RadioParams(latency=0.05))
    old, new, other = state_sample(2), state_sample(2, size=40), state_sample(3)
    hear(node, [old, other, new])
    node.flush_delayed(math.inf)  # all due
    assert deliveries(session, 1) == [[(3, other.payload.data), (2, new.payload.data)]]
    assert deliveries(session, 3) == [[(2, new.payload.data)]]
    assert node.medium.superseded == 2  # the old state, for 1 and for 3

    # Without latency each goes as it comes: none is superseded.
    node, session = relay_node([(0.0, 0.0), (0.5, 0.0)])
    hear(node, [old, new])
    assert deliveries(session, 1) == [[(2, old.payload.data)], [(2, new.payload.data)]]
    assert node.medium.superseded == 0


def test_lockstep_a_ticks_states_ride_with_the_next_ticks_measurements() -> None:
    # 1 and 2 are 1.5 m apart, 3 is 3.5 m from 2 (> rho_comm = 2 m).
    node, session = relay_node([(0.0, 0.0), (1.5, 0.0), (5.0, 0.0)], clock=ClockMode.LOCKSTEP)
    one, two, three = (state_sample(tx).payload.data for tx in (1, 2, 3))
    assert node.lockstep.open_tick(7) == {1, 2, 3}
    for tx, state in ((1, one), (2, two), (3, three)):
        reply(node, tx, 7, state)
    reply(node, 2, 7, two)  # asked again: the same reply, its state held once
    assert session.publishers == {}  # nothing relayed within the tick
    # The last reply stepped the period and opened tick 8, on its own thread.
    assert node.world.t == pytest.approx(0.01)
    (m1, radio1), (m2, radio2), (m3, radio3) = (measured(node, rx)[-1] for rx in (1, 2, 3))
    assert (m1.tick, m2.tick, m3.tick) == (8, 8, 8)
    assert radio1 == [(2, two)]
    assert radio2 == [(1, one)]
    assert radio3 == []
    assert node.medium.superseded == 0 and node._relayed == 2
    assert session.publishers == {}  # no separate radio delivery
    node.lockstep.open_tick(9)
    assert [len(radio) for _, radio in measured(node, 1)] == [0, 1, 0]  # each state once


def test_lockstep_a_resent_tick_carries_the_same_states(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(lockstep, "LOCKSTEP_RESEND", 0.05)
    node, _ = relay_node([(0.0, 0.0), (0.5, 0.0)], clock=ClockMode.LOCKSTEP)
    node.options = WorldNodeOptions(clock=ClockMode.LOCKSTEP, lockstep_timeout=0.2)
    one = state_sample(1).payload.data
    node.lockstep.open_tick(2)
    reply(node, 1, 2, one)
    reply(node, 2, 2)  # the last: tick 3 opens
    reply(node, 1, 3)
    deadline = time.monotonic() + 10.0
    while not (gone := node.lockstep.supervise(threading.Event(), 0.01)) and time.monotonic() < deadline:
        pass
    assert gone == {2}
    *sent, (after, _) = measured(node, 2)[1:]  # after tick 2's: tick 3's, and again, then 4's
    assert len(sent) >= 2 and after.tick == 4  # the world went on without 2
    assert all(m.tick == 3 and radio == [(1, one)] for m, radio in sent)


def test_lockstep_states_that_do_not_fit_the_measurement_go_before_it_as_deliveries() -> None:
    node, session = relay_node([(0.0, 0.0)] * 5, clock=ClockMode.LOCKSTEP)
    node.lockstep.open_tick(0)
    for tx in range(2, 6):
        reply(node, tx, 0, state_sample(tx, size=wire.MAX_RELAYED_STATE).payload.data)
    node.lockstep.open_tick(1)
    _, radio = measured(node, 1)[-1]
    assert [tx for tx, _ in radio] == [2, 3, 4]  # 3 x 16 kB fill one message
    assert [tx for d in deliveries(session, 1) for tx, _ in d] == [5]
    assert all(len(p) <= wire.MAX_PAYLOAD for p in cast(FakePublisher, node._measured_pubs[1]).payloads)


def test_lockstep_latency_delivers_with_the_first_tick_due() -> None:
    node, session = relay_node([(0.0, 0.0), (0.5, 0.0)], RadioParams(latency=0.025), clock=ClockMode.LOCKSTEP)
    for tick in range(5):
        node.lockstep.open_tick(tick)
        if tick == 0:
            reply(node, 2, 0, state_sample(2).payload.data)
        for _ in range(5):
            node.world.step()
    heard = [bool(radio) for _, radio in measured(node, 1)]
    # Sent in tick 0, routed when tick 1 opens (t = 0.01 s), due at 0.035 s: with tick 4 (t = 0.04 s).
    assert heard == [False, False, False, False, True]
    assert session.publishers == {}


def control(node: WorldNode, tx: int, state: bytes) -> None:
    """Agent ``tx``'s control in real time, carrying ``state``, as zenoh hands it to the world."""
    payload = msg.encode_control_input(ControlInput(id=tx, u=(0.0, 0.0, 0.0, 0.6)), state)
    node._on_control(cast(Any, FakeSample(KEYS.vehicle_control(tx), FakePayload(payload))))


def test_real_time_per_period_delivery_rides_with_the_next_measurements() -> None:
    node, session = relay_node([(0.0, 0.0), (1.5, 0.0), (5.0, 0.0)], delivery=RadioDelivery.PERIOD)
    one, two, older = state_sample(1).payload.data, state_sample(2).payload.data, state_sample(2, size=40)
    control(node, 2, older.payload.data)
    control(node, 1, one)
    control(node, 2, two)  # a newer one in the same period: only it is delivered
    assert session.publishers == {}
    node.publish_period(None, 0.0)
    assert [(m.tick, radio) for m, radio in measured(node, 1)] == [(None, [(2, two)])]
    assert [radio for _, radio in measured(node, 2)] == [[(1, one)]]
    assert [radio for _, radio in measured(node, 3)] == [[]]
    assert node.medium.superseded == 1
    assert session.publishers == {}
    # Delivering as they come, the world relays the states on agent/<id>/state instead.
    node, session = relay_node([(0.0, 0.0), (1.5, 0.0)])
    control(node, 1, one)
    assert deliveries(session, 2) == []
    node._on_state(cast(Any, state_sample(1)))
    assert deliveries(session, 2) == [[(1, one)]]
