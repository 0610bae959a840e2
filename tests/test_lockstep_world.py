"""The world's lockstep wait, without a network: who it waits for, when it resends,
and that an agent that leaves (its liveliness token gone) ends the wait at once."""

from __future__ import annotations

import threading
import time
from typing import Any, cast

import pytest

from uavswarm.common import messages as msg
from uavswarm.common.keys import Keys
from uavswarm.world import node as world_node
from uavswarm.world.node import ClockMode, WorldNode, WorldNodeOptions
from uavswarm.world.sim import World, WorldConfig


class FakePublisher:
    def __init__(self) -> None:
        self.payloads: list[bytes] = []

    def put(self, payload: bytes) -> None:
        self.payloads.append(payload)


def lockstep_node(agents: int = 3, timeout: float = 2.0) -> tuple[WorldNode, dict[int, FakePublisher]]:
    node = WorldNode(
        cast(Any, None),
        Keys("t"),
        World(WorldConfig(agents=agents)),
        WorldNodeOptions(clock=ClockMode.LOCKSTEP, lockstep_timeout=timeout),
    )
    pubs = {vid: FakePublisher() for vid in range(1, agents + 1)}
    node._measured_pubs = cast(Any, pubs)
    node._alive = set(pubs)
    node._tick = 7
    return node, pubs


class WatchedCondition(threading.Condition):
    """The world's tick condition, telling the test once the world waits on it."""

    def __init__(self, lock: threading.Lock) -> None:
        super().__init__(lock)
        self.waiting = threading.Event()

    def wait(self, timeout: float | None = None) -> bool:
        self.waiting.set()
        return super().wait(timeout)


def once_waiting(node: WorldNode, action: Any) -> tuple[threading.Thread, WatchedCondition]:
    """Run ``action`` on a thread once the world waits for replies: an agent whose reply
    comes while the world waits (the stimulus of the world's wait)."""
    cond = WatchedCondition(node._lock)
    node._tick_cond = cond

    def run() -> None:
        if cond.waiting.wait(10.0):
            action()

    t = threading.Thread(target=run)
    t.start()
    return t, cond


def test_waits_for_every_expected_reply() -> None:
    node, _ = lockstep_node()

    def reply_all() -> None:
        with node._lock:
            node._replied |= {1, 2, 3}
            node._tick_cond.notify_all()

    t, cond = once_waiting(node, reply_all)
    assert node._await_replies({1, 2, 3}, threading.Event()) == set()
    assert cond.waiting.is_set()  # it waited for the replies
    t.join()


def test_an_agent_gone_ends_the_wait_at_once() -> None:
    node, _ = lockstep_node(timeout=30.0)
    node._replied = {1, 3}

    def agent_2_gone() -> None:
        with node._lock:
            node._alive.discard(2)
            node._tick_cond.notify_all()

    t, _ = once_waiting(node, agent_2_gone)
    start = time.monotonic()
    assert node._await_replies({1, 2, 3}, threading.Event()) == set()
    assert time.monotonic() - start < 1.0
    t.join()


def test_resends_the_tick_to_the_silent_agent_then_gives_up(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(world_node, "LOCKSTEP_RESEND", 0.05)
    node, pubs = lockstep_node(timeout=0.3)
    node._replied = {1, 3}
    assert node._await_replies({1, 2, 3}, threading.Event()) == {2}
    assert not pubs[1].payloads and not pubs[3].payloads
    resent = [msg.decode_vehicle_measurement(p) for p in pubs[2].payloads]
    assert len(resent) >= 3 and all(m.id == 2 and m.tick == 7 for m in resent)


def test_a_stop_request_ends_the_wait() -> None:
    node, _ = lockstep_node(timeout=30.0)
    stop = threading.Event()
    t, _ = once_waiting(node, stop.set)
    start = time.monotonic()
    node._await_replies({1, 2, 3}, stop)
    assert time.monotonic() - start < 1.0
    t.join()
