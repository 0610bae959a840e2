"""A swarm started by hand with no network flag beside a ``uav-router`` started with none:
every process its client (common/session.py ``resolved``), and a peer outside the swarm
confined to the machine sees the swarm through it.

In a network namespace of the test's own (tests/system/netns.py), so that its
127.0.0.1:7447 is no other test's: a router on the machine's own loopback would make
every other test's processes its clients.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from uavswarm.core.constants import RHO_C
from uavswarm.core.formation import Formation, Shape, expected_spacing

from .conftest import BIN, wait_for
from .netns import Lan, unavailable

pytestmark = pytest.mark.system

AGENTS = 4
CLIENT_LINE = "a client of the router on tcp/127.0.0.1:7447, found listening"


class Box:
    """One network namespace, and the processes the test started in it."""

    def __init__(self, lan: Lan, logs: Path) -> None:
        self.lan, self.logs = lan, logs
        self.procs: dict[str, subprocess.Popen[bytes]] = {}

    def start(self, name: str, *command: str) -> None:
        log = (self.logs / f"{name}.log").open("wb")
        self.procs[name] = subprocess.Popen(
            self.lan.argv("box", [str(BIN / command[0]), *command[1:]]),
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        log.close()

    def run(self, *command: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            self.lan.argv("box", [str(BIN / command[0]), *command[1:]]),
            capture_output=True,
            text=True,
            timeout=timeout,
            stdin=subprocess.DEVNULL,
        )

    def log(self, name: str) -> str:
        return (self.logs / f"{name}.log").read_text(errors="replace")

    def tail(self) -> str:
        return "\n".join(f"--- {n}\n{self.log(n)[-1500:]}" for n in self.procs)

    def stop(self) -> dict[str, int]:
        """The agents, then the world, then the router told to stop (SIGINT), each waited
        for; one that does not end in 20 s killed."""
        codes = {}
        last = ("world", "router")
        for name in [*(n for n in self.procs if n not in last), *(n for n in last if n in self.procs)]:
            p = self.procs[name]
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
            try:
                codes[name] = p.wait(20.0)
            except subprocess.TimeoutExpired:
                p.kill()
                codes[name] = p.wait()
        return codes


@pytest.fixture
def box(tmp_path: Path) -> Iterator[Box]:
    why = unavailable()
    if why:
        pytest.skip(why)
    lan = Lan(["box"])
    with lan:
        b = Box(lan, tmp_path)
        ok = False
        try:
            yield b
            ok = True
        finally:
            codes = b.stop()
            if not ok:
                print(b.tail())
        assert all(code == 0 for code in codes.values()), (codes, b.tail())
    assert lan.residue() == [], f"left behind: {lan.residue()}"


def test_processes_given_no_network_flag_are_clients_of_the_router_here(box: Box, tmp_path: Path) -> None:
    box.start("router", "uav-router")
    wait_for(lambda: " up" in box.log("router"), 20.0, "the router up")
    box.start("world", "uav-world", "--agents", str(AGENTS), "--clock", "lockstep")
    for i in range(1, AGENTS + 1):
        box.start(f"agent-{i}", "uav-agent", "--id", str(i), "--clock", "lockstep")
    for name in ["world", *(f"agent-{i}" for i in range(1, AGENTS + 1))]:
        wait_for(lambda name=name: CLIENT_LINE in box.log(name), 20.0, f"{name} a client of the router")

    # A peer outside the swarm as docs/protocol.md has it (peer mode, listening on
    # 127.0.0.1, scouting on lo) finds the router by scouting and sees every agent.
    def seen_by_a_peer() -> bool:
        r = box.run("operator", "status", "--json", "--mode", "peer", "--wait", "1")
        return r.returncode == 0 and len(json.loads(r.stdout)["agents"]) == AGENTS

    wait_for(seen_by_a_peer, 60.0, f"a peer outside the swarm sees {AGENTS} agents", poll=0.5)

    # The operator with no flag is the router's client too, and flies the paper's scenario.
    out = tmp_path / "run"
    r = box.run(
        *("operator", "scenario", "paper-2", "--agents", str(AGENTS), "--start", "5", "--hold", "12"),
        *("--json", "--out", str(out)),
        timeout=240,
    )
    assert r.returncode == 0, f"{r.stderr[-3000:]}\n{box.tail()}"
    alphas = {"circle": 0.0, "line": math.pi / 4, "sector": 3 * math.pi / 2}
    report = json.loads(r.stdout)
    assert [p["shape"] for p in report["phases"]] == ["circle", "line", "sector"]
    for phase in report["phases"]:
        shape = Shape(phase["shape"])
        lam = expected_spacing(Formation(shape=shape, radius=0.8, alpha=alphas[phase["shape"]]), AGENTS)
        assert phase["settle_time"] is not None and phase["settle_time"] <= 15.0, phase
        assert all(abs(d - lam) <= 0.05 * lam for d in phase["adjacent_distances"]), phase
        assert phase["min_distance"] > RHO_C, phase
