"""The world process: paces the simulation to real time and is the radio medium.

- physics at a fixed step (>= 500 Hz), caught up to the monotonic clock;
- vehicle/<id>/measured to each agent at the measurement rate (motion capture);
- vehicle/<id>/control from each agent, applied to its vehicle;
- the radio: every agent/<tx>/state is relayed unchanged to radio/<rx>/from/<tx>
  for each other live agent rx whose vehicle is within rho_comm (2-D), and to no
  one else; nothing from or to a failed vehicle; optional loss and latency;
- world/truth for observers (public contract, docs/protocol.md).
"""

from __future__ import annotations

import heapq
import itertools
import logging
import random
import threading
import time
from dataclasses import dataclass

import numpy as np
import zenoh

from uavswarm.common import messages as msg
from uavswarm.common.keys import KeyExprError, Keys
from uavswarm.common.runtime import RejectCounter
from uavswarm.core.radio import delivered
from uavswarm.world.sim import World

LOG = logging.getLogger("uav-world")


@dataclass(frozen=True, slots=True)
class WorldNodeOptions:
    measure_rate: float = 100.0
    """Rate of vehicle/<id>/measured [Hz]."""
    truth_rate: float = 50.0
    """Rate of world/truth [Hz], >= 20."""
    max_catch_up: float = 0.1
    """Largest backlog of physics the loop integrates at once before dropping time [s]."""

    def __post_init__(self) -> None:
        if not 20.0 <= self.truth_rate <= 1000.0:
            raise ValueError(f"truth rate must be in [20, 1000] Hz, got {self.truth_rate}")
        if not 1.0 <= self.measure_rate <= 1000.0:
            raise ValueError(f"measurement rate must be in [1, 1000] Hz, got {self.measure_rate}")


class WorldNode:
    def __init__(self, session: zenoh.Session, keys: Keys, world: World, options: WorldNodeOptions) -> None:
        self.session = session
        self.keys = keys
        self.world = world
        self.options = options
        self.rejects = RejectCounter(LOG)
        self._lock = threading.Lock()
        self._alive: set[int] = set()
        self._receivers: dict[int, tuple[int, ...]] = {}
        self._rng = random.Random(world.config.seed)
        self._delayed: list[tuple[float, int, int, int, bytes]] = []
        self._seq = itertools.count()
        self._relayed = 0
        self._publishers: dict[tuple[int, int], zenoh.Publisher] = {}

    # Callbacks (zenoh threads) -------------------------------------------------

    def _on_control(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            vid = self.keys.id_in(key, "vehicle")
            c = msg.decode_control_input(sample.payload.to_bytes())
            msg.check_sender(c.id, vid)
            if not 1 <= vid <= self.world.config.agents:
                raise msg.MessageError(f"no vehicle {vid} in this world")
        except (msg.MessageError, KeyExprError) as exc:
            self.rejects.reject(key, str(exc))
            return
        with self._lock:
            self.world.apply_control(vid, c.u)

    def _on_state(self, sample: zenoh.Sample) -> None:
        """The radio medium: relay the state to the agents in range, unchanged.

        The payload is not decoded here (the receivers validate it, sender id
        against key included); the hot path is one put per receiver on a
        publisher declared once per link.
        """
        key = str(sample.key_expr)
        try:
            tx = self.keys.id_in(key, "agent")
        except KeyExprError as exc:
            self.rejects.reject(key, str(exc))
            return
        receivers = self._receivers.get(tx)
        if not receivers:
            return
        payload = sample.payload.to_bytes()
        radio = self.world.config.radio
        if radio.latency > 0.0:
            due = time.monotonic() + radio.latency
            with self._lock:
                for rx in receivers:
                    if delivered(radio, self._rng):
                        heapq.heappush(self._delayed, (due, next(self._seq), rx, tx, payload))
            return
        for rx in receivers:
            if delivered(radio, self._rng):
                self._link_publisher(rx, tx).put(payload)
                self._relayed += 1

    def _link_publisher(self, rx: int, tx: int) -> zenoh.Publisher:
        pub = self._publishers.get((rx, tx))
        if pub is None:
            pub = self.session.declare_publisher(self.keys.radio_delivery(rx, tx), express=True)
            self._publishers[(rx, tx)] = pub
        return pub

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
            if cmd.action is msg.FaultAction.FAIL:
                self.world.fail(cmd.id)
            else:
                self.world.recover(cmd.id)
        LOG.info("fault injection: %s vehicle %d", cmd.action.value, cmd.id)

    def _on_agent_liveliness(self, sample: zenoh.Sample) -> None:
        try:
            vid = self.keys.id_in(str(sample.key_expr), "alive/agent")
        except KeyExprError:
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._alive.add(vid)
                LOG.info("agent %d present", vid)
            else:
                self._alive.discard(vid)
                LOG.info("agent %d gone", vid)

    # The loop ----------------------------------------------------------------

    def _update_radio(self) -> None:
        with self._lock:
            alive = set(self._alive)
            links = self.world.links(alive)
        self._receivers = {
            i + 1: tuple(int(j) + 1 for j in np.nonzero(links[i])[0]) for i in range(links.shape[0])
        }

    def _flush_delayed(self, now: float) -> None:
        while True:
            with self._lock:
                if not self._delayed or self._delayed[0][0] > now:
                    return
                _, _, rx, tx, payload = heapq.heappop(self._delayed)
            self._link_publisher(rx, tx).put(payload)
            self._relayed += 1

    def run(self, stop: threading.Event) -> int:
        k, s, w = self.keys, self.session, self.world
        subs = [
            s.declare_subscriber(k.vehicle_control_any, self._on_control),
            s.declare_subscriber(k.agent_state_any, self._on_state),
            s.declare_subscriber(k.fault_command, self._on_fault),
            s.liveliness().declare_subscriber(k.alive_agent_any, self._on_agent_liveliness, history=True),
        ]
        measured_pubs = {vid: s.declare_publisher(k.vehicle_measured(vid), express=True) for vid in w.ids}
        truth_pub = s.declare_publisher(k.truth)
        diag_pub = s.declare_publisher(k.diagnostics("world", 0))
        next_diag = 0.0
        token = s.liveliness().declare_token(k.alive_world)
        LOG.info(
            "world up: swarm %s, %d vehicles, layout %s, physics %.0f Hz, rho_comm %.2f m",
            k.swarm,
            w.config.agents,
            w.config.layout.value,
            w.config.physics_rate,
            w.config.radio.rho_comm,
        )
        dt = w.dt
        measure_every = max(1, round(w.config.physics_rate / self.options.measure_rate))
        truth_every = max(1, round(w.config.physics_rate / self.options.truth_rate))
        start = time.monotonic()
        steps = 0
        dropped = 0.0
        try:
            while not stop.is_set():
                now = time.monotonic()
                due = int((now - start - dropped) / dt)
                if due - steps > self.options.max_catch_up / dt:
                    dropped += (due - steps) * dt - self.options.max_catch_up
                    due = int((now - start - dropped) / dt)
                while steps < due:
                    with self._lock:
                        w.step()
                    steps += 1
                    if steps % measure_every == 0:
                        self._update_radio()
                        with self._lock:
                            # A failed vehicle's radio is dead: its agent hears nothing.
                            ms = [w.measurement(vid) for vid in w.ids if not w.is_failed(vid)]
                        for m in ms:
                            measured_pubs[m.id].put(msg.encode_vehicle_measurement(m))
                    if steps % truth_every == 0:
                        with self._lock:
                            truth = w.truth(set(self._alive))
                        truth_pub.put(msg.encode_truth(truth))
                if self._delayed:
                    self._flush_delayed(now)
                if now >= next_diag:
                    next_diag = now + 1.0
                    diag_pub.put(msg.encode_diagnostics(msg.Diagnostics("world", 0, self.rejects.snapshot())))
                next_due = start + dropped + (steps + 1) * dt
                stop.wait(max(0.0, next_due - time.monotonic()))
        finally:
            token.undeclare()
            for sub in subs:
                sub.undeclare()
        if dropped > 0.0:
            LOG.warning("fell behind real time: dropped %.3f s of simulation", dropped)
        LOG.info(
            "world stopped at t=%.2f s (%d relayed, %d messages dropped)",
            w.t,
            self._relayed,
            self.rejects.total,
        )
        return 0
