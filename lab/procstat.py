"""The machine and its processes as ``operator bench`` reads them, from /proc: CPU, memory,
package versions, the speed of a core at the moment, the CPU time of a process and the CPU
time the hypervisor stole."""

from __future__ import annotations

import os
import platform
import sys
import time
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any, NamedTuple

# The machine ------------------------------------------------------------------


def machine() -> dict[str, Any]:
    """The machine a bench or a study ran on, for its record: the CPU's model, the cores,
    the memory, the interpreter and the packages that decide its speed."""
    cpu = platform.processor() or platform.machine()
    ram_kb = 0
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                ram_kb = int(line.split()[1])
    except OSError:
        pass
    versions = {}
    for dist in ("eclipse-zenoh", "numpy", "numba", "scipy", "control", "msgpack"):
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            versions[dist] = "absent"
    return {
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "cpu": cpu,
        "cores": os.cpu_count(),
        "ram_gb": round(ram_kb / 1024 / 1024, 1),
        "os": f"{platform.system()} {platform.release()}",
        "python": platform.python_version(),
        # The interpreter every process of a run starts on (the operator's own): builds of
        # one version differ by a fifth in speed (with PGO and LTO or without).
        "interpreter": os.path.realpath(sys.executable),
        "packages": versions,
        "load_average_at_start": [round(x, 2) for x in os.getloadavg()],
    }


def loop_ms(count: int = 1_000_000) -> float:
    """Milliseconds of a plain Python loop of ``count`` additions on the calling thread."""
    t0 = time.perf_counter()
    total = 0
    for i in range(count):
        total += i
    return round((time.perf_counter() - t0) * 1000.0, 1)


def core_probe(count: int = 1_000_000) -> list[float]:
    """``loop_ms`` on each CPU this process may run on, in turn (the thread pinned to it, then
    let go): the speed of each core at this moment.  A shared VM's cores can each change
    it by half from one second to the next with no CPU steal at all, so the bench takes it
    beside the runs whose speed it states."""
    allowed = os.sched_getaffinity(0)
    try:
        out = []
        for cpu in sorted(allowed):
            os.sched_setaffinity(0, {cpu})
            out.append(loop_ms(count))
        return out
    finally:
        os.sched_setaffinity(0, allowed)


# Processes, from /proc ---------------------------------------------------------

_TICKS = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def cpu_steal() -> tuple[int, int]:
    """(steal, total) jiffies of all CPUs since boot, from /proc/stat ((0, 0) where unknown):
    the time the hypervisor gave this virtual machine's CPUs to others."""
    try:
        fields = [int(x) for x in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
    except (OSError, ValueError, IndexError):
        return 0, 0
    # user nice system idle iowait irq softirq steal [guest guest_nice: inside user]
    return (fields[7] if len(fields) > 7 else 0), sum(fields[:8])


def steal_percent(before: tuple[int, int], after: tuple[int, int]) -> float | None:
    """The share of CPU time stolen between two ``cpu_steal`` readings [%]."""
    total = after[1] - before[1]
    return round(100.0 * (after[0] - before[0]) / total, 1) if total > 0 else None


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of ``pid`` [s]."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _TICKS


class Memory(NamedTuple):
    """A process's memory [MB]."""

    rss: float
    """Resident: every page it maps, shared or not."""
    pss: float
    """Proportional: each page it maps divided by the number of processes that map it, so
    that the PSS of a swarm's processes adds up to the memory they take together (their
    copies of libpython and zenoh's library counted once)."""


def memory_mb(pid: int) -> Memory:
    """RSS and PSS of ``pid`` (/proc/PID/smaps_rollup)."""
    kb = {}
    for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
        name, _, rest = line.partition(":")
        if name in ("Rss", "Pss"):
            kb[name] = int(rest.split()[0])
    return Memory(kb.get("Rss", 0) / 1024, kb.get("Pss", 0) / 1024)
