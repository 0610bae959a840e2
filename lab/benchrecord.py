"""What recording costs a live swarm: ``operator record --mcap`` beside a real-time run
of the bench (lab/benchruns.py ``realtime_run(..., beside=recording)``), its CPU and
the file it writes. The bench compares the run's late ticks with the run of the same N
without it, measured in the same bench."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from pathlib import Path
from typing import Any

from uavswarm.common.runtime import interrupts_deferred
from uavswarm.common.session import NetworkOptions, as_argv
from uavswarm.lab.procstat import cpu_seconds

Beside = Callable[[NetworkOptions, Path], AbstractContextManager[dict[str, Any]]]
"""A process run beside a swarm: given its network and the run's directory, a context
manager around the run yielding its figures."""

STOP_TIMEOUT = 60.0
"""Longest wait for the recorder to write what it queued and exit [s]."""


@contextmanager
def nothing_beside(_net: NetworkOptions, _out: Path) -> Iterator[dict[str, Any]]:
    """No process beside the swarm."""
    yield {}


def _stop(proc: subprocess.Popen[bytes] | None) -> int | None:
    """The recorder stopped as Ctrl-C stops it (killed if it does not stop): its exit code,
    None if it had to be killed or was never started."""
    if proc is None:
        return None
    proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(STOP_TIMEOUT)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        return None


@contextmanager
def recording(net: NetworkOptions, out: Path) -> Iterator[dict[str, Any]]:
    """``operator record --mcap out/flight.mcap`` on ``net``'s swarm while the block runs;
    then stopped as Ctrl-C stops it. Yields the figures, filled in on leaving: its CPU
    over its life [% of one core], exit code, and the file's size [MB, MB per minute]."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / "flight.mcap"
    log = (out / "record.log").open("wb")
    figures: dict[str, Any] = {}
    t0 = time.monotonic()
    proc: subprocess.Popen[bytes] | None = None
    try:
        with interrupts_deferred():  # the recorder started is the recorder stopped below
            proc = subprocess.Popen(
                [sys.executable, "-m", "uavswarm.operator.cli", *as_argv(net), "record", "--mcap", str(path)],
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
            )
            t0 = time.monotonic()
        yield figures
    finally:
        wall = time.monotonic() - t0
        cpu = cpu_seconds(proc.pid) if proc is not None and proc.poll() is None else None
        code = _stop(proc)
        drain = time.monotonic() - t0 - wall
        log.close()
        size = path.stat().st_size / 1e6 if path.exists() else 0.0
        figures.update(
            {
                "cpu_percent": round(100.0 * cpu / wall, 1) if cpu is not None and wall > 0 else None,
                "wall_s": round(wall, 1),
                "stop_s": round(drain, 2),
                "exit_code": code,
                "mcap_mb": round(size, 2),
                "mcap_mb_per_min": round(size * 60.0 / wall, 2) if wall > 0 else None,
            }
        )
