"""The operator's view of a swarm: one more zenoh peer that listens and commands.

It keeps the newest ground truth as it arrives (with the local monotonic receipt
time), tracks the agents' liveliness tokens, and puts formation commands with a
fresh, increasing epoch.  The agents' states it asks for when it reads them (a get
of agent/*/state, answered by each agent with its latest state), at most every
ASK_EVERY: a watching operator then costs the swarm nothing per tick, where a
subscription to every state at the control rate costs each agent a send per tick
and the observer a receipt (docs/scaling.md).  Recording, it subscribes to every
state and keeps it as it comes.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import zenoh

from uavswarm.common import messages as msg
from uavswarm.common.diagnostics import Diagnostics
from uavswarm.common.keys import KeyExprError, Keys
from uavswarm.common.runtime import RejectCounter
from uavswarm.common.wire import MAX_EPOCH
from uavswarm.core.formation import Formation
from uavswarm.core.types import AgentState, FaultCommand, FormationCommand, Truth, VehicleStatus

LOG = logging.getLogger("operator")

STATE_LOG_PERIOD = 0.05
"""Recorded agent states are thinned to one per agent every this long [s]."""
ASK_EVERY = 0.1
"""Not recording: a reading of the states asks the agents again only this long [s, wall]
after the last asking; a reading in between has the answers to that one."""
ASK_WAIT = 0.2
"""A reading that asks waits this long [s, wall] at most for the live agents' answers;
answers that come later are read by the next reading."""
ASK_TIMEOUT = 1.0
"""How long zenoh keeps a get open for late answers [s]."""


class EpochsExhaustedError(RuntimeError):
    """The swarm applies the largest formation epoch there is: no command can be newer."""


@dataclass(frozen=True, slots=True)
class TruthSample:
    received: float
    """Local monotonic time of receipt [s]."""
    truth: Truth


class SwarmObserver:
    """Subscribes to a swarm's truth and liveliness, and asks for its agents' states when they are
    read (recording: subscribes to them too). Use as a context manager."""

    def __init__(self, session: zenoh.Session, keys: Keys, *, record: bool = False) -> None:
        self.session = session
        self.keys = keys
        self._record = record
        self.rejects = RejectCounter(LOG)
        self._cond = threading.Condition()
        self.alive_agents: set[int] = set()
        self.world_alive = False
        # The newest state of each agent as it came (recording) or as it answered a get
        # (``_ask``), with its receipt time: kept as bytes, decoded when read.
        self._raw: dict[int, tuple[float, bytes]] = {}
        self._asked_at: float | None = None
        """When the states were last asked for [s, monotonic]; None: never."""
        self._sender_of: dict[str, int] = {}
        """The sender of each agent's state key seen."""
        self._decoded: dict[int, tuple[bytes, AgentState | None]] = {}
        self._raw_log: list[tuple[float, int, bytes]] = []
        self._last_logged: dict[int, float] = {}
        self.truth: TruthSample | None = None
        self.truth_log: list[TruthSample] = []
        self.diagnostics: dict[tuple[str, int], Diagnostics] = {}
        """The latest diagnostics of each process, by (role, id)."""
        self.world_diagnostics: deque[Diagnostics] = deque(maxlen=2)
        """The world's latest two diagnostics, the newest last: its pace is between them
        (operator/timing.py ``world_pace``)."""
        self._handles: list[object] = []

    def __enter__(self) -> SwarmObserver:
        s, k = self.session, self.keys
        self._handles = [
            s.declare_subscriber(k.truth, self._on_truth),
            s.declare_subscriber(k.diagnostics_any, self._on_diagnostics),
            s.liveliness().declare_subscriber(k.alive_agent_any, self._on_agent_alive, history=True),
            s.liveliness().declare_subscriber(k.alive_world, self._on_world_alive, history=True),
            s.liveliness().declare_token(k.alive_observer(str(s.zid()))),
        ]
        if self._record:
            self._handles.append(s.declare_subscriber(k.agent_state_any, self._on_state))
        return self

    @property
    def record(self) -> bool:
        """Whether truths and states are logged as they come (``truth_log``, ``state_log``)."""
        return self._record

    @record.setter
    def record(self, on: bool) -> None:
        """Recording from now on takes each state as it comes (a subscription to every state)."""
        if on and not self._record:
            self._handles.append(self.session.declare_subscriber(self.keys.agent_state_any, self._on_state))
        self._record = on

    def __exit__(self, *exc: object) -> None:
        for h in self._handles:
            h.undeclare()  # type: ignore[attr-defined]
        self._handles = []

    # Callbacks ---------------------------------------------------------------

    def _on_diagnostics(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            d = msg.decode_diagnostics(sample.payload.to_bytes())
            if key != self.keys.diagnostics(d.role, d.id):
                raise msg.MessageError(f"diagnostics of {d.role} {d.id} on {key}")
        except (msg.MessageError, KeyExprError) as exc:
            self.rejects.reject(key, str(exc))
            return
        with self._cond:
            self.diagnostics[(d.role, d.id)] = d
            if d.role == "world":
                self.world_diagnostics.append(d)
            self._cond.notify_all()

    def _on_truth(self, sample: zenoh.Sample) -> None:
        try:
            truth = msg.decode_truth(sample.payload.to_bytes())
        except msg.MessageError as exc:
            self.rejects.reject(str(sample.key_expr), str(exc))
            return
        ts = TruthSample(received=time.monotonic(), truth=truth)
        with self._cond:
            self.truth = ts
            if self._record:
                self.truth_log.append(ts)
            self._cond.notify_all()

    def _sender(self, key: str) -> int | None:
        """The agent whose state key ``key`` is; None (counted as rejected) if none."""
        if key not in self._sender_of:
            try:
                self._sender_of[key] = self.keys.id_in(key, "agent")
            except KeyExprError as exc:
                self.rejects.reject(key, str(exc))
                return None
        return self._sender_of[key]

    def _ask(self) -> None:
        """Not recording: the agents asked for their states, unless they were within
        ASK_EVERY.  An asking waits up to ASK_WAIT for the answers of the live agents
        that answered the one before (the first, of every live agent), so an agent
        frozen or not yet stepping holds one reading, not each (under ``_cond``, which
        the wait releases)."""
        if self._record:
            return
        now = time.monotonic()
        last = self._asked_at
        if last is not None and now - last < ASK_EVERY:
            return
        self._asked_at = now
        awaited = [i for i in self.alive_agents if last is None or self._heard_at(i) >= last]
        self.session.get(
            self.keys.agent_state_any,
            self._on_answer,
            target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.ConsolidationMode.NONE,
            timeout=ASK_TIMEOUT,
        )
        self._cond.wait_for(lambda: all(self._heard_at(i) >= now for i in awaited), ASK_WAIT)

    def _heard_at(self, agent: int) -> float:
        """When agent ``agent``'s newest state came [s, monotonic]; -1 if none did (under ``_cond``)."""
        kept = self._raw.get(agent)
        return kept[0] if kept is not None else -1.0

    def _on_answer(self, reply: zenoh.Reply) -> None:
        """An agent's answer to ``_ask``: its latest state."""
        sample = reply.ok
        if sample is None:
            return
        sender = self._sender(str(sample.key_expr))
        if sender is None:
            return
        raw = sample.payload.to_bytes()
        with self._cond:
            if not self._record:
                self._raw[sender] = (time.monotonic(), raw)
                self._cond.notify_all()

    def _on_state(self, sample: zenoh.Sample) -> None:
        """Recording: each state as it comes."""
        sender = self._sender(str(sample.key_expr))
        if sender is None:
            return
        now = time.monotonic()
        raw = sample.payload.to_bytes()
        with self._cond:
            self._raw[sender] = (now, raw)
            if self._record and now - self._last_logged.get(sender, -1.0) >= STATE_LOG_PERIOD:
                self._last_logged[sender] = now
                self._raw_log.append((now, sender, raw))

    def _decode(self, sender: int, raw: bytes) -> AgentState | None:
        cached = self._decoded.get(sender)
        if cached is not None and cached[0] is raw:
            return cached[1]
        state: AgentState | None
        try:
            state = msg.decode_agent_state(raw)
            msg.check_sender(state.id, sender)
        except msg.MessageError as exc:
            self.rejects.reject(self.keys.agent_state(sender), str(exc))
            state = None
        self._decoded[sender] = (raw, state)
        return state

    @property
    def state_log(self) -> list[tuple[float, AgentState]]:
        """Agent states recorded since ``record`` was set, every STATE_LOG_PERIOD per agent."""
        with self._cond:
            entries = list(self._raw_log)
        out = []
        for t, sender, raw in entries:
            try:
                state = msg.decode_agent_state(raw)
                msg.check_sender(state.id, sender)
            except msg.MessageError:
                continue
            out.append((t, state))
        return out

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
                self._raw.pop(vid, None)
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

    def discover(self, timeout: float, settle: float = 0.5) -> set[int]:
        """The live agents, once discovery has settled.

        Peers are found one by one, so the first liveliness token is not the
        swarm. Done when every agent alive has been heard, every neighbour they
        report is alive too, and the set has not changed for ``settle`` [s].
        """
        deadline = time.monotonic() + timeout
        last: set[int] = set()
        since = time.monotonic()
        while time.monotonic() < deadline:
            states = self.live_states()
            with self._cond:
                alive = set(self.alive_agents)
            reported = {j for s in states.values() for j in s.neighbours}
            complete = bool(alive) and set(states) >= alive and alive >= reported
            if alive != last:
                last, since = alive, time.monotonic()
            elif complete and time.monotonic() - since >= settle:
                return alive
            time.sleep(0.05)
        return last

    def live_states(self, max_age: float = 0.5) -> dict[int, AgentState]:
        """The latest state of each live agent heard within ``max_age`` [s]."""
        out = {}
        with self._cond:
            self._ask()
            now = time.monotonic()
            for i, (t, raw) in self._raw.items():
                if i in self.alive_agents and now - t <= max_age:
                    state = self._decode(i, raw)
                    if state is not None:
                        out[i] = state
        return out

    def newest_epoch(self) -> int:
        return max((s.epoch for s in self.live_states(max_age=5.0).values()), default=0)

    def command(self, formation: Formation) -> FormationCommand:
        """Put ``formation`` with an epoch newer than the wall clock and any seen; none
        when the swarm's newest is the largest the protocol has (EpochsExhaustedError)."""
        newest = self.newest_epoch()
        if newest >= MAX_EPOCH:
            raise EpochsExhaustedError(
                f"the swarm applies formation epoch {newest}, the largest there is: no command can"
                " supersede it until its agents restart; nothing was sent"
            )
        epoch = max(time.time_ns() // 1000, newest + 1)
        cmd = FormationCommand(epoch=epoch, formation=formation)
        self.session.put(self.keys.formation_command, msg.encode_formation_command(cmd))
        return cmd

    def fault(self, cmd: FaultCommand) -> None:
        self.session.put(self.keys.fault_command, msg.encode_fault_command(cmd))

    def vehicle_status(self, vehicle_id: int) -> VehicleStatus | None:
        with self._cond:
            truth = self.truth
        if truth is None:
            return None
        return next((v.status for v in truth.truth.vehicles if v.id == vehicle_id), None)

    def applied_by(self, epoch: int) -> set[int]:
        return {i for i, s in self.live_states().items() if s.epoch >= epoch}
