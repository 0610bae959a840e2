"""The operator's view of a swarm without a network: not recording, a reading of the
agents' states asks them for their latest (a get of agent/*/state), at most every
ASK_EVERY, and waits a bounded time for the answers of the live agents that answered
the asking before; the newest answer of each live agent is kept and an answer on a key
that names no agent refused. Recording, the states come from a subscription to every
state and nothing is asked."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, cast

import pytest
import zenoh

from uavswarm.common import messages as msg
from uavswarm.common.keys import Keys
from uavswarm.common.wire import MAX_EPOCH
from uavswarm.core.formation import Formation, Shape
from uavswarm.core.types import AgentMode, AgentState, FormationCommand
from uavswarm.operator import observer as observer_module
from uavswarm.operator.observer import EpochsExhaustedError, SwarmObserver

from .fakes import FakePayload, FakeSample

KEYS = Keys("t")


@dataclass
class FakeReply:
    ok: FakeSample | None


@dataclass
class AskingSession:
    """A session that keeps each get's key, options and answer callback; ``answer``
    (optional) runs inside ``get``, as an agent answering at once would."""

    gets: list[tuple[str, dict[str, Any], Callable[[Any], None]]] = field(default_factory=list)
    answer: Callable[[Callable[[Any], None]], None] | None = None
    subscribed: list[str] = field(default_factory=list)

    def get(self, key: str, callback: Callable[[Any], None], **options: Any) -> None:
        self.gets.append((key, options, callback))
        if self.answer is not None:
            self.answer(callback)

    def declare_subscriber(self, key: str, _handler: object) -> object:
        self.subscribed.append(key)
        return object()


def state(vid: int, t: float) -> bytes:
    s = AgentState(
        id=vid, t=t, pos=(float(vid), 0.0, 1.0), vel=(0.0, 0.0, 0.0), phase=0.0,
        mode=AgentMode.HOVERING, ref=(float(vid), 0.0, 1.0), command=None,
    )  # fmt: skip
    return msg.encode_agent_state(s)


def answer(vid: int, t: float, key: str | None = None) -> FakeReply:
    return FakeReply(FakeSample(key or KEYS.agent_state(vid), FakePayload(state(vid, t))))


def observer(session: AskingSession, alive: set[int]) -> SwarmObserver:
    obs = SwarmObserver(cast(Any, session), KEYS)
    obs.alive_agents = set(alive)
    return obs


def test_a_reading_asks_every_agent_and_keeps_the_live_agents_answers(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(observer_module, "ASK_WAIT", 0.05)  # agent 2 never answers

    def agents_answer(callback: Callable[[Any], None]) -> None:
        callback(answer(1, 1.0))
        callback(answer(3, 1.0))  # no liveliness token: not live
        callback(answer(1, 9.0, KEYS.agent_state(1).replace("/1/", "/01/")))  # names no agent
        callback(FakeReply(None))  # an error reply: nothing

    session = AskingSession(answer=agents_answer)
    obs = observer(session, {1, 2})
    states = obs.live_states()
    assert {i: s.t for i, s in states.items()} == {1: 1.0}
    assert obs.rejects.total == 1
    ((key, options, _),) = session.gets
    assert key == KEYS.agent_state_any
    assert options["target"] == zenoh.QueryTarget.ALL
    assert options["consolidation"] == zenoh.ConsolidationMode.NONE
    assert session.subscribed == []  # no state comes unasked


def test_readings_within_ask_every_have_the_last_answers_and_ask_nothing(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(observer_module, "ASK_EVERY", 60.0)
    t = [1.0]

    def agents_answer(callback: Callable[[Any], None]) -> None:
        for vid in (1, 2):
            callback(answer(vid, t[0]))

    session = AskingSession(answer=agents_answer)
    obs = observer(session, {1, 2})
    first = obs.live_states()
    t[0] = 2.0
    assert obs.live_states() == first and len(session.gets) == 1
    monkeypatch.setattr(observer_module, "ASK_EVERY", 0.0)
    assert {s.t for s in obs.live_states().values()} == {2.0} and len(session.gets) == 2


def test_an_asking_waits_for_answers_that_come_later_and_no_longer_than_ask_wait(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(observer_module, "ASK_WAIT", 30.0)

    def later(callback: Callable[[Any], None]) -> None:
        def run() -> None:
            # zenoh's thread: the reading holds the observer's lock while it asks, so
            # these answers land only once it waits for them.
            for vid in (1, 2):
                callback(answer(vid, 1.0))

        threading.Thread(target=run).start()

    obs = observer(AskingSession(answer=later), {1, 2})
    t0 = time.monotonic()
    assert set(obs.live_states()) == {1, 2}
    assert time.monotonic() - t0 < 20.0  # released by the last live agent's answer, not the bound

    monkeypatch.setattr(observer_module, "ASK_WAIT", 0.1)
    silent = observer(AskingSession(), {1})
    t0 = time.monotonic()
    assert silent.live_states() == {}
    assert 0.1 <= time.monotonic() - t0 < 20.0  # the bound, not the 30 s before it


def test_an_agent_silent_at_one_asking_is_not_waited_for_at_the_next(monkeypatch: pytest.MonkeyPatch) -> None:
    """A frozen agent holds one reading for ASK_WAIT, not every reading; once it answers
    again it is waited for again."""
    monkeypatch.setattr(observer_module, "ASK_EVERY", 0.0)
    monkeypatch.setattr(observer_module, "ASK_WAIT", 0.3)
    answering = {1}

    def agents_answer(callback: Callable[[Any], None]) -> None:
        for vid in sorted(answering):
            callback(answer(vid, 1.0))

    obs = observer(AskingSession(answer=agents_answer), {1, 2})

    def reading() -> tuple[set[int], float]:
        t0 = time.monotonic()
        return set(obs.live_states()), time.monotonic() - t0

    states, took = reading()
    assert states == {1} and took >= 0.3  # the first asking waits for every live agent
    monkeypatch.setattr(observer_module, "ASK_WAIT", 30.0)
    states, took = reading()
    assert states == {1} and took < 20.0  # 2 did not answer the last: not waited for
    answering.add(2)
    assert reading()[0] == {1, 2}
    monkeypatch.setattr(observer_module, "ASK_WAIT", 0.3)
    answering.discard(2)
    states, took = reading()
    assert 1 in states and took >= 0.3  # 2 answered the last: waited for again


def test_an_agent_gone_is_not_live() -> None:
    obs = observer(AskingSession(answer=lambda cb: cb(answer(1, 1.0))), {1})
    assert set(obs.live_states()) == {1}
    obs._on_agent_alive(cast(Any, FakeSample(KEYS.alive_agent(1), FakePayload(b""), zenoh.SampleKind.DELETE)))
    assert obs.live_states() == {}


def test_recording_takes_every_state_as_it_comes_and_asks_nothing() -> None:
    session = AskingSession()
    obs = observer(session, {1})
    obs.record = True
    assert session.subscribed == [KEYS.agent_state_any]
    obs._on_state(cast(Any, FakeSample(KEYS.agent_state(1), FakePayload(state(1, 1.0)))))
    obs._on_answer(cast(Any, answer(1, 0.5)))  # a late answer to an earlier reading: not kept
    assert {i: s.t for i, s in obs.live_states().items()} == {1: 1.0}
    assert session.gets == [] and len(obs.state_log) == 1


@dataclass
class PuttingSession(AskingSession):
    puts: list[tuple[str, bytes]] = field(default_factory=list)

    def put(self, key: str, payload: bytes) -> None:
        self.puts.append((key, payload))


def test_a_command_newer_than_the_largest_epoch_is_refused_and_nothing_put() -> None:
    circle = Formation(shape=Shape.CIRCLE, radius=1.0)

    def applied(epoch: int) -> bytes:
        s = AgentState(
            id=1, t=1.0, pos=(1.0, 0.0, 1.0), vel=(0.0, 0.0, 0.0), phase=0.0, mode=AgentMode.IN_FORMATION,
            ref=(1.0, 0.0, 1.0), command=FormationCommand(epoch=epoch, formation=circle),
        )  # fmt: skip
        return msg.encode_agent_state(s)

    for newest, refused in ((MAX_EPOCH - 1, False), (MAX_EPOCH, True)):
        payload = applied(newest)
        session = PuttingSession(
            answer=lambda callback, p=payload: callback(
                FakeReply(FakeSample(KEYS.agent_state(1), FakePayload(p)))
            )
        )
        obs = observer(session, {1})
        if refused:
            with pytest.raises(EpochsExhaustedError, match=f"epoch {MAX_EPOCH}, the largest there is"):
                obs.command(circle)
            assert session.puts == []
        else:
            assert obs.command(circle).epoch == MAX_EPOCH  # one more than the newest: the last there is
            ((key, put),) = session.puts
            assert key == KEYS.formation_command and msg.decode_formation_command(put).epoch == MAX_EPOCH
