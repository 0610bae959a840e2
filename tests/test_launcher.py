"""The grace ``operator up`` gives its processes to stop (operator/launcher.py ``Grace``):
of the wall clock, or of the world's simulated time while that clock moves; and the
topology it starts them in (operator/up.py ``topology``); a swarm that cannot start
every process stops those it started."""

from __future__ import annotations

import argparse
import threading
import time
from pathlib import Path
from typing import ClassVar

import pytest

from uavswarm.common.session import NetworkOptions
from uavswarm.operator import launcher
from uavswarm.operator.args import ArgumentError
from uavswarm.operator.launcher import ROUTER_FROM, Grace, LocalSwarm
from uavswarm.operator.up import topology


class Clocks:
    """A wall clock and a world's clock the test moves by hand."""

    def __init__(self) -> None:
        self.wall = 100.0
        self.sim = 7.0


def test_a_wall_grace_ends_after_its_seconds() -> None:
    c = Clocks()
    grace = Grace(20.0, wall=lambda: c.wall)
    c.wall += 19.9
    assert not grace.over()
    c.wall += 0.1
    assert grace.over()


def test_a_grace_on_the_worlds_clock_lasts_while_it_moves() -> None:
    """A world at 1/16 of real time: 20 s of its time take 320 s of wall clock."""
    c = Clocks()
    grace = Grace(20.0, clock=lambda: c.sim, wall=lambda: c.wall)
    for _ in range(319):
        c.wall += 1.0
        c.sim += 0.0625
        assert not grace.over()
    c.wall += 1.0
    c.sim += 0.0625
    assert grace.over()  # 20 s of the world's time


def test_a_stopped_world_clock_ends_the_grace_after_its_seconds_of_wall() -> None:
    c = Clocks()
    grace = Grace(20.0, clock=lambda: c.sim, wall=lambda: c.wall)
    c.wall += 5.0
    c.sim += 1.0
    assert not grace.over()
    c.wall += 19.9  # the world's clock has stopped (the world is gone or stuck)
    assert not grace.over()
    c.wall += 0.1
    assert grace.over()
    assert "20 s of the world's time" in grace.describe()


def test_up_runs_a_swarm_of_32_or_more_through_a_router_of_its_own_unless_told_otherwise(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def args(agents: int, topology: str | None = None) -> argparse.Namespace:
        return argparse.Namespace(agents=agents, topology=topology)

    monkeypatch.setattr(launcher, "router_listening", lambda: False)
    default = NetworkOptions()
    assert topology(args(ROUTER_FROM - 1), default) == "mesh"
    assert topology(args(ROUTER_FROM), default) == "router"
    assert topology(args(64, "mesh"), default) == "mesh"
    assert topology(args(4, "router"), default) == "router"
    # The user's own network wins: no router of ours beside it.
    for given in (
        NetworkOptions(connect=("tcp/10.0.0.2:7447",)),
        NetworkOptions(mode="client"),
        NetworkOptions(listen=("tcp/0.0.0.0:7447",)),
        NetworkOptions(config="zenoh.json5"),
        NetworkOptions(no_multicast=True),
        NetworkOptions(user="agent", password_file="pw"),
    ):
        assert topology(args(64), given) == "mesh"
        with pytest.raises(ArgumentError, match="--topology router starts its own router"):
            topology(args(64, "router"), given)
    # A router on this machine's 127.0.0.1:7447: every process its client, none of up's own
    # started; asked for, up's own still is; the bench's runs never look.
    monkeypatch.setattr(launcher, "router_listening", lambda: True)
    assert topology(args(64), default) == "mesh"
    assert topology(args(64, "router"), default) == "router"
    assert launcher.default_topology(64, default, local=False) == "router"


class FakeProcess:
    """A child process that runs until it is signalled."""

    started: ClassVar[list[FakeProcess]] = []

    def __init__(self, argv: list[str], **_kwargs: object) -> None:
        self.argv = argv
        self.pid = 1000 + len(FakeProcess.started)
        self.returncode: int | None = None
        FakeProcess.started.append(self)

    def poll(self) -> int | None:
        return self.returncode

    def send_signal(self, signum: int) -> None:
        self.returncode = -signum

    def kill(self) -> None:
        self.returncode = -9

    def wait(self, timeout: float | None = None) -> int:
        assert self.returncode is not None, "waited on a process never signalled"
        return self.returncode


def test_a_swarm_that_cannot_start_one_process_stops_those_it_started(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    FakeProcess.started = []
    monkeypatch.setattr(launcher.subprocess, "Popen", FakeProcess)
    (tmp_path / "agent-2.log").mkdir()  # agent 2's log cannot be opened
    swarm = LocalSwarm(agents=3, net=NetworkOptions(swarm="t"), out_dir=tmp_path)
    with pytest.raises(IsADirectoryError), swarm:
        pytest.fail("entered a swarm that did not start")
    assert len(FakeProcess.started) == 2  # the world and agent 1
    assert all(p.returncode is not None for p in FakeProcess.started)
    assert all(c.log_file.closed for c in swarm.children)


def test_the_wait_for_a_router_to_listen_ends_when_stopped(tmp_path: Path) -> None:
    """A signal while the router starts ends the wait at once, not at LISTEN_TIMEOUT."""
    stop = threading.Event()
    stop.set()
    began = time.monotonic()
    running = FakeProcess(["uav-router"])
    assert not launcher.listening(launcher.free_port(), running, timeout=30.0, stop=stop)  # type: ignore[arg-type]
    assert time.monotonic() - began < 5.0
