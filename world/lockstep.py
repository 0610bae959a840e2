"""The world's lockstep clock: simulated time advances one measurement period only when
every live agent has replied to that period's measurement (docs/protocol.md).

Tick k: the measurements go out stamped k, carrying the states the world received in
tick k - 1; the world waits for the reply (a ``control`` carrying k) of every agent
that was alive and not failed when k opened and is still alive; then it steps the
physics for one period. A few agents so run faster than real time and many stay
exact. An agent whose liveliness token goes is dropped from the wait at once; one
that is alive but silent gets the tick's measurement again every LOCKSTEP_RESEND and
is waited for at most ``lockstep_timeout`` (a frozen process keeps its token until
the zenoh lease expires).

The clock runs inside the world process's adapter (world/node.py): the adapter's
callbacks tell it of replies and liveliness, and it publishes through the adapter.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from uavswarm.world.medium import Deliveries

if TYPE_CHECKING:
    from uavswarm.world.node import WorldNode

LOG = logging.getLogger("uav-world")

LOCKSTEP_RESEND = 0.2
"""Resend a tick's measurement to an agent that has not replied after this long [s, wall]."""


class LockstepClock:
    def __init__(self, node: WorldNode) -> None:
        self._node = node
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        """Notified (under ``_lock``) on every reply to the open tick and every liveliness change."""
        self._alive: set[int] = set()
        """The agents whose liveliness tokens are up, as the adapter last saw them."""
        self._tick: int | None = None
        """The tick whose replies are awaited."""
        self._replied: set[int] = set()
        self._awaited: set[int] = set()
        """The agents whose replies the tick waits for (the last one wakes the wait)."""
        self._tick_radio: Deliveries = {}
        """What the tick's measurements carry, per receiver (again with a resend)."""
        self._resent = 0
        """Measurements sent again to agents slow to reply."""

    def reply(self, vid: int, tick: int, first: Callable[[], None] | None = None) -> None:
        """Agent ``vid`` replied to ``tick`` (zenoh's thread; its control already applied).
        ``first`` runs if this is its first reply to the open tick, before the reply
        counts (the world holds the state the reply carries for the radio)."""
        with self._lock:
            if tick == self._tick:
                if first is not None and vid not in self._replied:
                    first()
                self._replied.add(vid)
                if self._awaited & self._alive <= self._replied:
                    # The last awaited reply; the wait also wakes on liveliness changes.
                    self._cond.notify_all()

    def agents_alive(self, alive: set[int]) -> None:
        """The agents alive now (zenoh's thread): one gone is no longer waited for."""
        with self._lock:
            self._alive = alive
            self._cond.notify_all()

    def run(self, stop: threading.Event) -> None:
        """Tick k: measurements stamped k, wait for every live agent's reply, step one period."""
        node = self._node
        w = node.world
        period = 1.0 / node.options.measure_rate
        measure_every = max(1, round(w.config.physics_rate / node.options.measure_rate))
        truth_every = max(1, round(w.config.physics_rate / node.options.truth_rate))
        want = w.config.agents
        LOG.info("lockstep: the clock starts when all %d agents are alive", want)
        with self._lock:
            while not stop.is_set() and len(self._alive) < want:
                self._cond.wait(0.1)
                node.diagnostics(time.monotonic())
        LOG.info("lockstep: clock started")
        steps = 0
        tick = 0
        overdue: set[int] = set()
        while not stop.is_set():
            node.meter.start(time.monotonic())
            expected = self.open_tick(tick)
            if expected:
                overdue |= self.await_replies(expected, stop)
            else:
                # No agent to wait for (none alive, or only failed vehicles'): real time.
                stop.wait(period)
            left = measure_every
            while left:
                # The steps of the period, cut where a truth is due.
                k = min(left, truth_every - steps % truth_every)
                node.advance(k)
                steps += k
                left -= k
                if steps % truth_every == 0:
                    node.publish_truth()
            tick += 1
            now = time.monotonic()
            node.meter.done(now)
            node.diagnostics(now)
        LOG.info("lockstep: %d ticks, %d measurements resent", tick, self._resent)
        if overdue:
            LOG.warning("lockstep: went on without the reply of agents %s at least once", sorted(overdue))

    def open_tick(self, tick: int) -> set[int]:
        """Tick ``tick``: the measurements stamped with it, carrying the states the world
        received in the last tick; the agents whose replies it awaits."""
        expected = self._node.live_vehicles()
        with self._lock:
            self._tick = tick
            self._replied = set()
            self._awaited = expected
        self._tick_radio = self._node.publish_period(tick, self._node.world.t)
        return expected

    def await_replies(self, expected: set[int], stop: threading.Event) -> set[int]:
        """Wait until every expected agent still alive has replied; the ones timed out.

        The tick's measurement is sent again to the agents that have not replied
        every LOCKSTEP_RESEND [s]: a lost message costs that, not the timeout (an
        agent answers a tick it has answered with the same reply).
        """
        start = time.monotonic()
        deadline = start + self._node.options.lockstep_timeout
        resend_at = start + LOCKSTEP_RESEND
        while not stop.is_set():
            with self._lock:
                missing = (expected & self._alive) - self._replied
                if not missing:
                    return set()
                now = time.monotonic()
                if now >= deadline:
                    LOG.warning("lockstep tick %s: no reply from agents %s", self._tick, sorted(missing))
                    return missing
                if now < resend_at:
                    self._cond.wait(min(deadline, resend_at) - now)
                    continue
                tick = self._tick
            resend_at = now + LOCKSTEP_RESEND
            self._resent += len(missing)
            self._node.publish_measurements(tick, only=missing, radio=self._tick_radio)
        return set()
