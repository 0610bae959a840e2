"""The agent's control loop without a network, fed through the agent's measurement
callback: in lockstep, a tick the world asks for again (its resend of a measurement
whose reply it has not had) gets the same reply, byte for byte, and the controller
does not step twice on it; in real time, a tick whose time the world holds (a world
behind real time) steps nothing and puts nothing; a get of the agent's state is
answered with the state it last put."""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, cast

import pytest

from uavswarm.agent import loop as loop_module
from uavswarm.agent.config import AgentConfig
from uavswarm.agent.controller import AgentController, Measurement, Neighbour, StepOutput
from uavswarm.agent.loop import ControlLoop, Publishers
from uavswarm.agent.node import AgentNode, NodeOptions, RadioMode
from uavswarm.common import messages as msg
from uavswarm.common.clock import ClockMode, PeriodicClock
from uavswarm.common.keys import Keys
from uavswarm.core.types import AgentMode, AgentState, VehicleMeasurement, VehicleStatus

from .fakes import FakePayload, FakePublisher, FakeSample

KEYS = Keys("t")
ID = 2


@dataclass
class CountingController(AgentController):
    steps: int = 0

    def step(
        self, now: float, measurement: Measurement | None, neighbours: Mapping[int, Neighbour]
    ) -> StepOutput:
        self.steps += 1
        return super().step(now, measurement, neighbours)


def measured(node: AgentNode, tick: int, lockstep: bool = True) -> None:
    """The world's measurement of tick ``tick`` (a hovering vehicle), as zenoh hands it to the agent."""
    m = VehicleMeasurement(
        id=ID,
        t=0.01 * tick,
        pos=(0.5, 0.0, 0.8),
        vel=(0.0, 0.0, 0.0),
        euler=(0.0, 0.0, 0.0),
        status=VehicleStatus.FLYING,
        tick=tick if lockstep else None,
    )
    payload = FakePayload(msg.encode_vehicle_measurement(m))
    node._on_measurement(cast(Any, FakeSample(KEYS.vehicle_measured(ID), payload)))


def lockstep_loop() -> tuple[AgentNode, CountingController, dict[str, FakePublisher], ControlLoop]:
    controller = CountingController(AgentConfig(id=ID))
    node = AgentNode(cast(Any, None), KEYS, controller, NodeOptions(clock=ClockMode.LOCKSTEP))
    pubs = {"state": FakePublisher(), "control": FakePublisher(), "diag": FakePublisher()}
    loop = ControlLoop(node, Publishers(**cast(Any, pubs)), lockstep=True, carry_state=True)
    return node, controller, pubs, loop


def test_no_measurement_no_tick() -> None:
    _, controller, pubs, loop = lockstep_loop()
    assert loop.iterate(threading.Event())  # waits for a measurement, none comes
    assert controller.steps == 0 and not pubs["control"].payloads and not pubs["state"].payloads


def test_a_resent_tick_gets_the_same_reply_and_the_controller_steps_once() -> None:
    node, controller, pubs, loop = lockstep_loop()
    stop = threading.Event()
    measured(node, 5)
    assert loop.iterate(stop)
    assert controller.steps == 1
    (reply,) = pubs["control"].payloads
    assert msg.decode_control_input(reply).tick == 5
    assert msg.decode_control_input(reply).u is not None  # a vehicle in the air: a command
    assert msg.decode_control_input(reply).t == 0.01 * 5  # the measurement it answers
    assert len(pubs["state"].payloads) == 1
    # The reply carries the state put for the observers: the world relays that one.
    assert msg.decode_control_and_state(reply)[1] == pubs["state"].payloads[0]

    measured(node, 5)  # the world asks again
    assert loop.iterate(stop)
    assert controller.steps == 1
    assert pubs["control"].payloads == [reply, reply]
    assert len(pubs["state"].payloads) == 1  # only the reply goes again

    measured(node, 6)
    assert loop.iterate(stop)
    assert controller.steps == 2
    assert msg.decode_control_input(pubs["control"].payloads[-1]).tick == 6
    assert len(pubs["state"].payloads) == 2


class FakeQuery:
    def __init__(self) -> None:
        self.replies: list[tuple[str, bytes]] = []

    def reply(self, key: str, payload: bytes) -> None:
        self.replies.append((key, payload))


def test_a_get_of_the_state_is_answered_with_the_latest_state_put() -> None:
    """An observer reads the swarm with a get of agent/<id>/state: the state last put,
    byte for byte, on the agent's own key; nothing before the first."""
    node, _, pubs, _ = lockstep_loop()
    before = FakeQuery()
    node._on_state_query(cast(Any, before))
    assert before.replies == []
    for tick in (3, 4):
        measured(node, tick)
    query = FakeQuery()
    node._on_state_query(cast(Any, query))
    assert query.replies == [(KEYS.agent_state(ID), pubs["state"].payloads[-1])]
    assert msg.decode_agent_state(query.replies[0][1]).t == 0.04


def test_lockstep_steps_the_tick_as_the_measurement_comes() -> None:
    """On the callback's thread: the reply is out before the loop's own thread runs."""
    node, controller, pubs, _ = lockstep_loop()
    measured(node, 3)
    assert controller.steps == 1
    assert msg.decode_control_input(pubs["control"].payloads[-1]).tick == 3


def state(i: int, x: float | None = None, sent: float | None = None) -> bytes:
    """Agent ``i``'s state payload, hovering at (``x``, 0) (x = i by default)."""
    x = float(i) if x is None else x
    return msg.encode_agent_state(
        AgentState(
            id=i, t=0.0, pos=(x, 0.0, 0.8), vel=(0.0, 0.0, 0.0), phase=0.0,
            mode=AgentMode.HOVERING, ref=(x, 0.0, 0.8), command=None, sent=sent,
        )
    )  # fmt: skip


def test_a_bad_state_with_the_measurement_is_counted_alone_and_the_rest_heard() -> None:
    """The states the world's radio delivers with a measurement: one that does not
    decode and one whose id is not its sender's are each dropped and counted under
    "<key> radio from <sender>"; the good one is heard and the tick still answered."""
    node, controller, pubs, _ = lockstep_loop()
    m = VehicleMeasurement(
        id=ID, t=0.03, pos=(0.5, 0.0, 0.8), vel=(0.0, 0.0, 0.0), euler=(0.0, 0.0, 0.0),
        status=VehicleStatus.FLYING, tick=3,
    )  # fmt: skip
    radio = [(1, state(1)), (3, b"\xc1 not msgpack"), (4, state(5))]
    payload = FakePayload(msg.encode_vehicle_measurement(m, radio))
    node._on_measurement(cast(Any, FakeSample(KEYS.vehicle_measured(ID), payload)))
    key = KEYS.vehicle_measured(ID)
    assert dict(node.rejects.snapshot()) == {f"{key} radio from 3": 1, f"{key} radio from 4": 1}
    assert set(node.snapshot(0.03, None)[1]) == {1}
    assert controller.steps == 1
    assert msg.decode_control_input(pubs["control"].payloads[-1]).tick == 3


def test_the_direct_radio_hears_the_peers_in_range_and_not_itself() -> None:
    """Direct radio with a range: nothing is heard before the vehicle's own position is
    known; then a peer within the range is heard, one beyond it and the agent's own
    state are not.  Each peer's state counts its latency, kept or not (3 of them)."""
    controller = AgentController(AgentConfig(id=ID))
    node = AgentNode(cast(Any, None), KEYS, controller, NodeOptions(radio=RadioMode.DIRECT, direct_range=1.0))

    def heard(i: int, x: float) -> None:
        sample = FakeSample(KEYS.agent_state(i), FakePayload(state(i, x, sent=time.monotonic())))
        node._on_radio(cast(Any, sample))

    heard(1, 0.0)
    assert node.snapshot(0.0, None)[1] == {}
    measured(node, 1, lockstep=False)  # at (0.5, 0)
    for i, x in ((1, 0.0), (3, 2.0), (ID, 0.5)):
        heard(i, x)
    assert set(node.snapshot(0.0, None)[1]) == {1}
    latency = node.latency.window()
    assert latency is not None and latency.count == 3 and 0.0 <= latency.max < 1.0
    assert dict(node.rejects.snapshot()) == {}


@dataclass
class FailingController(AgentController):
    def step(
        self, now: float, measurement: Measurement | None, neighbours: Mapping[int, Neighbour]
    ) -> StepOutput:
        raise ArithmeticError("the law diverged")


def test_what_a_tick_in_the_callback_raises_the_loop_raises() -> None:
    node = AgentNode(
        cast(Any, None), KEYS, FailingController(AgentConfig(id=ID)), NodeOptions(clock=ClockMode.LOCKSTEP)
    )
    pubs = {"state": FakePublisher(), "control": FakePublisher(), "diag": FakePublisher()}
    loop = ControlLoop(node, Publishers(**cast(Any, pubs)), lockstep=True, carry_state=True)
    measured(node, 1)  # zenoh's thread: the callback must not die of it
    assert not pubs["control"].payloads
    with pytest.raises(ArithmeticError, match="diverged"):
        loop.iterate(threading.Event())
    measured(node, 2)  # the loop is over: no further tick
    assert not pubs["control"].payloads


def real_time_loop(
    monkeypatch: pytest.MonkeyPatch,
) -> tuple[AgentNode, CountingController, dict[str, FakePublisher], ControlLoop]:
    """A real-time loop that has had measurement 1, on a wall made of its sleeps (skipped)
    and of its waits for the world alone: it runs its periods at once, and a test thread
    kept from a CPU for longer than a period finds no late tick."""
    monkeypatch.setattr(loop_module, "HOLD_WAIT", 0.01)
    controller = CountingController(AgentConfig(id=ID))
    node = AgentNode(cast(Any, None), KEYS, controller, NodeOptions())
    pubs = {"state": FakePublisher(), "control": FakePublisher(), "diag": FakePublisher()}
    loop = ControlLoop(node, Publishers(**cast(Any, pubs)), lockstep=False, carry_state=True)
    skipped = [0.0]

    def sleep(seconds: float) -> None:
        skipped[0] += seconds

    wait_measurement = node.wait_measurement

    def waited(seen: int, timeout: float) -> bool:
        started = time.monotonic()
        came = wait_measurement(seen, timeout)
        skipped[0] += time.monotonic() - started
        return came

    monkeypatch.setattr(node, "wait_measurement", waited)
    measured(node, 1, lockstep=False)
    wall = time.monotonic()
    loop.clock = PeriodicClock(0.01, now=lambda: wall + skipped[0], sleep=sleep)
    return node, controller, pubs, loop


def test_behind_real_time_each_measurement_is_stepped_on_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """A world whose time runs behind real time: a tick between two measurements steps
    nothing and waits for the next, though the controller's time could still go up to
    two periods past the one stepped on; so each measurement is stepped on once."""
    node, controller, pubs, loop = real_time_loop(monkeypatch)
    stop = threading.Event()
    loop._paced.behind = True  # as found from the measurements' pace (test_source_paced_clock.py)
    for k in range(2, 12):
        for _ in range(3):
            assert loop.iterate(stop)
        assert controller.steps == k - 1
        measured(node, k, lockstep=False)
    assert len(pubs["control"].payloads) == len(pubs["state"].payloads) == 10
    assert loop.clock.late == 0


def test_real_time_steps_nothing_while_the_world_holds_the_time(monkeypatch: pytest.MonkeyPatch) -> None:
    """A world at a standstill (its measurements' time not moving): the controller's
    time goes at most two periods past the newest measurement, then the ticks are
    idle, with nothing put, each waiting for the world's next measurement; with it
    the loop steps again; a stop is stepped at once, the landing then with the world."""
    node, controller, pubs, loop = real_time_loop(monkeypatch)
    stop = threading.Event()
    for _ in range(10):
        assert loop.iterate(stop)
    stepped = controller.steps
    assert 1 <= stepped <= 3  # up to the lead of two periods
    assert len(pubs["control"].payloads) == len(pubs["state"].payloads) == stepped
    assert loop.clock.late == 0  # waiting for the world is not a late tick
    held = node.control_now

    measured(node, 2, lockstep=False)  # the world moves on by one period
    for _ in range(5):
        assert loop.iterate(stop)
    assert controller.steps == stepped + 1
    assert node.control_now == pytest.approx(held + 0.01)
    assert len(pubs["control"].payloads) == stepped + 1

    # Held, the loop waits for the measurement, not for its timeout.
    monkeypatch.setattr(loop_module, "HOLD_WAIT", 30.0)
    world = threading.Timer(0.05, measured, (node, 3), {"lockstep": False})
    world.start()
    started = time.monotonic()
    assert loop.iterate(stop)  # held: returns when measurement 3 comes
    world.join()
    assert time.monotonic() - started < 30.0
    assert controller.steps == stepped + 1
    assert loop.iterate(stop)
    assert controller.steps == stepped + 2  # the tick that came with it

    monkeypatch.setattr(loop_module, "HOLD_WAIT", 0.01)
    stop.set()
    assert loop.iterate(stop)
    assert controller.steps == stepped + 3  # a stop is stepped (the landing is asked for)
    assert loop.iterate(stop)
    assert controller.steps == stepped + 3  # and the landing waits for the world too
