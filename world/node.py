"""The world process: paces the simulation to real time and is the radio medium.

- physics at a fixed step (>= 500 Hz), caught up to the monotonic clock;
- vehicle/<id>/measured to each agent at the measurement rate (motion capture);
- vehicle/<id>/control from each agent, applied to its vehicle;
- the radio: every agent's state is relayed unchanged to each other live agent rx
  whose vehicle is within rho_comm (2-D), and to no one else; nothing from or to
  a failed vehicle; optional loss and latency.  Per period (the default, and in
  lockstep) the states come with the agents' controls and ride with each
  receiver's next measurement; delivering as they come, the world subscribes to
  agent/<tx>/state and puts each on radio/<rx>, one state as it came or, with
  latency, every state due together for that receiver (the newest of each sender);
- world/truth for observers (public contract, docs/protocol.md).

Who hears whom, loss, latency and the per-period batching are the pure radio
medium of world/medium.py; this module is its zenoh adapter, and the physics'.

Two clocks: ``realtime`` (the default, world/realtime.py) paces the physics to the
monotonic clock; ``lockstep`` (world/lockstep.py) advances simulated time by one
measurement period only when every live agent has replied to that period's
measurement (a ``control`` carrying its tick).
"""

from __future__ import annotations

import functools
import logging
import random
import threading
import time
from typing import Any

import zenoh

from uavswarm.common import messages as msg
from uavswarm.common import wire
from uavswarm.common.clock import ClockMode
from uavswarm.common.costmeter import CostMeter, metered
from uavswarm.common.diagnostics import Diagnostics
from uavswarm.common.keys import KeyExprError, Keys
from uavswarm.common.messages import radio_batches
from uavswarm.common.runtime import RealtimePriority, RejectCounter, TickMeter
from uavswarm.core.types import FaultAction
from uavswarm.world.answers import Answers
from uavswarm.world.lockstep import LockstepClock
from uavswarm.world.medium import Deliveries, RadioMedium
from uavswarm.world.options import WorldNodeOptions
from uavswarm.world.realtime import run_realtime
from uavswarm.world.sim import World

LOG = logging.getLogger("uav-world")

DIAGNOSTICS_PERIOD = 1.0
"""How often the world publishes its diagnostics [s, wall clock]."""
CONTROL_QUEUE = 4096
"""Real time: the controls zenoh queues for the loop, at most (it takes them every physics step)."""


class WorldNode:
    def __init__(self, session: zenoh.Session, keys: Keys, world: World, options: WorldNodeOptions) -> None:
        self.session = session
        self.keys = keys
        self.world = world
        self.options = options
        self.rejects = RejectCounter(LOG)
        self._lock = threading.Lock()
        """Guards the world and the alive set against the callbacks."""
        self._alive: set[int] = set()
        self.lockstep = LockstepClock(self)
        """The lockstep clock (world/lockstep.py): the replies to a tick and the wait for them."""
        self.medium = RadioMedium(world.config.radio, random.Random(world.config.seed))
        """Who hears whom, loss, latency and the per-period batching (world/medium.py)."""
        self._relayed = 0
        """States delivered (one per receiver)."""
        self._truth_too_large = False
        """Whether a truth too large for one message has been logged."""
        self._deliveries = 0
        """Radio messages put (a delivery holds one or more states)."""
        self._relaying = False
        self._publishers: dict[int, zenoh.Publisher] = {}
        """Per receiver; used by the state callback, or with latency by the loop's delayed deliveries."""
        self._rt = RealtimePriority(options.rt_priority)
        self.meter = TickMeter(1.0 / options.measure_rate)
        self.cost = CostMeter()
        """Where each measurement period's CPU goes (common/costmeter.py)."""
        """The loop's period and work per measurement period, for the diagnostics."""
        self._next_diag = 0.0
        self._control_queue: zenoh.Subscriber[zenoh.Handler[zenoh.Sample]] | None = None
        """Real time: the controls waiting for the loop."""
        self.answers = Answers()
        """Real time: which measurement each vehicle's newest control answers (world/answers.py)."""

    # Callbacks (zenoh threads) -------------------------------------------------

    @metered("receive")
    def _on_control(self, sample: zenoh.Sample) -> None:
        self._rt.enter()
        key = str(sample.key_expr)
        try:
            vid = self.keys.id_in(key, "vehicle")
            c, state = msg.decode_control_and_state(sample.payload.to_bytes())
            msg.check_sender(c.id, vid)
            if not 1 <= vid <= self.world.config.agents:
                raise msg.MessageError(f"no vehicle {vid} in this world")
        except (msg.MessageError, KeyExprError) as exc:
            self.rejects.reject(key, str(exc))
            return
        if c.u is not None:
            with self._lock:
                self.world.apply_control(vid, c.u)
            if c.tick is None and c.t is not None:
                # Real time: on the loop's thread (``take_controls``), as ``answers`` is read.
                self.answers.answered(vid, c.t, time.monotonic())
        # Per period the radio relays the state each control carries (the agent puts it
        # on agent/<id>/state too, for observers); as it comes, it relays that copy.
        relay = None
        if state is not None and self.options.per_period and self._relaying and self.medium.heard(vid):
            relay = functools.partial(self.medium.hold, {vid: state})
        if c.tick is not None:
            # After the control is applied and its state held: the last reply lets the world step.
            self.lockstep.reply(vid, c.tick, relay)
        elif relay is not None:
            relay()

    @metered("receive")
    def _on_state(self, sample: zenoh.Sample) -> None:
        """The radio medium: the state to the agents in range, as it comes (zenoh's callback thread).

        A relay thread draining a zenoh channel instead, to batch what waited,
        was built and measured here: with it the loop fell behind more (N = 4,
        paper scenario, ~95 s: 1.7 and 3.5 s of simulation dropped, against 0.2
        and 1.3 s with this callback under the same load) and a CI run missed
        measurements for > 0.5 s; so deliveries batch only where states wait
        anyway: with latency, and per period (``RadioDelivery.PERIOD``, and in
        lockstep), where the states of a period ride with the next measurements.
        """
        self._rt.enter()
        if not self._relaying:
            return
        state = self._accepted(sample)
        if state is None:
            return
        self._deliver(self.medium.route({state[0]: state[1]}, time.monotonic()))

    def _accepted(self, sample: zenoh.Sample) -> tuple[int, bytes] | None:
        """The sender and payload of a state to relay; None for a bad key, a sender no one
        hears now, or a payload too large to relay.

        The payload is not decoded here: each receiver validates it, sender id against
        the key included.
        """
        key = str(sample.key_expr)
        try:
            tx = self.keys.id_in(key, "agent")
        except KeyExprError as exc:
            self.rejects.reject(key, str(exc))
            return None
        if not self.medium.heard(tx):
            return None
        payload = sample.payload.to_bytes()
        if len(payload) > wire.MAX_RELAYED_STATE:
            self.rejects.reject(key, f"state of {len(payload)} bytes exceeds {wire.MAX_RELAYED_STATE}")
            return None
        return tx, payload

    def _deliver(self, by_rx: dict[int, list[tuple[int, bytes]]]) -> None:
        """One radio delivery per receiver (more if its states would not fit one message)."""
        for rx, states in by_rx.items():
            pub = self._publishers.get(rx)
            if pub is None:
                pub = self.session.declare_publisher(self.keys.radio_delivery(rx), express=True)
                self._publishers[rx] = pub
            for batch in radio_batches(states):
                pub.put(msg.encode_radio_delivery(batch))
                self._deliveries += 1
            self._relayed += len(states)

    def _on_fault(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            cmd = msg.decode_fault_command(sample.payload.to_bytes())
            if not 1 <= cmd.id <= self.world.config.agents:
                raise msg.MessageError(f"no vehicle {cmd.id} in a world of {self.world.config.agents}")
        except msg.MessageError as exc:
            self.rejects.reject(key, str(exc))
            return
        with self._lock:
            if cmd.action is FaultAction.FAIL:
                self.world.fail(cmd.id)
            else:
                self.world.recover(cmd.id)
        LOG.info("fault injection: %s vehicle %d", cmd.action.value, cmd.id)

    def _on_agent_liveliness(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            vid = self.keys.id_in(key, "alive/agent")
        except KeyExprError:
            return
        if not 1 <= vid <= self.world.config.agents:
            # Not an agent of this world: the lockstep clock would wait for it, the radio deliver to it.
            self.rejects.reject(key, f"no vehicle {vid} in this world")
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._alive.add(vid)
                LOG.info("agent %d present", vid)
            else:
                self._alive.discard(vid)
                LOG.info("agent %d gone", vid)
            self.lockstep.agents_alive(set(self._alive))

    # What the clocks (world/realtime.py, world/lockstep.py) call.

    def take_controls(self) -> None:
        """The controls that came since the last call, applied (real time)."""
        queue = self._control_queue
        if queue is None:
            return
        while (sample := queue.try_recv()) is not None:
            self._on_control(sample)

    def flying_now(self) -> tuple[float, list[int]]:
        """The simulation time and the vehicles flying under their agents' control."""
        with self._lock:
            return self.world.t, self.world.flying()

    def advance(self, steps: int) -> None:
        """``steps`` physics steps, the commands held."""
        with self.cost.timed("physics"), self._lock:
            self.world.advance(steps)

    def live_vehicles(self) -> set[int]:
        """The agents alive whose vehicles have not failed."""
        with self._lock:
            return {vid for vid in self._alive if not self.world.is_failed(vid)}

    def _update_radio(self) -> None:
        with self.cost.timed("radio"):
            with self._lock:
                receivers = self.world.receivers(set(self._alive))
            self.medium.set_links(receivers)

    def flush_delayed(self, now: float) -> None:
        """The delayed deliveries now due, per receiver, the newest state of each sender."""
        self._deliver(self.medium.due(now))

    def publish_measurements(
        self,
        tick: int | None,
        only: set[int] | None = None,
        radio: Deliveries | None = None,
    ) -> None:
        """Every live vehicle's measurement (``only``: those vehicles', for a lockstep resend).

        ``radio`` (per period): per receiver, the states its radio delivers with its
        measurement; what would not fit one message goes before it as radio deliveries.
        """
        if only is None and radio is None:
            self._update_radio()
        with self.cost.timed("measured"):
            with self._lock:
                # A failed vehicle's radio is dead: its agent hears nothing.
                ms = self.world.measurements(tick, only)
            for m in ms:
                states = radio.get(m.id, ()) if radio is not None else ()
                batches = radio_batches(states) if states else [()]
                if len(batches) > 1:
                    self._deliver({m.id: [s for batch in batches[1:] for s in batch]})
                self._measured_pubs[m.id].put(msg.encode_vehicle_measurement(m, batches[0]))
                if only is None:
                    self._relayed += len(batches[0])

    def publish_truth(self) -> None:
        with self.cost.timed("truth"):
            with self._lock:
                truth = self.world.truth(set(self._alive))
            payload = msg.encode_truth(truth)
            if len(payload) > wire.MAX_PAYLOAD and not self._truth_too_large:
                self._truth_too_large = True  # said once: the vehicles bunched as tightly as that
                LOG.error(
                    "the truth is %d bytes, over the protocol's %d: observers drop it while the"
                    " vehicles have %d radio links",
                    len(payload),
                    wire.MAX_PAYLOAD,
                    len(truth.links),
                )
            self._truth_pub.put(payload)

    def run(self, stop: threading.Event) -> int:
        k, s, w = self.keys, self.session, self.world
        if self.options.clock is ClockMode.LOCKSTEP:
            # The lockstep clock waits on the replies: they are handled as they come.
            controls: zenoh.Subscriber[Any] = s.declare_subscriber(k.vehicle_control_any, self._on_control)
        else:
            # In real time the loop takes the controls before each physics step
            # (``take_controls``): zenoh's threads queue them without the interpreter.
            queue = s.declare_subscriber(k.vehicle_control_any, zenoh.handlers.FifoChannel(CONTROL_QUEUE))
            self._control_queue = controls = queue
        subs = [
            controls,
            s.declare_subscriber(k.fault_command, self._on_fault),
            s.liveliness().declare_subscriber(k.alive_agent_any, self._on_agent_liveliness, history=True),
        ]
        if not self.options.per_period:
            # Relaying each state as it comes; per period the states come with the controls.
            subs.append(s.declare_subscriber(k.agent_state_any, self._on_state))
        # Not express, as the agents' controls (agent/node.py).
        self._measured_pubs = {vid: s.declare_publisher(k.vehicle_measured(vid)) for vid in w.ids}
        self._truth_pub = s.declare_publisher(k.truth)
        self._diag_pub = s.declare_publisher(k.diagnostics("world", 0))
        self._relaying = True
        token = s.liveliness().declare_token(k.alive_world)
        LOG.info(
            "world up: swarm %s, %d vehicles, layout %s, physics %.0f Hz, rho_comm %.2f m, clock %s",
            k.swarm,
            w.config.agents,
            w.config.layout.value,
            w.config.physics_rate,
            w.config.radio.rho_comm,
            self.options.clock.value,
        )
        self._rt.enter()
        try:
            if self.options.clock is ClockMode.LOCKSTEP:
                self.lockstep.run(stop)
            else:
                run_realtime(self, stop)
        finally:
            LOG.info("loop ended at t=%.2f s: leaving the network", w.t)
            self._relaying = False
            token.undeclare()
            for sub in subs:
                sub.undeclare()
        LOG.info(
            "world stopped at t=%.2f s (%d states relayed in %d radio messages, %d superseded; "
            "%d messages dropped)",
            w.t,
            self._relayed,
            self._deliveries,
            self.medium.superseded,
            self.rejects.total,
        )
        return 0

    def diagnostics(self, now: float) -> None:
        """Once a second [wall clock]: drop counts, loop timing and simulation time."""
        if now < self._next_diag:
            return
        self._next_diag = now + DIAGNOSTICS_PERIOD
        ticks = self.meter.window(now)
        d = Diagnostics(
            "world",
            0,
            self.rejects.snapshot(),
            ticks=ticks,
            sim_time=self.world.t,
            cost=self.cost.window(ticks.count if ticks is not None else 0),
            answers=None if self.options.clock is ClockMode.LOCKSTEP else self.answers.window(),
        )
        self._diag_pub.put(msg.encode_diagnostics(d))

    def publish_period(self, tick: int | None, now: float) -> Deliveries:
        """Per-period delivery: the links now, then every measurement with the states its
        receiver hears (``RadioMedium.period(now)``); what they carried."""
        self._update_radio()
        with self.cost.timed("radio"):
            radio = self.medium.period(now)
        self.publish_measurements(tick, radio=radio)
        return radio
