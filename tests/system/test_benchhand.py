"""``python -m uavswarm.lab.benchhand``: the swarm started by hand as the README has it (no
network flag anywhere), measured and stopped; it refuses beside a router that already
listens where its own would.

In a network namespace of the test's own (tests/system/servicehosts.py ``one_box``), so
that its 127.0.0.1:7447 is no other test's."""

from __future__ import annotations

import json
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from .conftest import BIN, wait_for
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
