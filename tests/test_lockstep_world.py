"""The world's lockstep clock, without a network, driven through the world's callbacks:
the reply that completes a tick steps it and opens the next on its own thread; the
supervisor resends to a silent agent and goes on without it after the timeout; an
agent that leaves (its liveliness token gone) ends the wait at once."""

from __future__ import annotations

import logging
import threading
import time
from typing import Any, cast

import numpy as np
import pytest
import zenoh

from uavswarm.common import messages as msg
from uavswarm.common.clock import ClockMode
from uavswarm.common.keys import Keys
from uavswarm.core.types import ControlInput
from uavswarm.operator import cli as operator_cli
from uavswarm.world import cli as world_cli
from uavswarm.world import lockstep
from uavswarm.world.node import WorldNode
from uavswarm.world.options import WorldNodeOptions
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


def lockstep_node(
    agents: int = 3, timeout: float = 2.0, real_time_factor: float | None = None
) -> tuple[WorldNode, dict[int, FakePublisher]]:
    """A lockstep world whose agents are all alive and whose tick TICK is open."""
    node = WorldNode(
        cast(Any, None),
        KEYS,
        World(WorldConfig(agents=agents)),
        WorldNodeOptions(
            clock=ClockMode.LOCKSTEP, lockstep_timeout=timeout, real_time_factor=real_time_factor
        ),
    )
    pubs = {vid: FakePublisher() for vid in range(1, agents + 1)}
    node._measured_pubs = cast(Any, pubs)
    node._truth_pub = node._diag_pub = cast(Any, FakePublisher())
    for vid in pubs:
        liveliness(node, vid, zenoh.SampleKind.PUT)
    assert node.lockstep.open_tick(TICK) == set(pubs)
    assert all(len(p.payloads) == 1 for p in pubs.values())  # the tick's measurements
    return node, pubs


def ticks(pub: FakePublisher) -> list[int | None]:
    """The ticks of the measurements put to one agent."""
    return [msg.decode_vehicle_measurement(p).tick for p in pub.payloads]


def supervised(node: WorldNode, stop: threading.Event | None = None, within: float = 10.0) -> set[int]:
    """The supervisor's steps until one does something (a tick closed, or time out)."""
    deadline = time.monotonic() + within
    before = node.lockstep._next
    gone: set[int] = set()
    while node.lockstep._next == before and time.monotonic() < deadline:
        gone |= node.lockstep.supervise(stop or threading.Event(), 0.01)
    return gone


def test_an_agent_token_for_no_vehicle_of_the_world_is_counted_and_not_waited_for() -> None:
    node = WorldNode(
        cast(Any, None), KEYS, World(WorldConfig(agents=2)), WorldNodeOptions(clock=ClockMode.LOCKSTEP)
    )
    for vid in (1, 999, 2):
        liveliness(node, vid, zenoh.SampleKind.PUT)
    assert node.lockstep._alive == {1, 2}
    liveliness(node, 999, zenoh.SampleKind.DELETE)
    assert dict(node.rejects.counts) == {KEYS.alive_agent(999): 2}


def test_the_last_reply_steps_the_tick_and_opens_the_next() -> None:
    node, pubs = lockstep_node()
    t0 = node.world.t
    reply(node, 1, tick=TICK - 1)  # a late reply to the tick before: not this one's
    reply(node, 1)
    reply(node, 2)
    assert node.world.t == t0 and all(ticks(p) == [TICK] for p in pubs.values())
    reply(node, 3)
    assert node.world.t == pytest.approx(t0 + 0.01)
    assert all(ticks(p) == [TICK, TICK + 1] for p in pubs.values())


def test_an_agent_gone_ends_the_wait_at_once() -> None:
    node, pubs = lockstep_node(timeout=30.0)
    reply(node, 1)
    reply(node, 3)
    liveliness(node, 2, zenoh.SampleKind.DELETE)
    start = time.monotonic()
    assert supervised(node) == set()
    assert time.monotonic() - start < 10.0  # at once: long before the 30 s timeout
    assert ticks(pubs[1]) == [TICK, TICK + 1]  # the tick went on without 2


def test_resends_the_tick_to_the_silent_agent_then_gives_up(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(lockstep, "LOCKSTEP_RESEND", 0.05)
    node, pubs = lockstep_node(timeout=1.5)
    reply(node, 1)
    reply(node, 3)
    assert supervised(node) == {2}
    assert ticks(pubs[1]) == [TICK, TICK + 1] and ticks(pubs[3]) == [TICK, TICK + 1]
    *resent, last = ticks(pubs[2])[1:]
    # Every 0.05 s for 1.5 s: up to 29 resends; 2 leave room for a thread kept off the CPU.
    assert len(resent) >= 2 and set(resent) == {TICK} and last == TICK + 1


def test_an_agent_gone_on_without_is_not_waited_for_until_it_replies(monkeypatch: pytest.MonkeyPatch) -> None:
    """A frozen agent (alive, silent) holds up the tick that times out, not the ticks after
    it: they go on without it, its measurements still going to it; its first reply puts it
    back in the wait from the next tick on."""
    monkeypatch.setattr(lockstep, "LOCKSTEP_RESEND", 0.05)
    node, pubs = lockstep_node(timeout=0.3)
    reply(node, 1)
    reply(node, 3)
    assert supervised(node) == {2}  # TICK went on without 2 after the timeout
    reply(node, 1, tick=TICK + 1)
    reply(node, 3, tick=TICK + 1)  # TICK + 1 does not wait for 2: TICK + 2 opens at once
    assert all(ticks(p)[-1] == TICK + 2 for p in pubs.values())  # 2 still gets its measurements
    reply(node, 2, tick=TICK + 2)  # 2 is back
    reply(node, 1, tick=TICK + 2)
    reply(node, 3, tick=TICK + 2)
    assert ticks(pubs[1])[-1] == TICK + 3
    reply(node, 1, tick=TICK + 3)
    reply(node, 3, tick=TICK + 3)
    assert ticks(pubs[1])[-1] == TICK + 3  # TICK + 3 waits for 2 again
    reply(node, 2, tick=TICK + 3)
    assert ticks(pubs[1])[-1] == TICK + 4


def test_a_stop_request_ends_the_clock() -> None:
    node, _ = lockstep_node(timeout=30.0)
    stop = threading.Event()
    t = threading.Thread(target=node.lockstep.run, args=(stop,))
    t.start()
    stop.set()
    t.join(10.0)
    assert not t.is_alive()  # long before the 30 s timeout
    reply(node, 1)
    reply(node, 2)
    reply(node, 3)
    assert node.world.t == 0.0  # the clock has ended: no tick opens


def test_what_a_tick_raises_on_a_replys_thread_the_supervisor_raises(monkeypatch: pytest.MonkeyPatch) -> None:
    node, _ = lockstep_node(timeout=30.0)

    def broken(steps: int) -> None:
        raise FloatingPointError("the physics diverged")

    monkeypatch.setattr(node, "advance", broken)
    for vid in (1, 2, 3):
        reply(node, vid)  # zenoh's thread: it must not die of it
    with pytest.raises(FloatingPointError, match="diverged"):
        node.lockstep.supervise(threading.Event(), 0.01)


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
    reply(node, 3)  # the last: tick TICK + 1 opens
    heard = {vid: dict(msg.decode_measurement_and_radio(p.payloads[-1])[1]) for vid, p in pubs.items()}
    assert heard == {1: {2: b"state-2"}, 2: {1: b"state-1"}, 3: {1: b"state-1", 2: b"state-2"}}
    assert node.medium.superseded == 0


def test_a_paced_tick_answered_early_opens_when_due() -> None:
    """Paced at real time: the agents answer at once, so the next tick is early; the
    supervisor opens it a period after this one opened, not the reply's thread."""
    start = time.monotonic()
    node, pubs = lockstep_node(real_time_factor=1.0)
    # The tick opened as if 1 s from now: the answers below are early however long this
    # thread waits for a CPU meanwhile (beside other work a period of 10 ms can pass).
    node.lockstep._paced_at += 1.0
    t0 = node.world.t
    for vid in pubs:
        reply(node, vid)
    assert node.world.t == pytest.approx(t0 + 0.01)  # the period is stepped at once
    assert all(ticks(p) == [TICK] for p in pubs.values())  # the next tick is not open yet
    supervised(node)
    assert time.monotonic() - start >= 0.01
    assert all(ticks(p) == [TICK, TICK + 1] for p in pubs.values())


def test_a_paced_tick_answered_late_opens_at_once() -> None:
    """Paced: answers that took longer than a period set the pace; the reply that
    completes the tick opens the next on its own thread, with no wait."""
    node, pubs = lockstep_node(real_time_factor=1.0)
    node.lockstep._paced_at -= 0.05  # the tick was due 50 ms ago: its answers are late
    for vid in pubs:
        reply(node, vid)
    assert all(ticks(p) == [TICK, TICK + 1] for p in pubs.values())


def test_paced_ticks_keep_the_factor_of_real_time() -> None:
    """At 2x real time, agents that answer at once: 20 ticks take at least 20 half-periods
    of wall time and step 20 periods of simulated time."""
    start = time.monotonic()  # before tick TICK opens: the pace counts from its opening
    node, pubs = lockstep_node(real_time_factor=2.0)
    t0 = node.world.t
    stop = threading.Event()

    def supervise() -> None:
        while not stop.is_set():
            node.lockstep.supervise(stop, 0.01)

    supervisor = threading.Thread(target=supervise)
    supervisor.start()
    try:
        for tick in range(TICK, TICK + 20):
            pubs[1].wait_until(lambda k=tick: ticks(pubs[1])[-1] == k, 10.0)
            for vid in pubs:
                reply(node, vid, tick=tick)
        pubs[1].wait_until(lambda: ticks(pubs[1])[-1] == TICK + 20, 10.0)
        elapsed = time.monotonic() - start
    finally:
        stop.set()
        with node.lockstep._lock:
            node.lockstep._cond.notify_all()
        supervisor.join(10.0)
    assert ticks(pubs[1])[-1] == TICK + 20
    assert node.world.t == pytest.approx(t0 + 0.2)
    assert elapsed >= 20 * 0.005


def test_a_bad_real_time_factor_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ValueError, match=r"real-time factor must be in \[0.01, 1000\], got 0.0"):
        WorldNodeOptions(clock=ClockMode.LOCKSTEP, real_time_factor=0.0)
    with pytest.raises(SystemExit) as exit_:
        operator_cli.main(["up", "--agents", "2", "--real-time-factor", "1"])
    assert exit_.value.code == 2
    assert "--real-time-factor needs --clock lockstep" in capsys.readouterr().err


def test_a_truth_too_large_for_one_message_is_said_once(caplog: pytest.LogCaptureFixture) -> None:
    node = WorldNode(cast(Any, None), KEYS, World(WorldConfig(agents=256)), WorldNodeOptions())
    node._truth_pub = pub = FakePublisher()
    node.world.fleet.pos[:, :2] = np.random.default_rng(1).uniform(-0.5, 0.5, (256, 2))  # every pair linked
    for vid in node.world.ids:
        liveliness(node, vid, zenoh.SampleKind.PUT)
    with caplog.at_level(logging.ERROR, logger="uav-world"):
        node.publish_truth()
        node.publish_truth()
    (said,) = [r.getMessage() for r in caplog.records]
    assert "over the protocol's 65536: observers drop it while the vehicles have 32640 radio links" in said
    assert len(pub.payloads) == 2  # put all the same: a subscriber may take larger messages


def test_a_world_of_more_vehicles_than_its_truth_holds_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        world_cli.main(["--agents", "257"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "--agents must be in [1, 256], got 257: the truth of more vehicles is too large" in err
