"""The agent process: a thin zenoh adapter around ``AgentController``.

Zenoh callbacks (on zenoh's Python threads) only decode, validate and store; the
control loop on the main thread (agent/loop.py) reads the latest values, calls the
pure controller and publishes.  Two radio modes:

- ``world``: neighbours' states arrive only as the world's radio medium relays
  them, on radio/<id> (one or more states per delivery);
- ``direct``: the agent hears agent/*/state itself, as on real vehicles, with an
  optional range filter on the positions heard (for testing).

Two clocks: ``realtime`` ticks against the monotonic clock (PeriodicClock), and
the controller's time keeps the wall's pace up to two periods past the newest
measurement's timestamp (SourcePacedClock: a simulated world that falls behind
real time holds the controller's time with it); ``lockstep`` ticks on each new
measurement, takes its time from the measurement's timestamp (the world's
simulated time) and replies to every tick with a ``control`` carrying the tick's
number, so that the world can advance.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

import zenoh

from uavswarm.agent.controller import AgentController, Measurement, Neighbour
from uavswarm.agent.loop import ControlLoop, Publishers
from uavswarm.common import messages as msg
from uavswarm.common.clock import ClockMode
from uavswarm.common.costmeter import CostMeter, metered
from uavswarm.common.keys import KeyExprError, Keys
from uavswarm.common.runtime import LatencyMeter, RealtimePriority, RejectCounter
from uavswarm.core.types import AgentState, FormationCommand, VehicleMeasurement, VehicleStatus

LOG = logging.getLogger("uav-agent")


MIN_NEIGHBOUR_PERIODS = 2.0
"""The shortest neighbour timeout, in control periods: a neighbour publishes once a period
(at the same default rate), and its state waits up to a period more for the world's
radio to deliver it."""


class RadioMode(Enum):
    WORLD = "world"
    DIRECT = "direct"


@dataclass(frozen=True, slots=True)
class NodeOptions:
    rate_hz: float = 100.0
    neighbour_timeout: float = 0.3
    """A neighbour not heard for this long leaves the neighbour set [s]; at least two
    control periods (``MIN_NEIGHBOUR_PERIODS``), or a neighbour heard every period would
    be dropped between ticks and the agent would fly as if alone."""
    measurement_timeout: float = 0.5
    """No measurement for this long: the vehicle is out of reach; send nothing [s]."""
    radio: RadioMode = RadioMode.WORLD
    direct_range: float | None = None
    """In direct mode, ignore peers farther than this (2-D) [m], finite and positive; None
    hears all.  The world's radio has its own range (uav-world --rho-comm)."""
    landing_timeout: float = 15.0
    """On stop, give up waiting for touch-down after this long [s]."""
    world_silence_on_stop: float = 2.0
    """On stop, exit when no measurement has come for this long [s]."""
    clock: ClockMode = ClockMode.REALTIME
    rt_priority: int | None = None
    """SCHED_FIFO priority of the control loop and of the measurement and radio callbacks
    (common/runtime.py RealtimePriority); None: the default scheduling."""

    def __post_init__(self) -> None:
        if not 1.0 <= self.rate_hz <= 1000.0:
            raise ValueError(f"control rate must be in [1, 1000] Hz, got {self.rate_hz}")
        least = MIN_NEIGHBOUR_PERIODS / self.rate_hz
        if not (math.isfinite(self.neighbour_timeout) and self.neighbour_timeout >= least):
            raise ValueError(
                f"--neighbour-timeout must be at least {MIN_NEIGHBOUR_PERIODS:g} control periods "
                f"({MIN_NEIGHBOUR_PERIODS:g} / --rate = {least:g} s) and finite, got {self.neighbour_timeout}"
            )
        if self.direct_range is not None:
            if not (math.isfinite(self.direct_range) and self.direct_range > 0.0):
                raise ValueError(f"--range must be a positive distance, got {self.direct_range}")
            if self.radio is not RadioMode.DIRECT:
                raise ValueError(
                    "--range filters the direct radio only: give --radio direct with it "
                    "(the world's radio has its own range, uav-world --rho-comm)"
                )


class AgentNode:
    def __init__(
        self, session: zenoh.Session, keys: Keys, controller: AgentController, options: NodeOptions
    ) -> None:
        self.session = session
        self.keys = keys
        self.controller = controller
        self.options = options
        self.id = controller.config.id
        self.rejects = RejectCounter(LOG)
        self._lock = threading.Lock()
        self._measured = threading.Condition(self._lock)
        """Notified on each measurement stored (``wait_measurement``)."""
        self._lockstep = options.clock is ClockMode.LOCKSTEP
        self._measurement: tuple[float, VehicleMeasurement] | None = None
        """(receipt time on the run's clock, the measurement)."""
        self._fresh_seq = 0
        """The number of measurements received."""
        self.on_measured: Callable[[int, VehicleMeasurement], None] | None = None
        """Lockstep: the control loop's answer to a measurement (agent/loop.py), called in
        the measurement's callback with its number: the tick is stepped and answered on
        the thread zenoh hands the measurement to, with no second thread to wake."""
        self.control_now = time.monotonic()
        """Real time: the control loop's time at its latest tick (SourcePacedClock; agent/loop.py sets it)."""
        self._clock_mismatch_logged = False
        self.latency = LatencyMeter()
        self.cost = CostMeter()
        """Where each tick's CPU goes (common/costmeter.py): ``receive`` here, the rest in the loop."""
        self._neighbours: dict[int, Neighbour] = {}
        self.state_payload: bytes | None = None
        """The latest state put on agent/<id>/state, as sent: the answer to a get of it."""
        self._commands: queue.SimpleQueue[FormationCommand] = queue.SimpleQueue()
        self._world_alive: bool | None = None
        self._rt = RealtimePriority(options.rt_priority)

    # Callbacks (zenoh threads) -------------------------------------------------

    def _on_measurement(self, sample: zenoh.Sample) -> None:
        taken = self._take_measurement(sample)
        answer = self.on_measured
        if taken is not None and answer is not None:
            answer(*taken)

    def _take_measurement(self, sample: zenoh.Sample) -> tuple[int, VehicleMeasurement] | None:
        """The measurement and the states that came with it, decoded and stored; with its
        number, None if it was rejected."""
        cost = self.cost
        start = cost.clock()
        try:
            return self._store_measurement(sample)
        finally:
            cost.add("receive", cost.clock() - start)

    def _store_measurement(self, sample: zenoh.Sample) -> tuple[int, VehicleMeasurement] | None:
        self._rt.enter()
        try:
            m, radio = msg.decode_measurement_and_radio(sample.payload.to_bytes())
            msg.check_sender(m.id, self.id)
        except msg.MessageError as exc:
            self.rejects.reject(str(sample.key_expr), str(exc))
            return None
        if radio and self.options.radio is RadioMode.WORLD:
            # Per-period delivery (lockstep, or the world's --radio-delivery period): the
            # states that came with the measurement, heard before it.
            self._hear(radio, sample, "radio from")
        if (m.tick is not None) != self._lockstep and not self._clock_mismatch_logged:
            self._clock_mismatch_logged = True
            LOG.warning(
                "the world's clock is %s but this agent's is %s: start both with the same --clock",
                "lockstep" if m.tick is not None else "realtime",
                self.options.clock.value,
            )
        with self._lock:
            self._measurement = (m.t if self._lockstep else time.monotonic(), m)
            self._fresh_seq += 1
            self._measured.notify_all()
            return self._fresh_seq, m

    def now(self) -> float:
        """Now on the run's clock [s]: the latest measurement's time in lockstep, else the
        control loop's time at its latest tick."""
        if self._lockstep:
            latest = self._measurement
            return latest[1].t if latest is not None else 0.0
        return self.control_now

    def _on_command(self, sample: zenoh.Sample) -> None:
        try:
            cmd = msg.decode_formation_command(sample.payload.to_bytes())
        except msg.MessageError as exc:
            self.rejects.reject(str(sample.key_expr), str(exc))
            return
        self._commands.put(cmd)

    @metered("receive")
    def _on_radio(self, sample: zenoh.Sample) -> None:
        self._rt.enter()
        payload = sample.payload.to_bytes()
        if self.options.radio is RadioMode.WORLD:
            try:
                states = msg.decode_radio_delivery(payload)
            except msg.MessageError as exc:
                self.rejects.reject(str(sample.key_expr), str(exc))
                return
            self._hear(states, sample, "from")
            return
        key = str(sample.key_expr)
        try:
            sender = self.keys.id_in(key, "agent")
        except KeyExprError as exc:
            self.rejects.reject(key, str(exc))
            return
        self._hear([(sender, payload)], sample)

    def _hear(
        self, states: list[tuple[int, bytes]], sample: zenoh.Sample, relayed: str | None = None
    ) -> None:
        """Neighbours' (sender, state payload) pairs heard at once in ``sample``: each
        decoded and its id checked against its sender, then all stored together (one lock,
        one clock reading: a measurement carries a state of every neighbour in range).
        ``relayed``: how the sample carried them, for a rejection's count ("<key> <relayed>
        <sender>"); the key is read from the sample only then (zenoh builds a new object
        and string for each read)."""
        heard: list[AgentState] = []
        for sender, payload in states:
            try:
                state = msg.decode_agent_state(payload)
                msg.check_sender(state.id, sender)
            except msg.MessageError as exc:
                key = str(sample.key_expr)
                self.rejects.reject(key if relayed is None else f"{key} {relayed} {sender}", str(exc))
                continue
            if sender != self.id:
                heard.append(state)
        if not heard:
            return
        wall = time.monotonic()
        self.latency.add([wall - s.sent for s in heard if s.sent is not None])
        now = self.now()
        limit = self.options.direct_range  # the direct radio's only (NodeOptions)
        with self._lock:
            if limit is not None:
                if self._measurement is None:
                    return
                own = self._measurement[1].pos
                heard = [s for s in heard if math.dist(own[:2], s.pos[:2]) < limit]
            for state in heard:
                self._neighbours[state.id] = Neighbour(state=state, heard_at=now)

    def _on_state_query(self, query: zenoh.Query) -> None:
        """A get of agent/<id>/state (an observer reading the swarm once, not every
        state): answered with the latest state put; none before the first."""
        payload = self.state_payload
        if payload is not None:
            query.reply(self.keys.agent_state(self.id), payload)

    def _on_peer_liveliness(self, sample: zenoh.Sample) -> None:
        """A peer's token gone (killed, or its lease expired): drop it now, not after the timeout."""
        if sample.kind != zenoh.SampleKind.DELETE:
            return
        try:
            peer = self.keys.id_in(str(sample.key_expr), "alive/agent")
        except KeyExprError:
            return
        with self._lock:
            if self._neighbours.pop(peer, None) is not None:
                LOG.info("neighbour %d gone", peer)

    def _on_world_liveliness(self, sample: zenoh.Sample) -> None:
        alive = sample.kind == zenoh.SampleKind.PUT
        if alive != self._world_alive:
            LOG.info("world %s", "present" if alive else "gone: holding, waiting for a world")
        self._world_alive = alive

    # What the control loop (agent/loop.py) reads.

    def commands(self) -> list[FormationCommand]:
        """The formation commands received since the last call, in order."""
        commands = []
        while not self._commands.empty():
            commands.append(self._commands.get_nowait())
        return commands

    def fresh_measurement(self, wall: float) -> VehicleMeasurement | None:
        """Real time: the newest measurement, None if none was received within the
        measurement timeout before ``wall``."""
        latest = self._measurement
        if latest is None or wall - latest[0] > self.options.measurement_timeout:
            return None
        return latest[1]

    def snapshot(
        self, now: float, m: VehicleMeasurement | None
    ) -> tuple[Measurement | None, dict[int, Neighbour]]:
        """The tick's measurement ``m`` for the controller, and the neighbours heard
        within the neighbour timeout of ``now``."""
        timeout = self.options.neighbour_timeout
        with self._lock:
            for j in [j for j, n in self._neighbours.items() if now - n.heard_at > timeout]:
                del self._neighbours[j]
            neighbours = dict(self._neighbours)
        if m is None:
            return None, neighbours
        airborne = m.status is VehicleStatus.FLYING
        return Measurement(t=m.t, pos=m.pos, vel=m.vel, airborne=airborne), neighbours

    def measurements_received(self) -> int:
        """The number of measurements received so far."""
        return self._fresh_seq

    def wait_measurement(self, after: int, timeout: float) -> bool:
        """Wait up to ``timeout`` [s, wall] for a measurement after the ``after``-th; whether one came."""
        with self._measured:
            return self._measured.wait_for(lambda: self._fresh_seq > after, timeout)

    def latest_measurement(self) -> tuple[int, VehicleMeasurement] | None:
        """The newest measurement and its number; None before the first."""
        with self._lock:
            latest = self._measurement
            return (self._fresh_seq, latest[1]) if latest is not None else None

    def run(self, stop: threading.Event) -> int:
        keys, s = self.keys, self.session
        radio_key = (
            keys.radio_delivery(self.id) if self.options.radio is RadioMode.WORLD else keys.agent_state_any
        )
        subs = [
            s.declare_subscriber(keys.vehicle_measured(self.id), self._on_measurement),
            s.declare_subscriber(keys.formation_command, self._on_command),
            s.declare_subscriber(radio_key, self._on_radio),
            s.liveliness().declare_subscriber(keys.alive_world, self._on_world_liveliness, history=True),
            s.liveliness().declare_subscriber(keys.alive_agent_any, self._on_peer_liveliness),
        ]
        # An observer reads the swarm's states with a get when it looks (operator/observer.py).
        queryable = s.declare_queryable(keys.agent_state(self.id), self._on_state_query)
        pubs = Publishers(
            # Express in lockstep: observers see each tick's state as it is sent (the world
            # takes it from the reply).
            state=s.declare_publisher(keys.agent_state(self.id), express=self._lockstep),
            diag=s.declare_publisher(keys.diagnostics("agent", self.id)),
            # Not express: a put then costs zenoh far less CPU, and at N = 32 fewer ticks
            # were late (docs/scaling.md).
            control=s.declare_publisher(keys.vehicle_control(self.id)),
        )
        token = s.liveliness().declare_token(keys.alive_agent(self.id))
        LOG.info(
            "agent %d up: swarm %s, radio %s, %.0f Hz, clock %s, law %s",
            self.id,
            keys.swarm,
            self.options.radio.value,
            self.options.rate_hz,
            self.options.clock.value,
            self.controller.config.law.name,
        )
        loop = ControlLoop(
            self, pubs, lockstep=self._lockstep, carry_state=self.options.radio is RadioMode.WORLD
        )
        self._rt.enter()
        try:
            loop.run(stop)
        finally:
            token.undeclare()
            queryable.undeclare()
            for sub in subs:
                sub.undeclare()
        LOG.info(
            "agent %d stopped (%d late ticks, %d messages dropped)",
            self.id,
            loop.clock.late,
            self.rejects.total,
        )
        return 0
