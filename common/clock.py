"""The clocks of the swarm's processes: the swarm's clock mode, a drift-free periodic
clock for a loop, and a real-time control loop's time held to its measurements'."""

from __future__ import annotations

import time
from collections.abc import Callable
from enum import Enum


class ClockMode(Enum):
    """How the swarm's time advances, the same in the world and in every agent."""

    REALTIME = "realtime"
    """With the monotonic clock: the world paces its physics to it."""
    LOCKSTEP = "lockstep"
    """A measurement period at a time, once every live agent has answered the last
    (world/lockstep.py)."""


class PeriodicClock:
    """Ticks at a fixed period against the monotonic clock, with drift correction.

    Deadlines are start + k * period, never "now + period", so sleep overshoot does
    not accumulate; if the loop falls more than one period behind it skips ahead
    and counts the ticks as late.
    """

    def __init__(
        self,
        period: float,
        now: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if not period > 0.0:
            raise ValueError(f"period must be positive, got {period}")
        self.period = period
        self._now = now
        self._sleep = sleep
        self._start = now()
        self._k = 0
        self.late = 0

    def restart(self) -> None:
        """The next tick at once, the ticks after it a period apart from it; none counted
        as late for the time before (a loop that waited on something else meanwhile)."""
        self._start = self._now() - self.period
        self._k = 0

    def wait(self) -> float:
        """Sleep until the next deadline; return the time.

        It sleeps whatever else happens (a stop request included): a loop that
        keeps running while it lands must keep its rate, not spin.
        """
        self._k += 1
        deadline = self._start + self._k * self.period
        now = self._now()
        if now > deadline + self.period:
            self.late += 1
            self._k = int((now - self._start) / self.period)
            return now
        if deadline > now:
            self._sleep(deadline - now)
        return self._now()


class SourcePacedClock:
    """A real-time control loop's time: the wall clock's pace, held to its measurements'.

    Each tick moves it on by the wall time elapsed, but never more than ``lead`` past
    the newest fresh measurement's timestamp (on this clock's origin), and at up to
    twice the wall's pace while more than ``lead`` behind it. When the
    measurement source keeps real time (real vehicles, or a simulated world that
    keeps up) it is the wall clock. When a simulated world falls behind real time on
    a loaded machine, the controller's time (its phases and its integrators) waits
    for the world's instead of running on against a held measurement: ROS's
    ``use_sim_time``, with the measurement carrying the time instead of a clock topic.

    The first measurement after none (start, or an outage longer than the loop's
    measurement timeout) anchors the source to where this clock is, and so does a
    source whose time goes back (a restarted world). Without measurements the clock
    follows the wall. It never goes back. It also keeps the source's pace, its time's
    advance per wall second, and says when that runs behind real time (``behind``).
    """

    BEHIND = 0.9
    """The source is behind real time while its pace (its time's advance per wall second,
    averaged over about ten of its advances) is below this; caught up again above
    ``CAUGHT_UP``."""
    CAUGHT_UP = 0.95
    PACE_WEIGHT = 0.1
    """The weight of each new advance in the pace's running average."""

    def __init__(self, lead: float, start: float = 0.0) -> None:
        if not lead > 0.0:
            raise ValueError(f"lead must be positive, got {lead}")
        self.lead = lead
        self.now = start
        self._offset: float | None = None
        self._source: float | None = None
        self.pace = 1.0
        """The source's time per wall second, averaged over its recent advances."""
        self.behind = False
        """Whether the source runs behind real time (``BEHIND``, ``CAUGHT_UP``)."""
        self._wall = 0.0
        """The wall time [s] since the source's time last moved on."""

    def tick(self, wall_elapsed: float, source_t: float | None) -> float:
        """Advance by ``wall_elapsed`` [s], at most ``lead`` past the source's ``source_t``
        (None: no fresh measurement), at up to twice that while more than ``lead``
        behind it; return the new time."""
        elapsed = max(0.0, wall_elapsed)
        target = self.now + elapsed
        self._wall += elapsed
        if source_t is None:
            self._offset = None
            self.pace, self.behind, self._wall = 1.0, False, 0.0
        else:
            if self._source is not None and source_t > self._source and self._wall > 0.0:
                advance = min(2.0, (source_t - self._source) / self._wall)
                self.pace += self.PACE_WEIGHT * (advance - self.pace)
                self.behind = self.pace < (self.CAUGHT_UP if self.behind else self.BEHIND)
                self._wall = 0.0
            if self._offset is None or (self._source is not None and source_t < self._source):
                self._offset = target - source_t
            self._source = source_t
            at = source_t + self._offset
            if target < at - self.lead:
                # Behind a source that went ahead at once (a world catching up): make it
                # up in steps of two wall periods, not in one long one.
                target = min(at - self.lead, self.now + 2.0 * elapsed)
            target = min(target, at + self.lead)
        self.now = max(self.now, target)
        return self.now
