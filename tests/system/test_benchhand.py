"""``python -m uavswarm.lab.benchhand``: the swarm started by hand as the README has it (no
network flag anywhere), measured and stopped; it refuses beside a router that already
listens where its own would.

In a network namespace of the test's own (tests/system/servicehosts.py ``one_box``), so
that its 127.0.0.1:7447 is no other test's."""

from __future__ import annotations

import json
import os
import signal
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from ..terminal import from_a_terminal
from .conftest import BIN, descendants, gone, wait_for
from .servicehosts import Hosts, one_box, service_env

pytestmark = [pytest.mark.system, pytest.mark.realtime]

ENV = service_env({})
"""This environment without ``ZENOH_CONFIG``: no network option at all."""
BENCH = [sys.executable, "-m", "uavswarm.lab.benchhand"]


@pytest.fixture
def box(tmp_path: Path) -> Iterator[Hosts]:
    with one_box(tmp_path / "logs") as hosts:
        yield hosts


def test_the_swarm_started_by_hand_forms_the_circle_and_every_process_exits_0(
    box: Hosts, tmp_path: Path
) -> None:
    hand, out = tmp_path / "hand", tmp_path / "result.json"
    command = [*BENCH, "--agents", "3", "--measure", "6", "--logs", str(hand), "--json", str(out)]
    proc = box.start_in("box", "benchhand", command, env=ENV)
    try:
        wait_for(lambda: proc.poll() is not None, 180.0, "benchhand's end")
        assert proc.returncode == 0, box.tail()
        r = json.loads(out.read_text())
        # The world and the three agents, each given no network option, found the router.
        assert r["clients_of_the_router"] == 4, r
        assert (r["set_formation_exit"], r["status_exit"], r["status_alive"]) == (0, 0, 3), r
        # The status read the world's pace and every agent's ticks, and judged real time by them.
        assert isinstance(r["status_held"], bool), r
        assert r["circle_after_s"] is not None, r
        assert r["agent_ticks"]["agents_reporting"] == 3, r
        assert r["states_heard_outside_hz"]["min"] > 0.0, r  # every agent heard outside
        assert set(r["exit_codes"]) == {"router", "world", "agent-1", "agent-2", "agent-3"}, r
        assert all(code == 0 for code in r["exit_codes"].values()), r
    except BaseException:
        for log in sorted(hand.glob("*.log")):
            print(f"--- {log}\n{log.read_text(errors='replace')[-2000:]}")
        raise


def test_beside_a_router_already_listening_it_refuses_and_starts_nothing(box: Hosts, tmp_path: Path) -> None:
    box.start_in("box", "router", [str(BIN / "uav-router")], env=ENV)
    box.wait_log("router", " up", 20.0)
    hand = tmp_path / "hand"
    r = box.run_in("box", [*BENCH, "--agents", "2", "--logs", str(hand)], 60.0, env=ENV)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert "something listens on 127.0.0.1:7447 already" in r.stderr, r.stderr
    assert not hand.exists()


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_stops_it_and_every_process_it_started(box: Hosts, tmp_path: Path, signum: int) -> None:
    hand = tmp_path / "hand"
    command = from_a_terminal([*BENCH, "--agents", "3", "--logs", str(hand)])
    proc = box.start_in("box", "benchhand", command, env=ENV)
    log = box.logs / "benchhand.log"
    started: set[int] = set()
    try:
        wait_for(lambda: "all hover after" in log.read_text(errors="replace"), 120.0, "the swarm hovering")
        started = descendants(proc.pid)
        assert len(started) >= 5, started  # the router, the world and three agents
        proc.send_signal(signum)
        wait_for(lambda: proc.poll() is not None, 60.0, "benchhand's exit")
        name = signal.Signals(signum).name
        assert proc.returncode == 128 + signum, log.read_text()
        del box.procs["benchhand"]  # its exit status checked here, not the box's to stop
        assert f"benchhand: stopped by {name}: its processes are stopped" in log.read_text(), log.read_text()
        left = [pid for pid in started if not gone(pid)]
        assert left == [], f"still running after benchhand exited: {left}"
    except BaseException:
        for path in sorted(hand.glob("*.log")):
            print(f"--- {path}\n{path.read_text(errors='replace')[-2000:]}")
        raise
    finally:
        for pid in started:  # what the failed test would otherwise leave behind
            if not gone(pid):
                os.kill(pid, signal.SIGKILL)
