"""Fault injection with real processes (docs/faults.md): SIGKILL, SIGSTOP, world loss, late joiners,
fail/recover, the paper's scenario 1, a killed operator.

Every swarm runs on the lockstep clock and every deadline is in simulated seconds,
except where real time is what is tested (a frozen process is found by its zenoh
lease, which runs on the wall clock).
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from uavswarm.core.constants import RHO_C
from uavswarm.core.formation import Formation, Shape, expected_spacing
from uavswarm.core.metrics import min_pairwise_distance
from uavswarm.core.types import AgentMode, VehicleStatus
from uavswarm.operator.observer import SwarmObserver

from .conftest import BIN, RunningSwarm, logs_on_failure, operator_cli, sim_time, up_scenario, wait_for
from .test_operator_cli import spaced

pytestmark = pytest.mark.system

CIRCLE = Formation(shape=Shape.CIRCLE, radius=0.8)
LINE = Formation(shape=Shape.LINE, radius=0.8, alpha=0.785)


class Closest(float):
    """A distance [m] that says when and between whom it happened."""

    where: str = ""

    def __repr__(self) -> str:
        return f"{float(self):.3f} m ({self.where})"


def min_distance(obs: SwarmObserver, since: float = 0.0) -> Closest:
    """Minimum pairwise distance of airborne vehicles in the recorded truth [m]."""
    best, where = math.inf, "no sample"
    for s in list(obs.truth_log):
        if s.received < since:
            continue
        air = [v for v in s.truth.vehicles if v.pos[2] > 0.05]
        if len(air) >= 2 and min_pairwise_distance([v.pos for v in air]) < best:
            best = min_pairwise_distance([v.pos for v in air])
            where = f"t={s.truth.t:.2f} s: " + ", ".join(
                f"{v.id} {v.status.value} ({v.pos[0]:.2f}, {v.pos[1]:.2f}, {v.pos[2]:.2f})" for v in air
            )
    c = Closest(best)
    c.where = where
    return c


def put(swarm: RunningSwarm, *args: str) -> None:
    """Put a command once every agent hovers (the faults, not the take-off, are under test)."""
    swarm.wait(
        lambda o: (
            len(o.live_states()) == len(o.alive_agents) > 0
            and all(s.mode in (AgentMode.HOVERING, AgentMode.IN_FORMATION) for s in o.live_states().values())
        ),
        30.0,
        "every agent hovering",
    )
    r = operator_cli(*args, "--swarm", swarm.name)
    assert r.returncode == 0, r.stderr


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / 100.0  # utime + stime, clock ticks


@pytest.mark.parametrize(
    ("formation", "victim", "topology"),
    [(CIRCLE, 3, "mesh"), (LINE, 1, "mesh"), (CIRCLE, 3, "router")],
    ids=["circle-kill-3", "line-kill-1", "circle-kill-3-through-a-router"],
)
def test_sigkill_then_restart(
    start_swarm: Callable[..., RunningSwarm],
    swarm_name: str,
    formation: Formation,
    victim: int,
    topology: str,
) -> None:
    """In the peer mesh, and through a router (the default topology from ``ROUTER_FROM`` agents)."""
    swarm = start_swarm(5, swarm_name, topology=topology)
    obs = swarm.observer
    args = ["set-formation", formation.shape.value, "--radius", "0.8"]
    if formation.shape is Shape.LINE:
        args += ["--alpha", str(formation.alpha)]
    put(swarm, *args)
    swarm.wait(spaced(formation, 5), 30.0, "five evenly spaced")
    t_kill = swarm.sim_time
    swarm.local.child(f"agent-{victim}").process.send_signal(signal.SIGKILL)

    # Survivors drop it (liveliness) and re-space for N = 4 within 15 s.
    swarm.wait(
        lambda o: (
            all(victim not in s.neighbours for s in o.live_states().values()) and len(o.live_states()) == 4
        ),
        2.0,
        f"survivors drop agent {victim}",
    )
    swarm.wait(
        spaced(formation, 4), 15.0, f"four evenly spaced (lambda {expected_spacing(formation, 4):.3f})"
    )
    assert swarm.sim_time - t_kill < 16.0
    swarm.wait(
        lambda o: o.vehicle_status(victim) in (VehicleStatus.LANDING, VehicleStatus.LANDED),
        2.0,
        "the dead agent's vehicle landing by itself",
    )

    # The same agent started again: it learns the formation from its peers within 1 s
    # of its first state, takes off, and all five re-space within 20 s.
    swarm.local.start_agent(victim)
    swarm.wait_wall(lambda o: victim in o.live_states(), 60.0, "restarted agent publishing")
    first = swarm.sim_time
    epoch = max(s.epoch for s in obs.live_states().values())
    swarm.wait(
        lambda o: (st := o.live_states().get(victim)) is not None and st.epoch == epoch,
        1.0,
        "restarted agent adopts the current formation",
    )
    assert swarm.sim_time - first <= 1.0
    # A state not heard for 0.5 s of wall clock (a loaded machine) is not live: wait on.
    swarm.wait(
        lambda o: (st := o.live_states().get(victim)) is not None and st.mode is AgentMode.IN_FORMATION,
        15.0,
        "rejoined",
    )
    swarm.wait(spaced(formation, 5), 20.0, "five evenly spaced again")
    assert min_distance(obs) > RHO_C
    assert not swarm.local.crashed(), [c.name for c in swarm.local.crashed()]


@pytest.mark.realtime
@pytest.mark.parametrize("topology", ["mesh", "router"])
def test_sigstop_then_sigcont(
    start_swarm: Callable[..., RunningSwarm], swarm_name: str, topology: str
) -> None:
    """Real time: a frozen agent keeps its liveliness token until its 1 s zenoh lease
    expires on the wall clock; its peers must drop it by then. Through a router too:
    the router ends the frozen client's session at its lease, and tells the others."""
    swarm = start_swarm(4, swarm_name, clock="realtime", topology=topology)
    put(swarm, "set-formation", "circle")
    swarm.wait(spaced(CIRCLE, 4), 30.0, "four evenly spaced")
    frozen = swarm.local.child("agent-2").process
    frozen.send_signal(signal.SIGSTOP)
    try:
        t0 = time.monotonic()
        swarm.wait_wall(
            lambda o: all(2 not in s.neighbours for i, s in o.live_states().items() if i != 2),
            1.0,
            "peers drop the frozen agent within 1 s",
        )
        assert time.monotonic() - t0 <= 1.0
        swarm.wait(spaced(CIRCLE, 3), 15.0, "three evenly spaced")
        swarm.wait(
            lambda o: o.vehicle_status(2) in (VehicleStatus.LANDING, VehicleStatus.LANDED),
            2.0,
            "the frozen agent's vehicle lands itself",
        )
    finally:
        frozen.send_signal(signal.SIGCONT)
    swarm.wait(spaced(CIRCLE, 4), 25.0, "four evenly spaced after SIGCONT")
    assert frozen.poll() is None  # the same process came back
    assert min_distance(swarm.observer) > RHO_C


def test_lockstep_goes_on_without_a_frozen_agent_after_one_timeout(
    start_swarm: Callable[..., RunningSwarm], swarm_name: str
) -> None:
    """Lockstep: a frozen agent keeps its token until its 10 s lease expires; the world
    waits --lockstep-timeout for it once, then goes on without it (its vehicle lands
    itself, the others re-space) until it answers again after SIGCONT."""
    swarm = start_swarm(4, swarm_name, world_args=["--lockstep-timeout", "0.5"])
    put(swarm, "set-formation", "circle")
    swarm.wait(spaced(CIRCLE, 4), 30.0, "four evenly spaced")
    frozen = swarm.local.child("agent-2").process
    frozen.send_signal(signal.SIGSTOP)
    try:
        t_frozen = swarm.sim_time
        swarm.wait_wall(
            lambda o: sim_time(o) - t_frozen >= 1.0, 8.0, "a second of simulated time without agent 2"
        )
        assert 2 in swarm.observer.alive_agents  # its lease has not expired: the world did not wait for it
        swarm.wait(
            lambda o: o.vehicle_status(2) in (VehicleStatus.LANDING, VehicleStatus.LANDED),
            2.0,
            "the frozen agent's vehicle lands itself",
        )
        swarm.wait(spaced(CIRCLE, 3), 15.0, "three evenly spaced")
    finally:
        frozen.send_signal(signal.SIGCONT)
    swarm.wait(spaced(CIRCLE, 4), 25.0, "four evenly spaced after SIGCONT")
    assert frozen.poll() is None
    assert min_distance(swarm.observer) > RHO_C
    log = (swarm.local.out_dir / "world.log").read_text()
    assert "no reply from agents [2]: going on without them until they reply" in log


@pytest.mark.parametrize("topology", ["mesh", "router"])
def test_world_killed_and_restarted(
    start_swarm: Callable[..., RunningSwarm], swarm_name: str, topology: str
) -> None:
    """Through a router too: the new world is the router's client, as the agents are."""
    swarm = start_swarm(4, swarm_name, topology=topology)
    put(swarm, "set-formation", "circle")
    swarm.wait(spaced(CIRCLE, 4), 30.0, "four evenly spaced")
    swarm.local.child("world").process.send_signal(signal.SIGKILL)
    swarm.wait_wall(lambda o: not o.world_alive, 2.0, "world gone")
    last = swarm.observer.truth
    agents = [c.process.pid for c in swarm.local.agent_children]
    cpu0 = [cpu_seconds(p) for p in agents]
    t0 = time.monotonic()
    wait_for(lambda: time.monotonic() - t0 >= 3.0, 4.0, "three seconds without a world")
    cpu = [cpu_seconds(p) - c for p, c in zip(agents, cpu0, strict=True)]
    assert all(c < 1.0 for c in cpu), f"agents spin without a world: {cpu} s of CPU in 3 s"
    for c in swarm.local.agent_children:
        assert c.process.poll() is None, f"{c.name} exited without a world"
        assert "world gone" in c.log_path.read_text()
    swarm.local.start_world()
    # The new world's clock starts again from zero: wait for its first truth.
    swarm.wait_wall(lambda o: o.world_alive and o.truth is not last, 60.0, "the new world's truth")
    swarm.wait(spaced(CIRCLE, 4), 40.0, "four evenly spaced with the new world")
    since = swarm.observer.truth.received if swarm.observer.truth else 0.0
    assert min_distance(swarm.observer, since) > RHO_C


def test_fail_and_recover_commands(start_swarm: Callable[..., RunningSwarm], swarm_name: str) -> None:
    swarm = start_swarm(4, swarm_name)
    put(swarm, "set-formation", "circle")
    swarm.wait(spaced(CIRCLE, 4), 30.0, "four evenly spaced")
    r = operator_cli("fail", "2", "--swarm", swarm.name)
    assert r.returncode == 0 and "status failed" in r.stdout, r.stderr
    swarm.wait(spaced(CIRCLE, 3), 15.0, "three evenly spaced")
    swarm.wait(
        lambda o: o.truth is not None and all(2 not in link for link in o.truth.truth.links),
        1.0,
        "no radio link to the failed vehicle",
    )
    swarm.wait(
        lambda o: next(v for v in o.truth.truth.vehicles if v.id == 2).pos[2] < 0.05,
        5.0,
        "the failed vehicle landed, out of the formation plane",
    )
    r = operator_cli("recover", "2", "--swarm", swarm.name)
    assert r.returncode == 0, r.stderr
    swarm.wait(spaced(CIRCLE, 4), 20.0, "four evenly spaced after recover")
    assert min_distance(swarm.observer) > RHO_C
    for bad in (["fail", "0"], ["fail", "x"], ["recover", "-1"], ["fail", "1.5"]):
        r = operator_cli(*bad, "--swarm", swarm.name)
        assert r.returncode == 2 and "ID must be a positive integer" in r.stderr, (bad, r.stderr)
    r = operator_cli("fail", "9", "--swarm", swarm.name)
    assert r.returncode == 2 and "no vehicle 9" in r.stderr


def test_conflicting_commands_end_on_one(start_swarm: Callable[..., RunningSwarm], swarm_name: str) -> None:
    swarm = start_swarm(4, swarm_name)
    cmds = [
        [str(BIN / "operator"), "set-formation", *a, "--swarm", swarm.name]
        for a in (["circle", "--radius", "0.7"], ["line", "--alpha", "0.3"])
    ]
    procs = [subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for c in cmds]
    for p in procs:
        p.communicate(timeout=60)
        assert p.returncode == 0

    def agreed(o: SwarmObserver) -> bool:
        states = o.live_states()
        return len(states) == 4 and len({s.command for s in states.values()}) == 1

    swarm.wait(agreed, 3.0, "every agent on the same command")
    states = swarm.observer.live_states().values()
    newest = max(s.epoch for s in states)
    assert all(s.epoch == newest for s in states)


def test_paper_scenario_1(swarm_name: str, tmp_path: Path) -> None:
    """Fig. 7: 1.13 m with four, 1.39 m with three after UAV 1 leaves, 1.13 m when it returns."""
    out = tmp_path / "run"
    proc = up_scenario("paper-1", 4, swarm_name, out, "--clock", "lockstep")
    with logs_on_failure(proc, out):
        assert proc.returncode == 0, proc.stderr[-3000:]
        report = json.loads(proc.stdout)
        phases = report["phases"]
        assert [p["label"] for p in phases] == ["circle", "fail 1", "recover 1"]
        for p, n, lam in zip(phases, (4, 3, 4), (1.131, 1.386, 1.131), strict=True):
            assert p["agents"] == n
            assert p["expected_spacing"] == pytest.approx(lam, abs=5e-4)
            assert all(abs(d - lam) <= 0.05 * lam for d in p["adjacent_distances"]), p
            assert p["settle_time"] is not None
        assert report["min_distance"] > RHO_C and report["passed"] is True


def test_killed_operator_leaves_last_formation(
    start_swarm: Callable[..., RunningSwarm], swarm_name: str
) -> None:
    swarm = start_swarm(4, swarm_name)
    log_path = swarm.local.out_dir / "scenario.log"
    log = log_path.open("w")
    scenario = subprocess.Popen(
        [str(BIN / "operator"), "scenario", "paper-2", "--swarm", swarm.name],
        stdout=log,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
    )
    try:
        line = Formation(shape=Shape.LINE, radius=0.8, alpha=math.pi / 4)

        def commanded(shape: Shape) -> Callable[[SwarmObserver], bool]:
            return lambda o: any(
                s.command is not None and s.command.formation.shape is shape for s in o.live_states().values()
            )

        # The timeline runs on the world's clock from the scenario's start: the circle at
        # 15 s, the line at 30 s. The process's own start-up takes a few wall seconds,
        # which the lockstep world turns into more simulated ones.
        swarm.wait(commanded(Shape.CIRCLE), 90.0, "the scenario's circle command")
        swarm.wait(commanded(Shape.LINE), 20.0, "the scenario's line command, 15 s after the circle")
        scenario.send_signal(signal.SIGKILL)
        scenario.wait(10)
        swarm.wait(spaced(line, 4), 15.0, "four in the line")
        t0 = swarm.sim_time
        swarm.wait(lambda o: sim_time(o) > t0 + 3.0, 5.0, "three more seconds")
        assert spaced(line, 4)(swarm.observer), "the swarm left the last commanded formation"
    except AssertionError:
        print("--- operator scenario\n" + log_path.read_text()[-3000:])
        raise
    finally:
        if scenario.poll() is None:
            scenario.kill()
            scenario.wait()
        log.close()
