"""What every process shares at run time: logging set-up, rejected-message
accounting, real-time scheduling and signal handling (the clocks: common/clock.py)."""

from __future__ import annotations

import argparse
import contextlib
import faulthandler
import logging
import os
import signal
import sys
import threading
import time
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

from uavswarm.common.diagnostics import LatencyStats, TickStats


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


def add_rt_priority_argument(p: argparse.ArgumentParser) -> None:
    """``--rt-priority P`` of the agent's and the world's command lines (``RealtimePriority``)."""
    p.add_argument(
        "--rt-priority",
        type=int,
        default=None,
        metavar="P",
        help="run the control loop and the callbacks it waits on under SCHED_FIFO at priority P "
        "(1-99; Linux, root or CAP_SYS_NICE; default: time-shared)",
    )


def _time_shared(policy: str) -> bool:
    """The calling thread under the time-shared ``policy`` (an ``os.SCHED_*`` name); the
    threads it starts afterwards inherit it. False where the system has no such policy."""
    try:
        os.sched_setscheduler(0, getattr(os, policy), os.sched_param(0))
    except (OSError, AttributeError):
        return False
    return True


def run_when_idle() -> bool:
    """Put the calling thread under SCHED_IDLE (Linux): it then runs only on CPU time no
    other thread wants, and a waking thread of any other process preempts it at once.
    For background work beside a swarm, such as a recorder's writing, that must cost
    the swarm's control loops nothing. No privilege is needed; False where the
    system has no such policy (the thread then stays time-shared)."""
    return _time_shared("SCHED_IDLE")


SCHEDULING = ("batch", "normal")
"""The choices of ``--scheduling``: the agents' threads under SCHED_BATCH (``run_batched``) or
SCHED_OTHER, the normal policy."""


def default_scheduling(clock: str, rt_priority: int | None = None) -> str:
    """The agent's ``--scheduling`` when none is given, by its ``--clock`` and ``--rt-priority``:
    batch in real time, where the agents' CPU decides how many hold; normal in lockstep,
    whose ticks wait on a chain of wake-ups (the world, every agent, the world), each best
    run at once, and with a real-time priority, under whose FIFO threads batched zenoh
    threads wait too long (docs/scaling.md)."""
    return "batch" if clock == "realtime" and rt_priority is None else "normal"


def add_scheduling_argument(p: argparse.ArgumentParser, *, passed_on: bool = False) -> None:
    """``--scheduling`` of the agent's threads (None when not given: ``default_scheduling``);
    ``passed_on``: a launcher's flag, given to every agent it starts."""
    p.add_argument(
        "--scheduling",
        choices=SCHEDULING,
        default=None,
        help=("the agents' " if passed_on else "")
        + "threads' Linux scheduling: batch (SCHED_BATCH: a thread that wakes waits for the one "
        "running to block or use up its slice, instead of preempting it) or normal (SCHED_OTHER); "
        "time-shared either way, the threads --rt-priority puts under SCHED_FIFO excepted "
        "(default: batch with --clock realtime, normal with lockstep or --rt-priority)",
    )


def run_batched() -> bool:
    """Put the calling thread, and the threads it starts afterwards, under SCHED_BATCH
    (Linux): time-shared as before, with the same share of the CPU, but a thread of it that
    wakes never preempts the one running; it waits until that one blocks or has used up
    its slice. Called before the zenoh session opens, it covers zenoh's threads too. With
    many agents on few cores, each tick wakes several threads of each agent (zenoh's
    receiving thread, the measurement's callback, the control loop, zenoh's sending
    thread), and every wake-up preempting another agent's thread costs a context switch
    and the caches (docs/scaling.md, "Why the defaults are what they are"). No privilege
    is needed; False where the system has no such policy."""
    return _time_shared("SCHED_BATCH")


class RealtimeError(RuntimeError):
    """Real-time scheduling was asked for and this system does not allow it."""


class RealtimePriority:
    """SCHED_FIFO at ``priority`` for the threads on a process's critical path.

    Linux only, and it needs root or CAP_SYS_NICE. ``check`` (at start-up, on the main
    thread, before the zenoh session spawns its threads) tries it and puts back the
    thread's own policy (time-shared, unless the process was started under ``chrt``), so that
    only the threads that call ``enter`` (the control loop, the callbacks of the messages
    it waits for) run under it; zenoh's own threads stay time-shared. A FIFO thread
    preempts every time-shared one when it wakes, so a control tick is not late behind
    another process's work. ``None``: the default scheduling, and both calls do nothing.
    """

    def __init__(self, priority: int | None) -> None:
        if priority is not None and not 1 <= priority <= 99:
            raise ValueError(f"real-time priority must be in [1, 99], got {priority}")
        self.priority = priority
        self._local = threading.local()

    def _set(self, policy: int, priority: int) -> None:
        os.sched_setscheduler(0, policy, os.sched_param(priority))

    def check(self) -> None:
        """Try SCHED_FIFO on the calling thread, then put back the policy it had (a
        process started under ``chrt`` keeps it); RealtimeError if refused."""
        if self.priority is None:
            return
        try:
            policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
            self._set(os.SCHED_FIFO, self.priority)
            os.sched_setscheduler(0, policy, param)
        except (OSError, AttributeError) as exc:
            raise RealtimeError(
                f"real-time priority {self.priority} refused ({exc}): SCHED_FIFO needs Linux and "
                "root or CAP_SYS_NICE"
            ) from None

    def enter(self) -> None:
        """Run the calling thread under SCHED_FIFO (once per thread; cheap afterwards)."""
        if self.priority is None or getattr(self._local, "entered", False):
            return
        self._local.entered = True
        try:
            self._set(os.SCHED_FIFO, self.priority)
        except (OSError, AttributeError) as exc:
            logging.getLogger(__name__).warning("real-time priority refused on a thread: %s", exc)


def _quantile(sorted_values: list[float], q: float) -> float:
    """The q-quantile of sorted values, nearest rank (0.0 for none)."""
    if not sorted_values:
        return 0.0
    return sorted_values[min(len(sorted_values) - 1, int(q * len(sorted_values)))]


class TickMeter:
    """Times a loop for the diagnostics: period between tick starts, work per tick.

    ``start(now)`` at the top of a tick, ``done(now)`` when its work is published;
    ``window(now)`` returns the statistics since the previous window and starts a new one.
    Times are the monotonic clock [s], whatever clock the loop itself runs on.
    """

    def __init__(self, period: float) -> None:
        self.period = period
        self._periods: list[float] = []
        self._work: list[float] = []
        self._late = 0
        self._last_start: float | None = None
        self._tick_start = 0.0
        self._window_start: float | None = None

    def start(self, now: float) -> None:
        if self._window_start is None:
            self._window_start = now
        if self._last_start is not None:
            gap = now - self._last_start
            self._periods.append(gap)
            if gap > 1.5 * self.period:
                self._late += 1
        self._last_start = now
        self._tick_start = now

    def pause(self) -> None:
        """The loop waits on something else: the gap to the next ``start`` is not a period."""
        self._last_start = None

    def done(self, now: float) -> None:
        """The tick's work ends now (it started at ``start``)."""
        self._work.append(now - self._tick_start)

    def worked(self, seconds: float) -> None:
        """The tick's work took ``seconds`` in all (a loop that sleeps within a tick)."""
        self._work.append(seconds)

    def window(self, now: float) -> TickStats | None:
        if self._window_start is None:
            return None
        periods, work = sorted(self._periods), sorted(self._work)
        stats = TickStats(
            window=max(0.0, now - self._window_start),
            count=len(periods),
            late=self._late,
            period_p50=_quantile(periods, 0.5),
            period_p99=_quantile(periods, 0.99),
            period_max=periods[-1] if periods else 0.0,
            work_p50=_quantile(work, 0.5),
            work_p99=_quantile(work, 0.99),
        )
        self._periods, self._work, self._late = [], [], 0
        self._window_start = now
        return stats


LATENCY_RANGE = 60.0
"""The longest latency a LatencyMeter counts [s]: a longer one, or a negative one, compares
the monotonic clocks of two hosts (a state from another host carries its sender's)."""


class LatencyMeter:
    """Collects latencies [s] (from any thread) and summarises them per window."""

    def __init__(self) -> None:
        self._values: list[float] = []
        self._lock = threading.Lock()

    def add(self, latencies: Iterable[float]) -> None:
        """Latencies heard at once, each counted when within 0 .. LATENCY_RANGE."""
        kept = [v for v in latencies if 0.0 <= v <= LATENCY_RANGE]
        if kept:
            with self._lock:
                self._values.extend(kept)

    def window(self) -> LatencyStats | None:
        with self._lock:
            values, self._values = sorted(self._values), []
        if not values:
            return None
        return LatencyStats(
            count=len(values), p50=_quantile(values, 0.5), p99=_quantile(values, 0.99), max=values[-1]
        )


class StopSignal:
    """The first signal that set a stop event (``install_stop_handlers``), for a command
    that says how it ended: by the shell's convention, 128 + its number."""

    def __init__(self) -> None:
        self.signum: int | None = None

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name if self.signum is not None else "a stop"

    @property
    def exit_status(self) -> int:
        """128 + the signal's number (130: SIGINT, 143: SIGTERM); 1 when no signal stopped it."""
        return 128 + self.signum if self.signum is not None else 1


def install_stop_handlers(stop: threading.Event) -> StopSignal:
    """SIGINT, SIGTERM and SIGHUP set ``stop`` instead of raising; SIGQUIT writes every
    thread's Python traceback to stderr (the process's log) and carries on, so
    that a process that does not stop can say where it is before it is killed.
    Returns where the first of those signals is kept.

    SIGHUP (its terminal closed, an SSH session dropped) is a SIGTERM: by default it
    would end the process at once, leaving what it started running (``operator up``'s
    children are in sessions of their own, which the hangup does not reach) and a
    recording unfinished. A process started with SIGHUP ignored (``nohup``) keeps it so."""
    received = StopSignal()

    def handler(signum: int, _frame: object) -> None:
        if received.signum is None:
            received.signum = signum
        # Not stop.set() here: the handler runs on the main thread between two
        # bytecodes, possibly while that thread holds the event's own lock inside
        # stop.wait(), and Event.set() would wait for that lock for ever (a world
        # hung so at the end of a CI run).  Another thread sets it once it is free.
        threading.Thread(target=stop.set, name="stop-signal", daemon=True).start()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    if signal.getsignal(signal.SIGHUP) is not signal.SIG_IGN:
        signal.signal(signal.SIGHUP, handler)
    faulthandler.register(signal.SIGQUIT, all_threads=True)
    return received


class Interrupted(KeyboardInterrupt):
    """A signal asked a command that runs to its end to stop (``interrupt_on_signals``)."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        self.name = signal.Signals(signum).name
        super().__init__(self.name)


def interrupt_on_signals() -> None:
    """For a command that runs to its end and ends what it started in ``finally`` and
    ``with`` blocks (``operator bench``): SIGTERM, SIGINT unless the process started
    with it ignored (a shell's background job), and SIGHUP unless it started with it
    ignored (``nohup``), raise ``Interrupted`` in the main thread.
    Once: the same signals after the first are ignored, so that the cleanup the first
    began (stopping the processes the command started) runs to its end.  Without this,
    SIGTERM ends the interpreter at once and leaves those processes running."""

    def handler(signum: int, _frame: object) -> None:
        for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            if signal.getsignal(s) is handler:
                signal.signal(s, signal.SIG_IGN)
        if _deferral.depth:
            _deferral.pending = signum
            return
        raise Interrupted(signum)

    signal.signal(signal.SIGTERM, handler)
    for s in (signal.SIGINT, signal.SIGHUP):
        if signal.getsignal(s) is not signal.SIG_IGN:
            signal.signal(s, handler)


class _Deferral:
    """``interrupts_deferred``'s state: how deep the main thread is in it, the signal held."""

    depth = 0
    pending: int | None = None


_deferral = _Deferral()


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[None]:
    """On the main thread, around a step that must not be cut in two (a process started and
    recorded for the cleanup to stop): an ``Interrupted`` that ``interrupt_on_signals``
    would raise inside is raised once the outermost block ends, not before."""
    _deferral.depth += 1
    try:
        yield
    finally:
        _deferral.depth -= 1
        if not _deferral.depth and (signum := _deferral.pending) is not None:
            _deferral.pending = None
            raise Interrupted(signum)
