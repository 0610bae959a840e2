"""The operator's view of a swarm: one more zenoh peer that listens and commands.

It records ground truth and agent states as they arrive (with the local
monotonic receipt time), tracks the agents' liveliness tokens, and puts
formation commands with a fresh, increasing epoch.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import zenoh
from uavswarm.common import messages as msg
from uavswarm.common.keys import KeyExprError, Keys
from uavswarm.common.runtime import RejectCounter
from uavswarm.core.formation import Formation

LOG = logging.getLogger("operator")


@dataclass(frozen=True, slots=True)
class TruthSample:
    received: float
    """Local monotonic time of receipt [s]."""
    truth: msg.Truth


class SwarmObserver:
    """Subscribes to a swarm's truth, agent states and liveliness. Use as a context manager."""

    def __init__(self, session: zenoh.Session, keys: Keys, *, record: bool = False) -> None:
        self.session = session
        self.keys = keys
        self.record = record
        self.rejects = RejectCounter(LOG)
        self._cond = threading.Condition()
        self.alive_agents: set[int] = set()
        self.world_alive = False
        self.states: dict[int, tuple[float, msg.AgentState]] = {}
        self.truth: TruthSample | None = None
        self.truth_log: list[TruthSample] = []
        self.state_log: list[tuple[float, msg.AgentState]] = []
        self._handles: list[object] = []

    def __enter__(self) -> SwarmObserver:
        s, k = self.session, self.keys
        self._handles = [
            s.declare_subscriber(k.truth, self._on_truth),
            s.declare_subscriber(k.agent_state_any, self._on_state),
            s.liveliness().declare_subscriber(k.alive_agent_any, self._on_agent_alive, history=True),
            s.liveliness().declare_subscriber(k.alive_world, self._on_world_alive, history=True),
        ]
        return self

    def __exit__(self, *exc: object) -> None:
        for h in self._handles:
            h.undeclare()  # type: ignore[attr-defined]
        self._handles = []

    # Callbacks ---------------------------------------------------------------

    def _on_truth(self, sample: zenoh.Sample) -> None:
        try:
            truth = msg.decode_truth(sample.payload.to_bytes())
        except msg.MessageError as exc:
            self.rejects.reject(str(sample.key_expr), str(exc))
            return
        ts = TruthSample(received=time.monotonic(), truth=truth)
        with self._cond:
            self.truth = ts
            if self.record:
                self.truth_log.append(ts)
            self._cond.notify_all()

    def _on_state(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            sender = self.keys.id_in(key, "agent")
            state = msg.decode_agent_state(sample.payload.to_bytes())
            msg.check_sender(state.id, sender)
        except (msg.MessageError, KeyExprError) as exc:
            self.rejects.reject(key, str(exc))
            return
        now = time.monotonic()
        with self._cond:
            self.states[state.id] = (now, state)
            if self.record:
                self.state_log.append((now, state))
            self._cond.notify_all()

    def _on_agent_alive(self, sample: zenoh.Sample) -> None:
        try:
            vid = self.keys.id_in(str(sample.key_expr), "alive/agent")
        except KeyExprError:
            return
        with self._cond:
            if sample.kind == zenoh.SampleKind.PUT:
                self.alive_agents.add(vid)
            else:
                self.alive_agents.discard(vid)
                self.states.pop(vid, None)
            self._cond.notify_all()

    def _on_world_alive(self, sample: zenoh.Sample) -> None:
        with self._cond:
            self.world_alive = sample.kind == zenoh.SampleKind.PUT
            self._cond.notify_all()

    # Waiting and commanding --------------------------------------------------

    def wait_until(self, predicate: Callable[[SwarmObserver], bool], timeout: float) -> bool:
        """Block until ``predicate(self)`` holds (checked on every update) or timeout."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while not predicate(self):
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    return False
                self._cond.wait(min(remaining, 0.1))
            return True

    def live_states(self, max_age: float = 0.5) -> dict[int, msg.AgentState]:
        now = time.monotonic()
        with self._cond:
            return {
                i: s for i, (t, s) in self.states.items() if i in self.alive_agents and now - t <= max_age
            }

    def newest_epoch(self) -> int:
        with self._cond:
            return max((s.epoch for _, s in self.states.values()), default=0)

    def command(self, formation: Formation) -> msg.FormationCommand:
        """Put ``formation`` with an epoch newer than the wall clock and any seen."""
        epoch = max(time.time_ns() // 1000, self.newest_epoch() + 1)
        cmd = msg.FormationCommand(epoch=epoch, formation=formation)
        self.session.put(self.keys.formation_command, msg.encode_formation_command(cmd))
        return cmd

    def applied_by(self, epoch: int) -> set[int]:
        return {i for i, s in self.live_states().items() if s.epoch >= epoch}
