"""The agent's control loop: tick by tick it reads what the zenoh callbacks stored
(agent/node.py), steps the pure controller (agent/controller.py) and publishes the
agent's control and state.

Real time, on the process's main thread: a tick every control period on the monotonic
clock (PeriodicClock); the controller's time keeps the wall's pace up to two periods
past the newest measurement's timestamp (SourcePacedClock). When the measurements' time
runs behind real time (a simulated world short of CPU), a tick that finds no
measurement since the last step, or that time held, steps and puts nothing and waits
for the world's next measurement: each measurement is stepped on once, and such a
world gets one control per agent per measurement, not one per control period. With
no measurement fresh (no world) the ticks keep the clock. Lockstep: a tick on each
new measurement, on its timestamp, stepped in the measurement's callback as it comes
(no second thread to wake: the tick is on the world's critical path), and a reply (a
``control`` carrying the tick's number) to every one; when the world asks again for
the tick last answered (it resends a measurement whose reply it has not had), the
same reply goes again and the controller does not step twice.  The main thread then
only waits, and lands the vehicle on a stop when the world is silent.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import msgspec
import zenoh

from uavswarm.common import messages as msg
from uavswarm.common.clock import PeriodicClock, SourcePacedClock
from uavswarm.common.diagnostics import Diagnostics
from uavswarm.common.runtime import TickMeter
from uavswarm.core.types import ControlInput, VehicleMeasurement

if TYPE_CHECKING:
    from uavswarm.agent.controller import StepOutput
    from uavswarm.agent.node import AgentNode

LOG = logging.getLogger("uav-agent")

DIAGNOSTICS_PERIOD = 1.0
"""How often the counts of dropped messages are published [s]."""
SOURCE_LEAD_PERIODS = 2.0
"""Real time: the control loop's time keeps within this many control periods of the
newest measurement's timestamp (SourcePacedClock)."""
HELD = 1e-4
"""Real time: a tick that moves the controller's time on by less than this [s] finds it held.
Not much less: a tick that lands a few microseconds short of the lead (the clocks' jitter)
leaves the next one that much to move, and stepping on it would answer the same
measurement again."""
HOLD_WAIT = 0.1
"""Real time, the controller's time held by the world's: the longest wait for the
world's next measurement before the loop ticks again [s, wall]."""


@dataclass(frozen=True, slots=True)
class Publishers:
    state: zenoh.Publisher
    control: zenoh.Publisher
    diag: zenoh.Publisher


class _Tick(msgspec.Struct, frozen=True):
    """One control tick to step."""

    now: float
    """The controller's time [s]: the measurement's in lockstep, else the wall's, paced."""
    tick: int | None
    """Lockstep: the world's tick the reply answers; None in real time."""
    fresh: VehicleMeasurement | None
    """The tick's measurement; None when none is fresh (real time)."""
    seq: int
    """The number of the newest measurement when the tick was taken (AgentNode's count)."""


class ControlLoop:
    def __init__(
        self, node: AgentNode, pubs: Publishers, *, lockstep: bool, carry_state: bool = False
    ) -> None:
        self._node = node
        self._pubs = pubs
        self._lockstep = lockstep
        rate = node.options.rate_hz
        self.clock = PeriodicClock(1.0 / rate)
        self._wall_tick = time.monotonic()
        """Real time: the wall clock at the last tick [s, monotonic]."""
        self._paced = SourcePacedClock(lead=SOURCE_LEAD_PERIODS / rate, start=self._wall_tick)
        self._meter = TickMeter(1.0 / rate)
        self._mode = node.controller.mode
        """The controller's mode at the last tick (its changes are logged)."""
        self._landing_since: float | None = None
        """On stop: the controller's time when landing was requested [s]."""
        self._last_measured = time.monotonic()
        """The controller's time of the last tick with a measurement [s]."""
        self._last_wall_measured = time.monotonic()
        """Lockstep: when the last measurement came [s, monotonic]."""
        self._stale_logged = False
        self._seen = 0
        """The number of the last measurement stepped on (lockstep: answered; AgentNode's count)."""
        self._next_diag = 0.0
        self._last_reply: tuple[int, bytes] | None = None
        """Lockstep: the last tick answered and the reply sent for it."""
        self._ended = False
        """Lockstep: stopping with no world to see the touch-down."""
        self._carry_state = carry_state
        """Whether each control carries the state: the world is the radio."""
        self._stop = threading.Event()
        """The stop request of ``run`` (lockstep: the measurement's callback reads it)."""
        self._answering = threading.Lock()
        """Lockstep: held while a measurement is answered, or the world's silence handled."""
        self._over = threading.Event()
        """Lockstep: the loop is to end (landed after a stop, or a tick raised)."""
        self._failure: BaseException | None = None
        """Lockstep: what a tick stepped in the callback raised, raised again by ``iterate``."""
        if lockstep:
            node.on_measured = self.answer

    def run(self, stop: threading.Event) -> None:
        """Tick until the vehicle has landed after ``stop``, or there is nothing to land."""
        while self.iterate(stop):
            pass

    def iterate(self, stop: threading.Event) -> bool:
        """One pass: a tick stepped and published, or none to step; False once the loop is to end.

        Lockstep: the ticks are stepped in the measurement's callback (``answer``); the
        pass waits for the next and handles the world's silence."""
        self._stop = stop
        if self._lockstep:
            return self._lockstep_pass(stop)
        node = self._node
        held = node.control_now
        t = self._realtime_tick()
        # Behind real time, a tick between two measurements waits for the next one. Not
        # at real time: there a measurement comes each period, and one that comes just
        # after the tick is stepped on at the next; waiting for it would only wake the
        # loop twice a period and lose the steps of two measurements in one period.
        stale = self._paced.behind and t.fresh is not None and t.seq == self._seen
        if (stale or t.now - held < HELD) and not (stop.is_set() and self._landing_since is None):
            # No measurement since the last step of a world behind real time, or the
            # controller's time held: nothing is stepped or put, and the loop waits for
            # the world's next measurement instead of the next period. A control from
            # the measurement already answered, for a later time, would only cost the
            # world the CPU it is short of; the next tick comes with the measurement, and
            # so each measurement is stepped on once. With none fresh (no world), the
            # loop ticks on its clock and puts nothing.
            # A stop is stepped at once (it asks for the landing), the landing then so.
            self._meter.start(time.monotonic())
            self._report()
            self._meter.pause()
            node.wait_measurement(t.seq, HOLD_WAIT)
            self.clock.restart()
            return True
        self._seen = t.seq
        return self._tick(stop, t)

    def _tick(self, stop: threading.Event, t: _Tick) -> bool:
        """Tick ``t`` stepped and published; False once the loop is to end."""
        cost = self._node.cost
        clock = cost.clock
        t0 = clock()
        out = self._step(stop, t)
        t1 = clock()
        cost.add("control", t1 - t0)
        encode = put = 0.0
        payload = None
        if out.u is not None or t.tick is not None:
            # The control carries the state too, for the world's radio: delivering per
            # period (and always in lockstep) it relays the states that came with the
            # controls, one message per agent per period; in lockstep it so has each
            # state when the reply lets time advance, and the neighbours hear it with
            # the next tick.  The control goes first: the world waits for it.
            # The control says which measurement it answers (the state's): the world waits
            # for it when it is late (world/answers.py).
            answers = None
            if out.state is not None:
                payload = msg.encode_agent_state(out.state, sent=time.monotonic())
                answers = out.state.t
            reply = msg.encode_control_input(
                ControlInput(id=self._node.id, u=out.u, tick=t.tick, t=answers),
                payload if self._carry_state else None,
            )
            t2 = clock()
            self._pubs.control.put(reply)
            t3 = clock()
            encode, put, t1 = t2 - t1, t3 - t2, t3
            if t.tick is not None:
                self._last_reply = (t.tick, reply)
        if out.state is not None:
            t2 = t1
            if payload is None:
                payload = msg.encode_agent_state(out.state, sent=time.monotonic())
                t2 = clock()
            self._pubs.state.put(payload)
            self._node.state_payload = payload
            encode, put = encode + t2 - t1, put + clock() - t2
        cost.add("encode", encode)
        cost.add("put", put)
        self._report()
        return not self._finished(t.now, out)

    def answer(self, seq: int, m: VehicleMeasurement) -> None:
        """Lockstep: measurement number ``seq``, of the world's tick ``m.tick``, answered
        (on zenoh's thread, as it comes): the tick stepped and its reply put; a tick
        the world asks for again gets the same reply, and the controller does not
        step twice.  What the step raises ends the loop, raised again by ``iterate``."""
        with self._answering:
            if self._over.is_set() or seq <= self._seen:
                return
            self._seen = seq
            self._last_wall_measured = time.monotonic()
            if self._last_reply is not None and m.tick == self._last_reply[0]:
                # The world asks again (our reply was lost or slow): same answer.
                self._pubs.control.put(self._last_reply[1])
                return
            try:
                if not self._tick(self._stop, _Tick(now=m.t, tick=m.tick, fresh=m, seq=seq)):
                    self._over.set()
            except BaseException as exc:
                self._failure = exc
                self._over.set()

    def _lockstep_pass(self, stop: threading.Event) -> bool:
        """Lockstep, on the main thread: the measurement that came before the loop
        answered; then a wait of 0.1 s [wall] for the loop's end; the world silent
        since, what a stop asks for.  False once the loop is to end."""
        node = self._node
        latest = node.latest_measurement()
        if latest is not None:
            self.answer(*latest)
        self._over.wait(0.1)
        with self._answering:
            if self._failure is not None:
                raise self._failure
            wall = time.monotonic()
            over = self._over.is_set()
            if not over and wall - self._last_wall_measured >= 0.1:
                # The world is silent (not started, paused, gone): no tick to answer.
                if stop.is_set() and wall - self._last_wall_measured > node.options.world_silence_on_stop:
                    LOG.warning("stopping before touch-down was seen: no world")
                    self._ended = True
                elif stop.is_set() and self._landing_since is None:
                    node.controller.request_landing()
                    self._landing_since = node.now()
            return not (over or self._ended)

    def _realtime_tick(self) -> _Tick:
        """Real time: the next tick of the periodic clock, on the time paced to the world's."""
        wall = self.clock.wait()
        seq = self._node.measurements_received()  # before the measurement: it is as new or newer
        fresh = self._node.fresh_measurement(wall)
        now = self._paced.tick(wall - self._wall_tick, fresh.t if fresh is not None else None)
        self._wall_tick = wall
        self._node.control_now = now
        return _Tick(now=now, tick=None, fresh=fresh, seq=seq)

    def _step(self, stop: threading.Event, t: _Tick) -> StepOutput:
        """The controller's step of tick ``t``, after a stop request and the commands that came."""
        node, controller = self._node, self._node.controller
        self._meter.start(time.monotonic())
        if stop.is_set() and self._landing_since is None:
            LOG.info("stop requested: landing")
            controller.request_landing()
            self._landing_since = t.now
        for cmd in node.commands():
            if controller.offer_command(cmd):
                LOG.info("formation command epoch %d: %s", cmd.epoch, cmd.formation)
        measurement, neighbours = node.snapshot(t.now, t.fresh)
        if measurement is not None:
            self._last_measured = t.now
        elif not self._stale_logged:
            LOG.warning("no measurement of vehicle %d: waiting for the world", node.id)
        self._stale_logged = measurement is None
        return controller.step(t.now, measurement, neighbours)

    def _report(self) -> None:
        """The tick's work metered; once a second the diagnostics; a change of mode logged."""
        node = self._node
        wall = time.monotonic()
        self._meter.done(wall)
        if wall >= self._next_diag:
            self._next_diag = wall + DIAGNOSTICS_PERIOD
            diag = Diagnostics(
                "agent",
                node.id,
                node.rejects.snapshot(),
                self.clock.late,
                ticks=(ticks := self._meter.window(wall)),
                radio_latency=node.latency.window(),
                cost=node.cost.window(ticks.count if ticks is not None else 0),
                vehicle=node.controller.config.vehicle.name,
                fault=node.controller.fault,
            )
            self._pubs.diag.put(msg.encode_diagnostics(diag))
        if node.controller.mode is not self._mode:
            LOG.info("mode %s -> %s", self._mode.value, node.controller.mode.value)
            self._mode = node.controller.mode

    def _finished(self, now: float, out: StepOutput) -> bool:
        """On stop: exit once landed, or when the world has been silent for a while
        (there is no vehicle to land), or after a timeout."""
        if self._landing_since is None:
            return False
        options = self._node.options
        if (
            out.done
            or now - self._last_measured > options.world_silence_on_stop
            or now - self._landing_since > options.landing_timeout
        ):
            if not out.done:
                LOG.warning("stopping before touch-down was seen")
            return True
        return False
