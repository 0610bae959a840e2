"""``operator bench``'s processes: stopped by a signal in the middle of a run, it ends every
process it started (the world, the agents, the raw-zenoh probe), exits with 128 + the
signal's number and says so, and writes no document of a bench it did not finish; stopped
while its floor starts the skeleton's processes, it ends those started so far; its
start-up run with the world as the agents' router brings the swarm up."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from uavswarm.common.session import NetworkOptions
from uavswarm.lab.benchstartup import startup_run

from ..terminal import from_a_terminal
from .conftest import BIN, descendants, gone, print_logs, running_with, wait_for

pytestmark = [pytest.mark.system, pytest.mark.realtime]

ONE_REAL_TIME_RUN = [
    "--sizes", "4", "--scale-sizes", "", "--sim-sizes", "", "--lockstep-agents", "0",
    "--lockstep-scale", "", "--paced-sizes", "", "--course-sizes", "", "--startup-sizes", "",
    "--hand-sizes", "", "--no-floor", "--recorder-agents", "0",
]  # fmt: skip
"""The bench cut down to one real-time run of four agents."""


def _runs_probe(pid: int) -> bool:
    """Whether process ``pid`` is the bench's raw-zenoh probe (lab/benchprobe.py)."""
    try:
        return b"uavswarm.lab.benchprobe" in Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:  # gone meanwhile
        return False


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_stops_the_bench_and_every_process_it_started(tmp_path: Path, signum: int) -> None:
    out, runs, err_path = tmp_path / "out", tmp_path / "runs", tmp_path / "bench.err"
    with err_path.open("w") as err:
        proc = subprocess.Popen(
            from_a_terminal([str(BIN / "operator"), "bench", *ONE_REAL_TIME_RUN,
                             "--out", str(out), "--runs-dir", str(runs)]),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=err,
            start_new_session=True,
        )  # fmt: skip
    started: set[int] = set()
    try:
        wait_for(lambda: "all hover after" in err_path.read_text(), 120.0, "the bench's four agents hovering")
        # The probe starts once the agents hover, as the command goes: signalled while it runs.
        wait_for(lambda: any(_runs_probe(pid) for pid in descendants(proc.pid)), 10.0, "the bench's probe")
        started = descendants(proc.pid)
        assert len(started) >= 6, started  # the world, four agents and the probe, at least
        proc.send_signal(signum)
        proc.wait(60.0)
        text = err_path.read_text()
        name = signal.Signals(signum).name
        assert proc.returncode == 128 + signum, text
        assert f"operator bench: stopped by {name}: its processes are stopped, nothing written" in text, text
        left = [pid for pid in started if not gone(pid)]
        assert left == [], f"still running after the bench exited: {left}"
        assert not (out / "performance.md").exists()
    except BaseException:
        print_logs(err_path, runs)
        raise
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pid in started:  # what the failed test would otherwise leave behind
            if not gone(pid):
                os.kill(pid, signal.SIGKILL)


FLOOR = """
import sys
from uavswarm.common.runtime import Interrupted, interrupt_on_signals
from uavswarm.common.session import NetworkOptions
from uavswarm.lab.benchfloor import skeleton_run
interrupt_on_signals()
try:
    skeleton_run(64, NetworkOptions(swarm=sys.argv[1]), 5.0)
    print("finished", flush=True)
except Interrupted as exc:
    print("interrupted by", exc.name, flush=True)
"""
"""The bench's floor at N = 64 in a process of its own, as ``operator bench`` runs it."""


def test_a_signal_while_the_floor_starts_its_skeleton_ends_every_process_started(swarm_name: str) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-c", FLOOR, swarm_name],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    # Every process of the skeleton has its swarm's name among its arguments, whether it
    # was running when the signal came or started after (lab/benchfloor.py names it).
    skeleton = f"bench{proc.pid}-skeleton64"
    try:
        # The skeleton's 64 agents take seconds to start here: signalled once a few run.
        wait_for(lambda: len(descendants(proc.pid)) >= 4, 60.0, "the skeleton's first agents", poll=0.01)
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=60.0)
        assert proc.returncode == 0, out
        assert out.strip().endswith("interrupted by SIGTERM"), out
        left = running_with(skeleton)
        assert left == [], f"{len(left)} of the skeleton's processes still running: {left}"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        for pid in running_with(skeleton):  # what the failed test would otherwise leave behind
            os.kill(pid, signal.SIGKILL)


def test_the_world_as_the_agents_router_brings_the_swarm_up(tmp_path: Path, swarm_name: str) -> None:
    """``world-router``: the world's session is the router, the agents and the observer its
    clients; every process is seen alive, every agent hovers, every process exits 0."""
    r = startup_run(4, "world-router", NetworkOptions(swarm=swarm_name), tmp_path)
    logs = "\n".join(
        f"--- {p}\n{p.read_text(errors='replace')[-2000:]}" for p in sorted(tmp_path.rglob("*.log"))
    )
    assert "error" not in r, f"{r}\n{logs}"
    assert r["all_alive_s"] > 0 and r["all_hovering_s"] is not None, f"{r}\n{logs}"
    assert r["exit_codes_ok"], f"{r}\n{logs}"
