"""The machine as ``operator bench`` reads it (lab/procstat.py): the CPU time the hypervisor
stole, the probe of each core's speed, and a process's memory."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from uavswarm.lab import procstat


def test_cpu_steal_share() -> None:
    assert procstat.steal_percent((100, 1000), (130, 1200)) == 15.0
    assert procstat.steal_percent((0, 0), (0, 0)) is None
    steal, total = procstat.cpu_steal()
    assert 0 <= steal <= total


def test_core_probe_times_a_loop_on_each_core_and_lets_the_thread_go() -> None:
    """The probe beside the simulator's runs: one time per CPU allowed, growing with the loop,
    and the thread free to run anywhere again after it."""
    allowed = os.sched_getaffinity(0)
    small, large = procstat.core_probe(10_000), procstat.core_probe(2_000_000)
    assert len(small) == len(large) == len(allowed)
    assert all(0.0 < a < b for a, b in zip(small, large, strict=True))
    assert os.sched_getaffinity(0) == allowed


def test_memory_shares_the_pages_a_second_interpreter_maps_too() -> None:
    """PSS divides the pages two interpreters share (libpython, the standard library's
    modules), so each one's PSS is below its RSS; its RSS is /proc's own VmRSS."""
    child = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"], stdin=subprocess.PIPE)
    try:
        for pid in (os.getpid(), child.pid):
            mem = procstat.memory_mb(pid)
            assert 0.0 < mem.pss < mem.rss
            status = dict(line.split(":", 1) for line in Path(f"/proc/{pid}/status").read_text().splitlines())
            assert abs(mem.rss - int(status["VmRSS"].split()[0]) / 1024) < 2.0
    finally:
        assert child.stdin is not None
        child.stdin.close()
        child.wait(10)
