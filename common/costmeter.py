"""Where a process's CPU goes, per tick: the time each part of its work took, summed
over a diagnostics window and reported as the mean per tick (``cost`` of diag/<role>/<id>).

An agent's parts: ``receive`` (the zenoh callbacks: decoding the measurement and the
states heard, storing them), ``control`` (the controller's step), ``encode`` and
``put`` (its state and control). The world's, per measurement period: ``physics``,
``radio`` (the links and the period's deliveries), ``measured`` (encoding and putting
the measurements), ``truth`` and ``receive`` (its callbacks: states and controls).
Each part is timed on the CPU clock of the thread doing it (``time.thread_time``): on a
machine whose cores are all busy, wall time would count the waits for a core as work.
"""

from __future__ import annotations

import functools
import threading
import time
from collections.abc import Callable
from typing import Protocol, TypeVar


class CostMeter:
    """Sums per part; ``window(ticks)`` gives the means per tick and starts a new window.

    ``add`` may be called from any thread (zenoh's callbacks and the loop)."""

    def __init__(self, clock: Callable[[], float] = time.thread_time) -> None:
        self._sums: dict[str, float] = {}
        self._lock = threading.Lock()
        self.clock = clock
        """What ``timed``, ``metered`` and the processes' own timings read [s]: the calling
        thread's CPU time, so that a part is timed on the thread that does it."""

    def add(self, part: str, seconds: float) -> None:
        with self._lock:
            self._sums[part] = self._sums.get(part, 0.0) + seconds

    def timed(self, part: str) -> _Timed:
        """``with meter.timed(part):`` adds the block's time to ``part``."""
        return _Timed(self, part)

    def window(self, ticks: int) -> tuple[tuple[str, float], ...]:
        """(part, mean seconds per tick) since the last window, in the order first seen;
        none for a window without ticks."""
        with self._lock:
            sums, self._sums = self._sums, {}
        if ticks <= 0:
            return ()
        return tuple((part, total / ticks) for part, total in sums.items())


class _Timed:
    """The context of ``CostMeter.timed``: a class, not a generator, as the world enters
    several per measurement period (a ``contextlib.contextmanager`` costs 1 us more each)."""

    __slots__ = ("_meter", "_part", "_start")

    def __init__(self, meter: CostMeter, part: str) -> None:
        self._meter, self._part, self._start = meter, part, 0.0

    def __enter__(self) -> None:
        self._start = self._meter.clock()

    def __exit__(self, *_: object) -> None:
        self._meter.add(self._part, self._meter.clock() - self._start)


class Metered(Protocol):
    cost: CostMeter


_M = TypeVar("_M", bound=Metered)
_A = TypeVar("_A")


def metered(part: str) -> Callable[[Callable[[_M, _A], None]], Callable[[_M, _A], None]]:
    """A method of one argument (a zenoh callback) whose time goes to ``self.cost`` under ``part``."""

    def wrap(method: Callable[[_M, _A], None]) -> Callable[[_M, _A], None]:
        @functools.wraps(method)
        def timed(self: _M, arg: _A) -> None:
            # Written out, not ``with self.cost.timed(part)``: 0.5 us a callback instead of 1.0.
            cost = self.cost
            start = cost.clock()
            try:
                method(self, arg)
            finally:
                cost.add(part, cost.clock() - start)

        return timed

    return wrap
