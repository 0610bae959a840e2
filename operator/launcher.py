"""``operator up``: one world and N agent processes on this machine.

The local equivalent of the compose deployment: every process is a separate OS
process that talks to the others only over zenoh.  Children run in their own
session, so that a Ctrl-C reaches the operator only, which then lands the
agents first and stops the world last.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from uavswarm.common.runtime import interrupts_deferred
from uavswarm.common.session import NetworkOptions, as_argv, network_given, router_listening
from uavswarm.operator.rundir import ROUTER_CONFIG, log_name

LOG = logging.getLogger("operator")

ROUTER_FROM = 32
"""From this N, ``operator up`` runs every process as a client of a router it starts
(``LocalRouter``) unless the zenoh network is given. Measured on a slow 2-core machine
(docs/scaling.md): at N = 64 all alive after 8.8 s instead of 21-24 s in the peer
mesh, all hovering after 19-20 s instead of 38-48 s; at N = 32 real time and the
paced lockstep clock no worse. Smaller swarms keep the mesh, which needs nothing
else running."""


def default_topology(agents: int, net: NetworkOptions, *, local: bool = True) -> str:
    """``router`` from ROUTER_FROM agents when ``net`` gives no zenoh network option (the
    user's own network wins) and no router listens on this machine's 127.0.0.1:7447
    (with one, every process given no option is its client: common/session.py
    ``resolved``), else ``mesh``: the processes open their sessions on ``net`` as given.
    ``local``: whether to look for that router (not: the bench's runs, made the same on
    every machine)."""
    if agents >= ROUTER_FROM and not network_given(net) and not (local and router_listening()):
        return "router"
    return "mesh"


class Grace:
    """A grace of ``seconds``: of the wall clock, or with ``clock`` (the world's simulated
    time) of that clock while it moves: agents land in the world's time, which on a
    loaded machine, or paced to its slowest agent, runs slower than the wall.  A clock
    that has not moved for ``seconds`` of wall time ends the grace too (the world is
    gone or stuck).  ``wall`` is the monotonic clock (a parameter for tests)."""

    def __init__(
        self,
        seconds: float,
        clock: Callable[[], float] | None = None,
        wall: Callable[[], float] = time.monotonic,
    ) -> None:
        self.seconds, self._clock, self._wall = seconds, clock, wall
        self._start = wall()
        self._sim_start = self._sim_last = clock() if clock is not None else 0.0
        self._moved = self._start

    def over(self) -> bool:
        now = self._wall()
        if self._clock is None:
            return now - self._start >= self.seconds
        sim = self._clock()
        if sim != self._sim_last:
            self._sim_last, self._moved = sim, now
        return sim - self._sim_start >= self.seconds or now - self._moved >= self.seconds

    def describe(self) -> str:
        """What ran out, for the log."""
        if self._clock is None:
            return f"{self.seconds:.0f} s"
        return f"{self.seconds:.0f} s of the world's time ({self._wall() - self._start:.0f} s of wall clock)"


def scheduling_args(scheduling: str | None) -> list[str]:
    """The agents' ``--scheduling`` argument; none for None (their default)."""
    return [] if scheduling is None else ["--scheduling", scheduling]


def tuning_args(
    radio_delivery: str = "period", rt_priority: int | None = None, scheduling: str | None = None
) -> tuple[list[str], list[str]]:
    """The world's and the agents' arguments of a radio delivery, a real-time priority and
    the agents' scheduling (None: their default): agents at ``rt_priority``, the world one
    below it, so that an agent's control tick preempts the world's physics (both preempt
    every time-shared thread)."""
    world = ["--radio-delivery", radio_delivery]
    agent = scheduling_args(scheduling)
    if rt_priority is not None:
        if not 2 <= rt_priority <= 99:
            raise ValueError(f"--rt-priority must be in [2, 99], got {rt_priority}")
        world += ["--rt-priority", str(rt_priority - 1)]
        agent += ["--rt-priority", str(rt_priority)]
    return world, agent


@dataclass
class Child:
    name: str
    process: subprocess.Popen[bytes]
    log_path: Path
    log_file: IO[bytes]

    @property
    def pid(self) -> int:
        return self.process.pid


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _accepts(port: int) -> bool:
    """Whether something accepts connections on 127.0.0.1:``port``."""
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.5):
            return True
    except OSError:
        return False


LISTEN_TIMEOUT = 30.0
"""Longest wait for a router to listen [s]."""


def write_router_config(path: Path, endpoint: str) -> Path:
    """A zenoh router's configuration, written to ``path``: listening on ``endpoint``,
    scouting on the loopback interface (so that a peer confined to this machine finds it)."""
    config = {
        "mode": "router",
        "listen": {"endpoints": [endpoint]},
        "scouting": {"multicast": {"enabled": True, "interface": "lo"}},
    }
    path.write_text(json.dumps(config, indent=2) + "\n")
    return path


def listening(
    port: int,
    proc: subprocess.Popen[bytes],
    timeout: float = LISTEN_TIMEOUT,
    stop: threading.Event | None = None,
) -> bool:
    """Wait until ``proc`` accepts connections on 127.0.0.1:``port``; False if it exits first,
    ``timeout`` [s] passes or ``stop`` is set (a signal to the operator)."""
    deadline = time.monotonic() + timeout
    while not _accepts(port):
        if proc.poll() is not None or time.monotonic() > deadline:
            return False
        if stop is not None and stop.wait(0.05):
            return False
        if stop is None:
            time.sleep(0.05)
    return True


@dataclass
class LocalRouter:
    """A zenoh router on 127.0.0.1 (``uav-router``) whose clients a swarm's processes are,
    instead of a full peer mesh. Use as a context manager, entered before the swarm and
    left after it.

    Each process then opens one session, to the router, instead of one to each of the
    others (N (N + 1) / 2 in a mesh), each opened after multicast scouting: 65
    processes start in half the time and each takes less CPU and memory
    (docs/scaling.md). The router scouts on the loopback interface, so that a tool
    outside the swarm that opens a peer session confined to this machine finds it and
    sees the swarm through it, as it sees a mesh."""

    out_dir: Path
    port: int = 0
    """0: a free port."""
    child: Child | None = None
    stop: threading.Event | None = None
    """Set (by a signal): the wait for the router to listen ends at once."""

    @property
    def endpoint(self) -> str:
        return f"tcp/127.0.0.1:{self.port}"

    def client_options(self, net: NetworkOptions) -> NetworkOptions:
        """``net`` as a client of this router, scouting off."""
        return dataclasses.replace(net, mode="client", connect=(self.endpoint,), no_multicast=True)

    def __enter__(self) -> LocalRouter:
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.port = self.port or free_port()
        config = write_router_config(self.out_dir / ROUTER_CONFIG, self.endpoint)
        log_path = self.out_dir / log_name("router")
        log_file = log_path.open("wb")
        proc = subprocess.Popen(
            [sys.executable, "-m", "uavswarm.common.router", "-c", str(config), "--log-level", "WARNING"],
            stdin=subprocess.DEVNULL,
            stdout=log_file,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        self.child = Child(name="router", process=proc, log_path=log_path, log_file=log_file)
        if not listening(self.port, proc, stop=self.stop):
            self.__exit__()
            tail = log_path.read_text(errors="replace")[-2000:]
            raise RuntimeError(
                f"the router did not listen on {self.endpoint} within {LISTEN_TIMEOUT:g} s "
                f"(exit status {proc.poll()}); its log, {log_path}:\n{tail}"
            )
        return self

    def __exit__(self, *exc: object) -> None:
        c = self.child
        if c is None:
            return
        if c.process.poll() is None:
            c.process.send_signal(signal.SIGTERM)
            try:
                c.process.wait(10.0)
            except subprocess.TimeoutExpired:
                c.process.kill()
                c.process.wait()
        c.log_file.close()


@dataclass
class LocalSwarm:
    """Start, watch and stop a world and its agents. Use as a context manager."""

    agents: int
    net: NetworkOptions
    out_dir: Path
    world_args: list[str] = field(default_factory=list)
    agent_args: list[str] = field(default_factory=list)
    agent_own_args: dict[int, list[str]] = field(default_factory=dict)
    """Arguments of one agent only, after ``agent_args`` (its ``--vehicle``)."""
    world_net: NetworkOptions | None = None
    """The world's network options, if not ``net`` (the world as the agents' router)."""
    children: list[Child] = field(default_factory=list)

    def __enter__(self) -> LocalSwarm:
        self.start()
        return self

    def start(self) -> None:
        """Start the world, then the agents. When one cannot be started (its log not
        writable, no file descriptor left), those already started are stopped before
        the error propagates: a ``with`` whose entry raises never calls ``__exit__``."""
        try:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            self.start_world()
            for i in range(1, self.agents + 1):
                self.start_agent(i)
        except BaseException:
            self.stop()
            raise

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start_world(self) -> Child:
        """Start a world (again, after one died: its vehicles start landed)."""
        args = [
            "-m",
            "uavswarm.world.cli",
            "--agents",
            str(self.agents),
            *as_argv(self.world_net or self.net),
            *self.world_args,
        ]
        return self._spawn("world", args)

    def start_agent(self, agent_id: int) -> Child:
        """Start agent ``agent_id`` (again, after it died)."""
        args = [
            "-m",
            "uavswarm.agent.start",
            "--id",
            str(agent_id),
            *as_argv(self.net),
            *self.agent_args,
            *self.agent_own_args.get(agent_id, []),
        ]
        return self._spawn(f"agent-{agent_id}", args)

    def child(self, name: str) -> Child:
        """The newest process started under ``name``."""
        return [c for c in self.children if c.name == name][-1]

    def _spawn(self, name: str, args: list[str]) -> Child:
        generation = sum(1 for c in self.children if c.name == name)
        log_path = self.out_dir / log_name(name, generation)
        log_file = log_path.open("wb")
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        # A signal that interrupts the command (``interrupt_on_signals``) waits until the
        # child is in ``children``, where the cleanup finds it.
        with interrupts_deferred():
            try:
                proc = subprocess.Popen(
                    [sys.executable, *args],
                    stdin=subprocess.DEVNULL,
                    stdout=log_file,
                    stderr=subprocess.STDOUT,
                    start_new_session=True,
                    env=env,
                )
            except BaseException:
                log_file.close()  # no child owns it, and the cleanup closes only the children's
                raise
            child = Child(name=name, process=proc, log_path=log_path, log_file=log_file)
            self.children.append(child)
        LOG.debug("started %s (pid %d)", name, proc.pid)
        return child

    @property
    def agent_children(self) -> list[Child]:
        """The newest process of each agent."""
        names = sorted(
            {c.name for c in self.children if c.name.startswith("agent-")}, key=lambda n: int(n[6:])
        )
        return [self.child(n) for n in names]

    def crashed(self) -> list[Child]:
        """Newest processes that exited on their own while they should be running."""
        names = {c.name for c in self.children}
        return [self.child(n) for n in sorted(names) if self.child(n).process.poll() is not None]

    def stop(self, timeout: float = 20.0, clock: Callable[[], float] | None = None) -> dict[str, int]:
        """SIGTERM the agents (they land and exit), then the world; SIGKILL stragglers.

        The agents' grace is ``timeout`` seconds of the wall clock, or with ``clock``
        (the world's simulated time) of that clock while it moves (``Grace``).
        Returns the exit status of each process that was still running.
        """
        codes: dict[str, int] = {}
        running = [c for c in self.children if c.process.poll() is None]
        try:
            self._terminate([c for c in running if c.name != "world"], Grace(timeout, clock), codes)
            self._terminate([c for c in running if c.name == "world"], Grace(10.0), codes)
        finally:
            # The stop itself interrupted (a signal to operator bench while the agents
            # land): what still runs is killed, not left behind.
            for c in self.children:
                if c.process.poll() is None:
                    c.process.kill()
                    c.process.wait()
            for c in self.children:
                c.log_file.close()
        return codes

    @staticmethod
    def _terminate(children: list[Child], grace: Grace, codes: dict[str, int]) -> None:
        for c in children:
            c.process.send_signal(signal.SIGTERM)
        for c in children:
            while c.process.poll() is None and not grace.over():
                with contextlib.suppress(subprocess.TimeoutExpired):
                    c.process.wait(0.1)
            if c.process.poll() is None:
                LOG.warning(
                    "%s (pid %d) did not stop in %s: its threads' tracebacks are in %s; killing it",
                    c.name,
                    c.pid,
                    grace.describe(),
                    c.log_path,
                )
                c.process.send_signal(signal.SIGQUIT)  # faulthandler: every thread's traceback
                with contextlib.suppress(subprocess.TimeoutExpired):
                    c.process.wait(0.5)
                c.process.kill()
                c.process.wait()
            codes[c.name] = c.process.returncode

    def tail_logs(self, lines: int = 30) -> str:
        out = []
        for c in self.children:
            if not c.log_file.closed:
                c.log_file.flush()
            text = c.log_path.read_text(errors="replace").splitlines()[-lines:]
            out.append(
                f"--- {c.name} (pid {c.pid}, exit {c.process.poll()}) {c.log_path}\n" + "\n".join(text)
            )
        return "\n".join(out)
