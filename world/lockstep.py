"""The world's lockstep clock: simulated time advances one measurement period only when
every live agent has replied to that period's measurement (docs/protocol.md).

Tick k: the measurements go out stamped k, carrying the states the world received in
tick k - 1; the world waits for the reply (a ``control`` carrying k) of every agent
that was alive and not failed when k opened and is still alive; then it steps the
physics for one period and opens tick k + 1. A few agents so run faster than real
time and many stay exact.

The tick is closed, and the next opened, on the thread of the reply that completes it
(zenoh's callback thread): the critical path world -> agents -> world then wakes no
second thread of the world's.  A truth due at the end of the period goes after the
next tick's measurements, off that path; it is the same state.  The world's main
thread supervises: an agent whose liveliness token goes is dropped from the wait at
once; one that is alive but silent gets the tick's measurement again every
LOCKSTEP_RESEND and is waited for at most ``lockstep_timeout`` (a frozen process
keeps its token until the zenoh lease expires); one the world went on without is
not waited for again until it replies (its measurements still go to it), so a
frozen agent holds up one tick, not every tick until its lease expires; with no
agent to wait for, time advances at real time.

Paced (``real_time_factor``): a tick opens no sooner than one period / factor [wall]
after the one before was due, so the clock runs at that factor of real time while
every agent answers within the period, and slower, at the pace of the slowest
answer (bounded by ``lockstep_timeout``), when one does not: a swarm too large for
the machine flies slower than real time instead of on stale controls. An early
tick's opening is left to the supervisor, which wakes when it is due.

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
        """Notified (under ``_lock``) on liveliness changes, a failure and the clock's end:
        the supervisor's wake-ups, none per tick."""
        self._driving = threading.Lock()
        """Held while a tick is closed and the next opened: one thread at a time."""
        self._alive: set[int] = set()
        """The agents whose liveliness tokens are up, as the adapter last saw them."""
        self._tick: int | None = None
        """The tick whose replies are awaited; None while none is (being closed, idle, ended)."""
        self._replied: set[int] = set()
        self._awaited: set[int] = set()
        """The agents whose replies the open tick waits for."""
        self._excused: set[int] = set()
        """Agents a tick went on without at its timeout: not waited for until they reply."""
        self._opened_at = 0.0
        """When the open tick's measurements went out [s, monotonic]."""
        self._resend_at = 0.0
        """When the open tick's measurement goes again to the agents that have not replied."""
        self._tick_radio: Deliveries = {}
        """What the open tick's measurements carry, per receiver (again with a resend)."""
        self._next = 0
        """The number of the next tick to open."""
        self._steps = 0
        """Physics steps since the clock started."""
        self._ended = False
        """The clock has stopped: no tick opens any more."""
        self._failure: BaseException | None = None
        """What closing a tick raised on a callback's thread, raised again by ``run``."""
        self._resent = 0
        """Measurements sent again to agents slow to reply."""
        self._paced_at = 0.0
        """Paced: when the open tick was due to open [s, monotonic] (the pace's reference)."""
        self._open_at: float | None = None
        """Paced: when the next tick is due to open, while the supervisor waits to open it."""

    # The adapter's callbacks (zenoh's threads).

    def reply(self, vid: int, tick: int, first: Callable[[], None] | None = None) -> None:
        """Agent ``vid`` replied to ``tick`` (its control already applied). ``first`` runs if
        this is its first reply to the open tick, before the reply counts (the world
        holds the state the reply carries for the radio). The reply that completes the
        tick closes it and opens the next, here."""
        with self._lock:
            self._excused.discard(vid)  # it answers: waited for again from the next tick
            if tick != self._tick:
                return
            if first is not None and vid not in self._replied:
                first()
            self._replied.add(vid)
            if not self._awaited & self._alive <= self._replied:
                return
            self._tick = None  # this thread closes it
        self._close_and_open()

    def agents_alive(self, alive: set[int]) -> None:
        """The agents alive now: one gone is no longer waited for (the supervisor sees to it)."""
        with self._lock:
            self._alive = alive
            self._excused &= alive
            self._cond.notify_all()

    # Ticks.

    def open_tick(self, tick: int, due: float | None = None) -> set[int]:
        """Tick ``tick``: the measurements stamped with it, carrying the states the world
        received in the last tick; the agents whose replies it awaits (none: the
        supervisor advances time at real time).  ``due``: when a paced tick was due."""
        node = self._node
        live = node.live_vehicles()
        now = time.monotonic()
        self._paced_at = now if due is None else due
        with self._lock:
            expected = live - self._excused
            self._tick = tick if expected else None
            self._replied = set()
            self._awaited = expected
            self._opened_at = now
            self._resend_at = now + LOCKSTEP_RESEND
        node.meter.start(now)
        self._next = tick + 1
        self._tick_radio = node.publish_period(tick, node.world.t)
        return expected

    def _close_and_open(self) -> None:
        """The open tick's period stepped and the next tick opened; what it raises is kept
        for ``run`` (this may be a callback's thread)."""
        with self._driving:
            try:
                self._advance_period()
            except BaseException as exc:
                with self._lock:
                    self._failure, self._ended = exc, True
                    self._cond.notify_all()

    def _advance_period(self) -> None:
        """Under ``_driving``: one measurement period of physics, cut where a truth is due;
        then, unless the clock has ended, the next tick, and the truth due at the end of
        the period after its measurements."""
        node = self._node
        config = node.world.config
        measure_every = max(1, round(config.physics_rate / node.options.measure_rate))
        truth_every = max(1, round(config.physics_rate / node.options.truth_rate))
        left, truth_last = measure_every, False
        while left:
            k = min(left, truth_every - self._steps % truth_every)
            node.advance(k)
            self._steps += k
            left -= k
            if self._steps % truth_every == 0:
                if left:
                    node.publish_truth()
                else:
                    truth_last = True
        now = time.monotonic()
        node.meter.done(now)
        if not self._ended:
            due = self._pace_due(now)
            if due is None:
                self.open_tick(self._next)
            else:  # early: the supervisor opens it when due
                with self._lock:
                    self._open_at = due
                    self._cond.notify_all()
        if truth_last:
            node.publish_truth()
        node.diagnostics(now)

    def _pace_due(self, now: float) -> float | None:
        """Paced: when the next tick is due to open, if that is after ``now``; else None."""
        factor = self._node.options.real_time_factor
        if factor is None:
            return None
        due = self._paced_at + 1.0 / (self._node.options.measure_rate * factor)
        return due if due > now else None

    # The supervisor (the world's main thread).

    def run(self, stop: threading.Event) -> None:
        """Start the clock once every agent is alive; supervise it until ``stop``."""
        node = self._node
        period = 1.0 / node.options.measure_rate
        want = node.world.config.agents
        LOG.info("lockstep: the clock starts when all %d agents are alive", want)
        with self._lock:
            while not stop.is_set() and len(self._alive) < want:
                self._cond.wait(0.1)
                node.diagnostics(time.monotonic())
        LOG.info("lockstep: clock started")
        overdue: set[int] = set()
        if not stop.is_set():
            with self._driving:
                self.open_tick(0)
        try:
            while not stop.is_set():
                overdue |= self.supervise(stop, period)
        finally:
            with self._driving, self._lock:
                self._ended, self._tick = True, None
        if self._failure is not None:
            raise self._failure
        LOG.info("lockstep: %d ticks, %d measurements resent", self._next, self._resent)
        if overdue:
            LOG.warning("lockstep: went on without the reply of agents %s at least once", sorted(overdue))

    def supervise(self, stop: threading.Event, period: float) -> set[int]:
        """One step of the supervisor: a wait for what it is due to do, or that thing done.

        It closes a tick whose every awaited agent still alive has replied (one has
        gone), or whose timeout has passed (the agents it went on without are
        returned); resends the tick to the agents slow to reply; opens a paced tick
        when it is due; and with no agent to wait for, lets a period of real time pass,
        then opens the next tick."""
        timeout = self._node.options.lockstep_timeout
        missing: set[int] = set()
        radio: Deliveries = {}
        due: float | None = None
        with self._lock:
            if self._failure is not None:
                raise self._failure
            if self._ended:
                return set()
            tick = self._tick
            if self._open_at is not None:
                now = time.monotonic()
                if now < self._open_at:
                    self._cond.wait(self._open_at - now)
                    return set()
                due, self._open_at = self._open_at, None
                action = "open"
            elif tick is None:
                if self._awaited:  # a tick being closed on a reply's thread
                    self._cond.wait(LOCKSTEP_RESEND)
                    return set()
                action = "idle"
            else:
                missing = (self._awaited & self._alive) - self._replied
                now = time.monotonic()
                if not missing:
                    action = "close"
                else:
                    wake = min(self._resend_at, self._opened_at + timeout)
                    if wake > now:
                        self._cond.wait(wake - now)
                        return set()
                    if now >= self._opened_at + timeout:
                        LOG.warning(
                            "lockstep tick %s: no reply from agents %s: going on without them until they"
                            " reply",
                            tick,
                            sorted(missing),
                        )
                        self._excused |= missing
                        action = "close"
                    else:
                        action = "resend"
                        self._resend_at = now + LOCKSTEP_RESEND
                        self._resent += len(missing)
                        radio = self._tick_radio
                if action == "close":
                    self._tick = None  # this thread closes it
        if action == "idle":
            # No agent to wait for (none alive, or only failed vehicles'): real time.
            stop.wait(period)
            with self._lock:
                due = self._tick is None and not self._awaited and not self._ended
            if due and not stop.is_set():
                self._close_and_open()
        elif action == "close":
            self._close_and_open()
            return missing
        elif action == "open":
            with self._driving:
                if not self._ended:
                    self.open_tick(self._next, due)
        else:
            with self._driving:
                if self._tick == tick:
                    self._node.publish_measurements(tick, only=missing, radio=radio)
        return set()
