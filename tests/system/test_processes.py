"""Process-level behaviour: the agents' compiled step, direct radio mode, the lockstep world
paced at a factor of real time, the world's per-period radio delivery, and Ctrl-C of
``operator up``."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from uavswarm.common.keys import Keys
from uavswarm.core.formation import Formation, Shape

from .conftest import BIN, RunningSwarm, gone, operator_cli, wait_for
from .test_operator_cli import spaced

pytestmark = pytest.mark.system


def _circle_of_four_who_hear_each_other(swarm: RunningSwarm, swarm_name: str) -> None:
    """Four agents publishing, commanded to a circle, form it evenly, each hearing three."""
    swarm.wait(lambda o: len(o.live_states()) == 4, 30.0, "four agents publishing")
    r = operator_cli("set-formation", "circle", "--radius", "0.8", "--swarm", swarm_name)
    assert r.returncode == 0, r.stderr
    swarm.wait(spaced(Formation(shape=Shape.CIRCLE, radius=0.8), 4), 25.0, "even circle")
    states = swarm.observer.live_states()
    assert all(len(s.neighbours) == 3 for s in states.values())


def _policies(pid: int) -> set[int]:
    """The scheduling policies of process ``pid``'s threads (one that ends meanwhile skipped)."""
    seen = set()
    for tid in os.listdir(f"/proc/{pid}/task"):
        with contextlib.suppress(ProcessLookupError, FileNotFoundError):
            seen.add(os.sched_getscheduler(int(tid)))
    return seen


def test_the_agents_fly_their_compiled_step(
    start_swarm: Callable[..., RunningSwarm], swarm_name: str, agents_compiled: Path | None
) -> None:
    """Agent processes started as `operator up` starts them select the compiled build of
    their step (agent/native.py; built by the session's fixture) and form the circle with it,
    in lockstep at the normal policy (``--scheduling``'s default there), as the world."""
    if agents_compiled is None:
        pytest.skip("no C compiler: the agents run interpreted (agent/native.py)")
    swarm = start_swarm(4, swarm_name)
    _circle_of_four_who_hear_each_other(swarm, swarm_name)
    for i in range(1, 5):
        log = (swarm.local.out_dir / f"agent-{i}.log").read_text()
        assert f"control step compiled ({agents_compiled})" in log, log
    children = {c.name: c.pid for c in swarm.local.children}
    assert all(_policies(pid) == {os.SCHED_OTHER} for pid in children.values())


def test_direct_radio_mode_forms_a_circle(start_swarm: Callable[..., RunningSwarm], swarm_name: str) -> None:
    """Agents that hear agent/*/state themselves (as on real vehicles), range-filtered."""
    swarm = start_swarm(4, swarm_name, agent_args=["--radio", "direct", "--range", "2.0"])
    _circle_of_four_who_hear_each_other(swarm, swarm_name)
    log = (swarm.local.out_dir / "agent-1.log").read_text()
    assert "radio direct" in log


def test_lockstep_paced_at_twice_real_time_forms_a_circle_no_faster(
    start_swarm: Callable[..., RunningSwarm], swarm_name: str
) -> None:
    """``--real-time-factor 2``: the lockstep world waits for every agent and opens no
    tick sooner than half a period after the last was due, so its simulated time runs
    at most twice as fast as the wall's, and the agents still form the circle."""
    swarm = start_swarm(4, swarm_name, world_args=["--real-time-factor", "2"])
    swarm.wait(lambda o: o.truth is not None, 30.0, "the world's truth")
    sim0, wall0 = swarm.sim_time, time.monotonic()
    _circle_of_four_who_hear_each_other(swarm, swarm_name)
    sim, wall = swarm.sim_time - sim0, time.monotonic() - wall0
    assert sim > 1.0  # the circle took simulated time
    assert sim <= 2.0 * wall + 0.05  # a truth's skew at either end: at most 20 ms simulated each


@pytest.mark.realtime
def test_per_period_radio_delivery_forms_a_circle(
    start_swarm: Callable[..., RunningSwarm], swarm_name: str
) -> None:
    """Real time: the world delivers the states of each period with the next measurements,
    one message per agent per period: agents hear each other (no radio/<id> message
    needed). Lockstep always delivers so; this is the real-time clock's option. Every
    thread of the agents, zenoh's among them, runs under SCHED_BATCH (``--scheduling``'s
    default in real time), the world's at the normal policy."""
    swarm = start_swarm(4, swarm_name, world_args=["--radio-delivery", "period"], clock="realtime")
    seen: list[str] = []
    sub = swarm.observer.session.declare_subscriber(
        Keys(swarm_name).radio_delivery_any, lambda sample: seen.append(str(sample.key_expr))
    )
    try:
        _circle_of_four_who_hear_each_other(swarm, swarm_name)
    finally:
        sub.undeclare()
    assert seen == []  # every state rode with a measurement
    children = {c.name: c.pid for c in swarm.local.children}
    for i in range(1, 5):
        assert _policies(children[f"agent-{i}"]) == {os.SCHED_BATCH}
    assert _policies(children["world"]) == {os.SCHED_OTHER}


@pytest.mark.realtime
@pytest.mark.parametrize("topology", ["mesh", "router"])
def test_ctrl_c_of_up_lands_and_leaves_nothing_running(
    swarm_name: str, tmp_path: Path, topology: str
) -> None:
    """Through a router too (``--topology router``, the default from 32 agents): an
    ``operator status`` with no network flags finds it and sees the swarm through it,
    and the router is stopped after the world."""
    out = tmp_path / "up"
    command = [str(BIN / "operator"), "up", "--agents", "3", "--out", str(out), "--swarm", swarm_name]
    proc = subprocess.Popen(
        [*command, "--topology", topology],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    pids: list[int] = []
    try:
        wait_for(lambda: (out / "processes.json").exists(), 30.0, "processes.json")
        processes = json.loads((out / "processes.json").read_text())
        assert ("router" in processes) == (topology == "router")
        pids = [int(p) for p in processes.values()]
        r_status: dict[str, object] = {}

        def all_hovering() -> bool:
            r = operator_cli("status", "--json", "--swarm", swarm_name, "--wait", "1")
            r_status.update(json.loads(r.stdout) if r.returncode == 0 else {})
            return [a["mode"] for a in r_status.get("agents", [])] == ["hovering"] * 3  # type: ignore[attr-defined]

        wait_for(all_hovering, 90.0, "three agents hovering", poll=0.5)
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=60)
        assert proc.returncode == 0, stderr
        assert "all 4 processes exited 0" in stderr
        assert ("a client of the router on tcp/127.0.0.1:" in stderr) == (topology == "router")
        for pid in pids:
            assert gone(pid), f"pid {pid} still running"
        for i in (1, 2, 3):
            log = (out / f"agent-{i}.log").read_text()
            assert "mode landing -> landed" in log, log[-2000:]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pid in pids:
            if not gone(pid):
                os.kill(pid, signal.SIGKILL)
