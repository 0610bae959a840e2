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
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from uavswarm.core.constants import RHO_C
from uavswarm.core.formation import Formation, Shape, expected_spacing

from .conftest import BIN, wait_for
from .servicehosts import Hosts, one_box, service_env

pytestmark = pytest.mark.system

AGENTS = 4
CLIENT_LINE = "a client of the router on tcp/127.0.0.1:7447, found listening"


@pytest.fixture
def box(tmp_path: Path) -> Iterator[Hosts]:
    with one_box(tmp_path / "logs") as hosts:
        yield hosts


ENV = service_env({})
"""This environment without ``ZENOH_CONFIG``: no network option at all."""


def start(box: Hosts, name: str, *command: str) -> None:
    box.start_in("box", name, [str(BIN / command[0]), *command[1:]], env=ENV)


def run(box: Hosts, *command: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    return box.run_in("box", [str(BIN / command[0]), *command[1:]], timeout, env=ENV)


def log(box: Hosts, name: str) -> str:
    return (box.logs / f"{name}.log").read_text(errors="replace")


def test_processes_given_no_network_flag_are_clients_of_the_router_here(box: Hosts, tmp_path: Path) -> None:
    start(box, "router", "uav-router")
    box.wait_log("router", " up", 20.0)
    start(box, "world", "uav-world", "--agents", str(AGENTS), "--clock", "lockstep")
    for i in range(1, AGENTS + 1):
        start(box, f"agent-{i}", "uav-agent", "--id", str(i), "--clock", "lockstep")
    for name in ["world", *(f"agent-{i}" for i in range(1, AGENTS + 1))]:
        box.wait_log(name, CLIENT_LINE, 20.0)

    # A peer outside the swarm as docs/protocol.md has it (peer mode, listening on
    # 127.0.0.1, scouting on lo) finds the router by scouting and sees every agent.
    def seen_by_a_peer() -> bool:
        r = run(box, "operator", "status", "--json", "--mode", "peer", "--wait", "1")
        return r.returncode == 0 and len(json.loads(r.stdout)["agents"]) == AGENTS

    wait_for(seen_by_a_peer, 60.0, f"a peer outside the swarm sees {AGENTS} agents", poll=0.5)

    # The operator with no flag is the router's client too, and flies the paper's scenario.
    out = tmp_path / "run"
    r = run(
        box,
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
