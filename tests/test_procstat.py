"""The machine as ``operator bench`` reads it (lab/procstat.py): the CPU time the hypervisor
stole, and the probe of each core's speed."""

from __future__ import annotations

import os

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
