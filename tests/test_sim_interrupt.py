"""Ctrl-C and SIGTERM during a long compiled flight of ``operator sim``: a real process, a
real signal.  The compiled loop does not return to Python within a call, so the engine
flies each formation in slices of about a quarter of a second (sim/enginelaw.py
``fly_phase``); before, the signal waited for the formation's last tick."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from .terminal import from_a_terminal
from .waiting import wait_for

# Seven runs of 31 robots, the serial loop (below both of engine.py's thresholds for the
# parallel loops), for 20,000 simulated seconds: minutes of one core on any machine.
LONG = ["sim", "--agents", "31", "--runs", "7", "--duration", "20000", "--json"]

_CHILD = """
import sys
from uavswarm.sim import engine

def announced(loop):
    def call(*args):
        print(f"flying ticks {args[0]}..{args[1]}", file=sys.stderr, flush=True)
        return loop(*args)
    return call

law_loops = engine.law_loops

def loops_announced(*args, **kwargs):
    flights, rate, params = law_loops(*args, **kwargs)
    return type(flights)(*map(announced, flights)), rate, params

engine.law_loops = loops_announced  # says on stderr when each call of the loop begins
from uavswarm.operator.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _cpu_seconds(pid: int) -> float:
    """The CPU time process ``pid`` has used, user and system [s] (/proc/PID/stat)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_ends_a_long_flight_at_once(signum: int) -> None:
    proc = subprocess.Popen(
        from_a_terminal([sys.executable, "-c", _CHILD, *LONG]),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
    )
    lines: list[str] = []
    flying = threading.Event()

    def read() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            lines.append(line.rstrip("\n"))
            # The flight itself, past the engine's warm-up (two ticks of two robots).
            if line.startswith("flying ticks 0..") and int(line.split("..")[1]) > 2:
                flying.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        assert flying.wait(300), lines
        # Then a second of its CPU: the signal comes inside the compiled loop, not as it is called.
        cpu0 = _cpu_seconds(proc.pid)

        def spent() -> bool:
            return proc.poll() is not None or _cpu_seconds(proc.pid) >= cpu0 + 1.0

        wait_for(spent, 120.0, "a second of its CPU")
        assert proc.poll() is None, lines
        proc.send_signal(signum)
        t0 = time.monotonic()
        # A flight of many minutes: on the old engine this waited for its end.
        proc.wait(timeout=60)
        reader.join(10)
        out = proc.stdout.read() if proc.stdout is not None else ""
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    name = signal.Signals(signum).name
    assert proc.returncode == 128 + signum, lines
    assert lines[-1] == f"operator sim: interrupted by {name}: the flights are stopped, nothing is printed"
    assert not any("Traceback" in line for line in lines), lines
    assert out == ""
    print(f"{name}: ended {time.monotonic() - t0:.2f} s after the signal")
