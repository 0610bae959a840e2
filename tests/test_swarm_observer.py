"""The operator's view of a swarm without a network: the agent states zenoh kept in the
observer's ring are read when a state is asked for, the newest of each agent kept and
a state on a key that names no agent refused."""

from __future__ import annotations

from collections import deque
from typing import Any, cast

import zenoh

from uavswarm.common import messages as msg
from uavswarm.common.keys import Keys
from uavswarm.core.types import AgentMode, AgentState
from uavswarm.operator.observer import SwarmObserver

from .fakes import FakePayload, FakeSample

KEYS = Keys("t")


class FakeRing:
    """A zenoh ring channel's reading side: the samples kept, oldest first."""

    def __init__(self) -> None:
        self.samples: deque[FakeSample] = deque()

    def try_recv(self) -> FakeSample | None:
        return self.samples.popleft() if self.samples else None


def state(vid: int, t: float) -> bytes:
    s = AgentState(
        id=vid, t=t, pos=(float(vid), 0.0, 1.0), vel=(0.0, 0.0, 0.0), phase=0.0,
        mode=AgentMode.HOVERING, ref=(float(vid), 0.0, 1.0), command=None,
    )  # fmt: skip
    return msg.encode_agent_state(s)


def test_states_kept_in_the_ring_are_read_when_asked_for() -> None:
    obs = SwarmObserver(cast(Any, None), KEYS)
    ring = FakeRing()
    obs._ring = cast(Any, ring)
    obs.alive_agents = {1, 2}
    assert obs.live_states() == {}
    for t in (1.0, 1.01):
        for vid in (1, 2, 3):
            ring.samples.append(FakeSample(KEYS.agent_state(vid), FakePayload(state(vid, t))))
    ring.samples.append(FakeSample(KEYS.agent_state(1).replace("/1/", "/01/"), FakePayload(state(1, 9.0))))
    states = obs.live_states()
    # The newest of each live agent; 3 has no token; the key that names no agent is refused.
    assert {i: s.t for i, s in states.items()} == {1: 1.01, 2: 1.01}
    assert obs.rejects.total == 1 and not ring.samples
    assert obs.live_states() == states  # read again: nothing new, the same states


def test_an_agent_gone_is_not_live() -> None:
    obs = SwarmObserver(cast(Any, None), KEYS)
    ring = FakeRing()
    obs._ring = cast(Any, ring)
    obs.alive_agents = {1}
    ring.samples.append(FakeSample(KEYS.agent_state(1), FakePayload(state(1, 1.0))))
    assert set(obs.live_states()) == {1}
    obs._on_agent_alive(cast(Any, FakeSample(KEYS.alive_agent(1), FakePayload(b""), zenoh.SampleKind.DELETE)))
    assert obs.live_states() == {}
