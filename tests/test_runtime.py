"""Signals: SIGTERM asks a process to stop; SIGQUIT makes it say where every thread is; a
command that runs to its end is interrupted once, and its cleanup runs through."""

from __future__ import annotations

import select
import signal
import subprocess
import sys

from .terminal import from_a_terminal

PROGRAM = """
import threading, sys
from uavswarm.common.runtime import install_stop_handlers
stop = threading.Event()
signalled = install_stop_handlers(stop)
print("ready", flush=True)
stop.wait(30)
print("stopped" if stop.is_set() else "timed out", signalled.exit_status, flush=True)
"""


def test_sigquit_dumps_tracebacks_and_sigterm_stops() -> None:
    p = subprocess.Popen(
        [sys.executable, "-c", PROGRAM], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert p.stdout is not None and p.stdout.readline().strip() == "ready"
        p.send_signal(signal.SIGQUIT)
        assert p.stderr is not None
        ready, _, _ = select.select([p.stderr], [], [], 10.0)
        assert ready, "no traceback on stderr within 10 s of SIGQUIT"
        dump = [p.stderr.readline()]
        while dump[-1] and 'File "<string>"' not in dump[-1]:  # down to the program's own frame
            dump.append(p.stderr.readline())
        err = "".join(dump)
        assert p.poll() is None  # it dumped its threads and carries on
        p.send_signal(signal.SIGTERM)
        out, _ = p.communicate(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 0
    assert out.strip() == "stopped 143"
    assert "most recent call first" in err and 'File "<string>", line' in err, err


def test_sighup_stops_as_sigterm_does_with_its_own_exit_status() -> None:
    """A closed terminal's SIGHUP: the stop event set, not the process ended at once."""
    for sighup, expected in (("SIG_DFL", "stopped 129"), ("SIG_IGN", "timed out 1")):
        p = subprocess.Popen(
            from_a_terminal([sys.executable, "-c", PROGRAM.replace("30", "2")], sighup=sighup),
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            assert p.stdout is not None and p.stdout.readline().strip() == "ready"
            p.send_signal(signal.SIGHUP)
            out, _ = p.communicate(timeout=15)
        finally:
            if p.poll() is None:
                p.kill()
                p.wait()
        # Started under nohup (SIGHUP ignored), it stays ignored: the wait runs out.
        assert (p.returncode, out.strip()) == (0, expected), sighup


RACE = """
import os, signal, threading
from uavswarm.common.runtime import install_stop_handlers
stop = threading.Event()
install_stop_handlers(stop)
# The moment a world hung at: SIGTERM handled on the main thread while that thread
# holds the event's lock inside stop.wait() (Event keeps it in a private Condition).
with stop._cond:
    os.kill(os.getpid(), signal.SIGTERM)
    sum(range(1000))  # the handler runs between these bytecodes, the lock held
stop.wait(10)
print("stopped" if stop.is_set() else "timed out", flush=True)
"""


def test_sigterm_while_the_main_thread_holds_the_stop_events_lock_still_stops() -> None:
    p = subprocess.Popen([sys.executable, "-c", RACE], stdout=subprocess.PIPE, text=True)
    try:
        out, _ = p.communicate(timeout=15)
    finally:
        if p.poll() is None:  # hung: the handler waits for a lock its own thread holds
            p.kill()
            p.wait()
    assert p.returncode == 0
    assert out.strip() == "stopped"


HANDLED = """
def handled():
    # A signal a process sends itself has arrived when os.kill returns; its Python
    # handler runs at the next check between bytecodes, which a loop's jumps make.
    for _ in range(1000):
        pass
"""

ONCE = (
    HANDLED
    + """
import os, signal
from uavswarm.common.runtime import Interrupted, interrupt_on_signals
interrupt_on_signals()
try:
    os.kill(os.getpid(), signal.{first})
    handled()
    print("not interrupted", flush=True)
except Interrupted as exc:
    # The cleanup: the same signals again are ignored while it runs.
    os.kill(os.getpid(), signal.SIGTERM)
    os.kill(os.getpid(), signal.SIGINT)
    os.kill(os.getpid(), signal.SIGHUP)
    handled()
    print("interrupted by", exc.name, exc.signum, "and the cleanup ran through", flush=True)
"""
)


def _run(program: str, sigint: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        from_a_terminal([sys.executable, "-c", program], sigint),
        capture_output=True,
        text=True,
        timeout=30,
    )


def test_a_signal_interrupts_a_command_once_and_its_cleanup_runs_through() -> None:
    for first, number in (("SIGTERM", 15), ("SIGINT", 2), ("SIGHUP", 1)):
        done = _run(ONCE.format(first=first), "SIG_DFL")
        assert done.returncode == 0, done.stderr
        assert done.stdout.strip() == f"interrupted by {first} {number} and the cleanup ran through"


DEFERRED = (
    HANDLED
    + """
import os, signal
from uavswarm.common.runtime import Interrupted, interrupt_on_signals, interrupts_deferred
interrupt_on_signals()
steps = []
try:
    with interrupts_deferred():
        with interrupts_deferred():
            os.kill(os.getpid(), signal.{first})
            handled()
            steps.append("started")
        handled()
        steps.append("recorded")
    steps.append("not interrupted")
except Interrupted as exc:
    os.kill(os.getpid(), signal.SIGTERM)
    handled()
    print(*steps, "then interrupted by", exc.name, flush=True)
"""
)


def test_an_interrupt_in_a_deferred_block_is_raised_when_the_outermost_one_ends() -> None:
    for first in ("SIGTERM", "SIGINT"):
        done = _run(DEFERRED.format(first=first), "SIG_DFL")
        assert done.returncode == 0, done.stderr
        assert done.stdout.strip() == f"started recorded then interrupted by {first}"


def test_sigint_ignored_at_start_stays_ignored() -> None:
    """A shell's background job starts with SIGINT ignored: interrupt_on_signals leaves it so."""
    program = HANDLED + (
        "import os, signal\n"
        "from uavswarm.common.runtime import interrupt_on_signals\n"
        "interrupt_on_signals()\n"
        "os.kill(os.getpid(), signal.SIGINT)\n"
        "handled()\n"
        "print('still running', flush=True)\n"
    )
    done = _run(program, "SIG_IGN")
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "still running"
