"""The world's lockstep wait, without a network, driven through the world's callbacks:
who it waits for, when it resends, and that an agent that leaves (its liveliness
token gone) ends the wait at once."""

from __future__ import annotations

import threading
import time
from typing import Any, cast

import pytest
import zenoh

from uavswarm.common import messages as msg
from uavswarm.common.keys import Keys
from uavswarm.core.types import ControlInput
from uavswarm.world import lockstep
from uavswarm.world.node import ClockMode, WorldNode, WorldNodeOptions
from uavswarm.world.sim import World, WorldConfig

from .fakes import FakePayload, FakePublisher, FakeSample

KEYS = Keys("t")
TICK = 7


def liveliness(node: WorldNode, vid: int, kind: zenoh.SampleKind) -> None:
    """Agent ``vid``'s token appears (PUT) or goes (DELETE), as zenoh tells the world."""
    node._on_agent_liveliness(cast(Any, FakeSample(KEYS.alive_agent(vid), FakePayload(b""), kind)))


def reply(node: WorldNode, vid: int, tick: int = TICK, state: bytes | None = None) -> None:
    """Agent ``vid``'s reply to ``tick`` (carrying ``state``), as zenoh hands it to the world."""
    payload = msg.encode_control_input(ControlInput(id=vid, u=None, tick=tick), state)
    node._on_control(cast(Any, FakeSample(KEYS.vehicle_control(vid), FakePayload(payload))))


def lockstep_node(agents: int = 3, timeout: float = 2.0) -> tuple[WorldNode, dict[int, FakePublisher]]:
    """A lockstep world whose agents are all alive and whose tick TICK is open."""
    node = WorldNode(
        cast(Any, None),
        KEYS,
        World(WorldConfig(agents=agents)),
        WorldNodeOptions(clock=ClockMode.LOCKSTEP, lockstep_timeout=timeout),
    )
    pubs = {vid: FakePublisher() for vid in range(1, agents + 1)}
    node._measured_pubs = cast(Any, pubs)
    for vid in pubs:
        liveliness(node, vid, zenoh.SampleKind.PUT)
    assert node.lockstep.open_tick(TICK) == set(pubs)
    assert all(len(p.payloads) == 1 for p in pubs.values())  # the tick's measurements
    return node, pubs


class WatchedCondition(threading.Condition):
    """The clock's condition, telling the test once the world waits on it."""

    def __init__(self, lock: threading.Lock) -> None:
        super().__init__(lock)
        self.waiting = threading.Event()

    def wait(self, timeout: float | None = None) -> bool:
        self.waiting.set()
        return super().wait(timeout)


def once_waiting(node: WorldNode, action: Any) -> tuple[threading.Thread, WatchedCondition]:
    """Run ``action`` on a thread once the world waits for replies: an agent whose reply
    comes while the world waits (the stimulus of the world's wait)."""
    clock = node.lockstep
    cond = WatchedCondition(clock._lock)
    clock._cond = cond

    def run() -> None:
        if cond.waiting.wait(10.0):
            action()

    t = threading.Thread(target=run)
    t.start()
    return t, cond


def test_waits_for_every_expected_reply() -> None:
    node, _ = lockstep_node()

    def reply_all() -> None:
        reply(node, 1, tick=TICK - 1)  # a late reply to the tick before: not this one's
        for vid in (1, 2, 3):
            reply(node, vid)

    t, cond = once_waiting(node, reply_all)
    assert node.lockstep.await_replies({1, 2, 3}, threading.Event()) == set()
    assert cond.waiting.is_set()  # it waited for the replies
    t.join()


def test_an_agent_gone_ends_the_wait_at_once() -> None:
    node, _ = lockstep_node(timeout=30.0)
    reply(node, 1)
    reply(node, 3)

    t, _ = once_waiting(node, lambda: liveliness(node, 2, zenoh.SampleKind.DELETE))
    start = time.monotonic()
    assert node.lockstep.await_replies({1, 2, 3}, threading.Event()) == set()
    assert time.monotonic() - start < 10.0  # at once: long before the 30 s timeout
    t.join()


def test_resends_the_tick_to_the_silent_agent_then_gives_up(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(lockstep, "LOCKSTEP_RESEND", 0.05)
    node, pubs = lockstep_node(timeout=1.5)
    reply(node, 1)
    reply(node, 3)
    assert node.lockstep.await_replies({1, 2, 3}, threading.Event()) == {2}
    assert len(pubs[1].payloads) == 1 and len(pubs[3].payloads) == 1
    resent = [msg.decode_vehicle_measurement(p) for p in pubs[2].payloads[1:]]
    # Every 0.05 s for 1.5 s: up to 29 resends; 2 leave room for a thread kept off the CPU.
    assert len(resent) >= 2 and all(m.id == 2 and m.tick == TICK for m in resent)


def test_a_stop_request_ends_the_wait() -> None:
    node, _ = lockstep_node(timeout=30.0)
    stop = threading.Event()
    t, _ = once_waiting(node, stop.set)
    start = time.monotonic()
    node.lockstep.await_replies({1, 2, 3}, stop)
    assert time.monotonic() - start < 10.0  # at once: long before the 30 s timeout
    t.join()


def test_the_state_a_reply_carries_rides_with_the_next_tick_once() -> None:
    """In lockstep the world relays the state each reply carries, which it has when the
    reply lets time advance (it does not subscribe to the copy on agent/<id>/state, for
    observers, which could come after the reply); an agent asked again sends the same
    reply, and its state still goes once."""
    node, pubs = lockstep_node()
    node._relaying = True
    reply(node, 1, state=b"state-1")
    reply(node, 1, state=b"state-1")  # asked again: the same reply
    reply(node, 2, state=b"state-2")
    reply(node, 3, tick=TICK - 1, state=b"state-3, late")  # a reply to the tick before
    reply(node, 3)
    assert node.lockstep.await_replies({1, 2, 3}, threading.Event()) == set()
    node.lockstep.open_tick(TICK + 1)
    heard = {vid: dict(msg.decode_measurement_and_radio(p.payloads[-1])[1]) for vid, p in pubs.items()}
    assert heard == {1: {2: b"state-2"}, 2: {1: b"state-1"}, 3: {1: b"state-1", 2: b"state-2"}}
    assert node.medium.superseded == 0
