"""What every process shares at run time: logging set-up, rejected-message
accounting, a drift-free periodic clock and signal handling."""

from __future__ import annotations

import logging
import signal
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field


def setup_logging(name: str, level: str = "INFO") -> logging.Logger:
    logging.basicConfig(
        level=getattr(logging, level.upper(), logging.INFO),
        format=f"%(asctime)s {name} %(levelname)s %(message)s",
        stream=sys.stderr,
    )
    return logging.getLogger(name)


@dataclass
class RejectCounter:
    """Counts dropped messages by key; logs each sender at most once per ``quiet_s``."""

    log: logging.Logger
    quiet_s: float = 5.0
    counts: Counter[str] = field(default_factory=Counter)
    _last: dict[str, float] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def reject(self, key: str, reason: str) -> None:
        now = time.monotonic()
        with self._lock:
            self.counts[key] += 1
            last = self._last.get(key)
            if last is not None and now - last < self.quiet_s:
                return
            self._last[key] = now
            n = self.counts[key]
        self.log.warning("dropped message on %s (%d so far): %s", key, n, reason)

    @property
    def total(self) -> int:
        with self._lock:
            return sum(self.counts.values())

    def snapshot(self) -> tuple[tuple[str, int], ...]:
        with self._lock:
            return tuple(self.counts.items())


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


def install_stop_handlers(stop: threading.Event) -> None:
    """SIGINT and SIGTERM set ``stop`` instead of raising."""

    def handler(signum: int, _frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
