"""Fixtures for system tests: real processes over real zenoh sessions on loopback.

Every test gets its own swarm name, waits on observed conditions (liveliness
tokens, states on the network) with deadlines, prints the processes' logs when
it fails, and stops every process it started, by PID.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from uavswarm.agent import native
from uavswarm.common.keys import Keys
from uavswarm.common.session import NetworkOptions, open_session
from uavswarm.operator.launcher import LocalRouter, LocalSwarm
from uavswarm.operator.observer import SwarmObserver

from ..waiting import wait_for as wait_for  # the system tests take it from here

BIN = Path(sys.executable).parent
_counter = itertools.count()


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Iterator[None]:
    outcome = yield
    rep = outcome.get_result()
    setattr(item, f"rep_{rep.when}", rep)


def failed(request: pytest.FixtureRequest) -> bool:
    rep = getattr(request.node, "rep_call", None)
    return rep is None or rep.failed


@pytest.fixture(scope="session", autouse=True)
def agents_compiled() -> Path | None:
    """The agents' compiled step (agent/native.py), built if missing (about a minute of CPU,
    once per change of the sources): the system tests fly the agents as `make demo` does.
    None where there is no C compiler: the agents then run interpreted."""
    if native.compiler() is None:
        return None
    return native.build(quiet=True)


@pytest.fixture
def swarm_name() -> str:
    return f"t{os.getpid()}-{next(_counter)}"


def up_scenario(
    scenario: str, agents: int, swarm: str, out: Path, *flags: str
) -> subprocess.CompletedProcess[str]:
    """``operator up --agents N --scenario NAME --json``, as a user runs it."""
    return subprocess.run(
        [
            str(BIN / "operator"),
            "up",
            "--agents",
            str(agents),
            "--scenario",
            scenario,
            "--json",
            "--out",
            str(out),
            "--swarm",
            swarm,
            *flags,
        ],
        capture_output=True,
        text=True,
        timeout=300,
        stdin=subprocess.DEVNULL,
    )


@contextlib.contextmanager
def logs_on_failure(proc: subprocess.CompletedProcess[str], out: Path) -> Iterator[None]:
    """Print the operator's stderr and every process log if an assertion fails."""
    try:
        yield
    except AssertionError:
        print(proc.stdout[-4000:])
        print(proc.stderr[-4000:])
        for log in sorted(out.glob("*.log")):
            print(f"--- {log.name}\n" + "\n".join(log.read_text().splitlines()[-40:]))
        raise


def operator_cli(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    """Run the installed ``operator`` console script."""
    return subprocess.run(
        [str(BIN / "operator"), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
    )


STALL = 30.0
"""A world whose simulated clock has not moved for this long [s, wall] has stalled."""


def sim_time(o: SwarmObserver) -> float:
    """The world's clock as its truth carries it [s, simulated]; 0 before the first."""
    return o.truth.truth.t if o.truth is not None else 0.0


def wait_sim(
    obs: SwarmObserver, predicate: Callable[[SwarmObserver], bool], seconds: float, what: str
) -> None:
    """Block until ``predicate`` holds, at most ``seconds`` of the world's simulated time.

    The deadline is on the world's clock, so a loaded machine (lockstep, or a real-time
    world that falls behind) slows the test, not its verdict. A world whose clock stops
    for STALL wall seconds fails the wait as stalled.
    """
    start = sim_time(obs)
    held = [False]

    def done(o: SwarmObserver) -> bool:
        held[0] = predicate(o)
        return held[0] or sim_time(o) - start > seconds

    last, moved = start, time.monotonic()
    while True:
        obs.wait_until(done, 1.0)
        if held[0]:
            return
        now = sim_time(obs)
        if now - start > seconds:
            raise AssertionError(f"not within {seconds:g} s of simulated time: {what}")
        if now != last:
            last, moved = now, time.monotonic()
        elif time.monotonic() - moved > STALL:
            raise AssertionError(f"the world's clock stalled at {now:.2f} s waiting for: {what}")


def wait_wall(
    obs: SwarmObserver, predicate: Callable[[SwarmObserver], bool], seconds: float, what: str
) -> None:
    """Block until ``predicate`` holds, at most ``seconds`` of wall time: for what happens
    in real time whatever the world's clock does (liveliness, a process's start)."""
    if not obs.wait_until(predicate, seconds):
        raise AssertionError(f"timed out after {seconds:g} s (wall) waiting for: {what}")


class RunningSwarm:
    def __init__(self, local: LocalSwarm, observer: SwarmObserver) -> None:
        self.local = local
        self.observer = observer

    @property
    def name(self) -> str:
        return self.local.net.swarm

    @property
    def sim_time(self) -> float:
        return sim_time(self.observer)

    def wait(self, predicate: Callable[[SwarmObserver], bool], seconds: float, what: str) -> None:
        """Wait on the world's simulated clock (see ``wait_sim``)."""
        wait_sim(self.observer, predicate, seconds, what)

    def wait_wall(self, predicate: Callable[[SwarmObserver], bool], seconds: float, what: str) -> None:
        wait_wall(self.observer, predicate, seconds, what)


@pytest.fixture
def start_swarm(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Callable[..., RunningSwarm]]:
    """Start a world and N agents; stop them at the end, printing logs on failure."""
    started: list[tuple[LocalSwarm, object, SwarmObserver]] = []
    routers: list[LocalRouter] = []

    def start(
        agents: int,
        name: str,
        world_args: list[str] | None = None,
        agent_args: list[str] | None = None,
        *,
        clock: str = "lockstep",
        topology: str = "mesh",
    ) -> RunningSwarm:
        """``clock``: the world's and the agents' (lockstep unless real time is under test).
        ``topology``: ``mesh`` (the peer mesh, the default below ``ROUTER_FROM`` agents)
        or ``router`` (every process a client of a router of its own, as ``operator up``
        runs them from ``ROUTER_FROM``; the test's own ``operator`` commands, with no
        network flags, find it by scouting)."""
        net = NetworkOptions(swarm=name)
        if topology == "router":
            router = LocalRouter(out_dir=tmp_path / name / "router").__enter__()
            routers.append(router)
            net = router.client_options(net)
        clock_args = ["--clock", clock]
        session = open_session(net)
        observer = SwarmObserver(session, Keys(name), record=True).__enter__()
        local = LocalSwarm(
            agents=agents,
            net=net,
            out_dir=tmp_path / name,
            world_args=[*clock_args, *(world_args or [])],
            agent_args=[*clock_args, *(agent_args or [])],
        ).__enter__()
        started.append((local, session, observer))
        running = RunningSwarm(local, observer)
        running.wait_wall(
            lambda o: o.world_alive and len(o.alive_agents) >= agents,
            90.0,
            f"world and {agents} agents alive",
        )
        return running

    yield start
    stopped = []
    for local, session, observer in started:
        stopped.append((local, local.stop()))
        observer.__exit__(None, None, None)
        session.close()  # type: ignore[attr-defined]
    for router in routers:  # after the swarms it routes for
        router.__exit__()
    for local, codes in stopped:
        if failed(request):
            print(local.tail_logs(60))
        for c in local.children:
            assert c.process.poll() is not None, f"{c.name} (pid {c.pid}) still running"
        assert all(code == 0 for code in codes.values()), codes
    for router in routers:
        if router.child is None:
            continue
        if failed(request):
            print(f"--- router\n{router.child.log_path.read_text(errors='replace')[-4000:]}")
        assert router.child.process.poll() is not None, f"the router (pid {router.child.pid}) still running"


def gone(pid: int) -> bool:
    """Whether no process has the id ``pid`` (it exited and was reaped)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def descendants(root: int) -> set[int]:
    """The processes below ``root`` (its children, theirs, ...), from /proc."""
    parent: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:  # gone meanwhile
                continue
            parent[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    found: set[int] = set()
    todo = [root]
    while todo:
        pid = todo.pop()
        kids = {p for p, pp in parent.items() if pp == pid} - found
        found |= kids
        todo.extend(kids)
    return found


def running_with(word: str) -> list[int]:
    """The processes with ``word`` among their arguments (a swarm's name, a temporary
    directory), from /proc: what a test started and must not leave behind."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                args = (entry / "cmdline").read_bytes().split(b"\0")
            except OSError:  # gone meanwhile
                continue
            if word.encode() in args:
                found.append(int(entry.name))
    return found


def print_logs(stderr: Path, root: Path) -> None:
    """A failed test's view of what it ran: the command's stderr, then the end of every log under ``root``."""
    print(stderr.read_text()[-4000:])
    for log in sorted(root.rglob("*.log")):
        print(f"--- {log}\n" + "\n".join(log.read_text(errors="replace").splitlines()[-30:]))
