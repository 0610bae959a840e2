"""operator/inuse.py against a fake session: what counts as a running swarm, and how
long the check waits for zenoh's discovery (a real swarm: tests/system/test_swarm_in_use.py)."""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field

import pytest

from uavswarm.common.keys import Keys
from uavswarm.operator.inuse import Answered, SwarmRunningError, answering, refuse_running, settle

KEYS = Keys("s")


@dataclass
class FakeInfo:
    peers: itertools.count[int] | None = None
    """A new peer at every look when set; else none, ever."""

    def peers_zid(self) -> list[str]:
        return [str(next(self.peers))] if self.peers is not None else []

    def routers_zid(self) -> list[str]:
        return []


@dataclass
class Sample:
    key_expr: str


@dataclass
class Reply:
    ok: Sample | None


@dataclass
class FakeSession:
    tokens: list[str] = field(default_factory=list)
    info: FakeInfo = field(default_factory=FakeInfo)
    asked: list[str] = field(default_factory=list)

    def liveliness(self) -> FakeSession:
        return self

    def get(self, key: str, timeout: float) -> list[Reply]:
        self.asked.append(key)
        return [Reply(None), *(Reply(Sample(t)) for t in self.tokens)]


def test_the_world_and_the_agents_answer_and_an_observer_does_not_count() -> None:
    tokens = [KEYS.alive_agent(3), KEYS.alive_observer("abc"), KEYS.alive_world, KEYS.alive_agent(1)]
    session = FakeSession(tokens)
    found = answering(session, KEYS)  # type: ignore[arg-type]
    assert session.asked == [KEYS.alive_any]
    assert found == Answered(world=True, agents=(1, 3)) and found.describe() == "its world and agents 1, 3"
    with pytest.raises(SwarmRunningError, match=r"^swarm s is already running: its world and agents 1, 3 "):
        refuse_running(session, KEYS)  # type: ignore[arg-type]


def test_agents_whose_world_is_gone_still_make_a_running_swarm() -> None:
    """A world restarting (or crashed) leaves its agents flying on the swarm's keys."""
    session = FakeSession([KEYS.alive_agent(2)])
    with pytest.raises(SwarmRunningError, match="running: agents 2 \\(no world\\) answered"):
        refuse_running(session, KEYS)  # type: ignore[arg-type]


def test_an_observer_alone_or_nothing_is_no_swarm() -> None:
    for tokens in ([], [KEYS.alive_observer("abc")], ["swarm/other/alive/world"]):
        found = answering(FakeSession(tokens), KEYS)  # type: ignore[arg-type]
        assert not found, tokens
        refuse_running(FakeSession(tokens), KEYS)  # type: ignore[arg-type]


def test_discovery_settles_once_the_connections_hold_and_never_waits_past_its_bound() -> None:
    began = time.monotonic()
    settle(FakeSession(), settle_s=0.1, limit=5.0)  # type: ignore[arg-type]
    assert 0.1 <= time.monotonic() - began < 2.0
    began = time.monotonic()
    settle(FakeSession(info=FakeInfo(itertools.count())), settle_s=0.1, limit=0.3)  # type: ignore[arg-type]
    assert 0.3 <= time.monotonic() - began < 2.0  # a new peer at every look: the bound ends it
