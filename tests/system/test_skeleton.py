"""The bench's floor (lab/skeleton.py, lab/benchfloor.py): a relay and agent processes
over real zenoh sessions, measured as ``operator bench`` measures them."""

from __future__ import annotations

from pathlib import Path

import pytest

from uavswarm.common.session import NetworkOptions
from uavswarm.lab.benchfloor import idle_run, skeleton_run
from uavswarm.operator.rundir import ROUTER_CONFIG

from .conftest import running_with

pytestmark = pytest.mark.system


@pytest.mark.parametrize("topology", ["mesh", "router"])
def test_skeleton_answers_every_relay_message(swarm_name: str, tmp_path: Path, topology: str) -> None:
    """In the peer mesh, and as clients of a router of its own (as the runtime's from 32
    agents), the router stopped after it."""
    router_dir = tmp_path / "router" if topology == "router" else None
    r = skeleton_run(2, NetworkOptions(swarm=swarm_name), 1.0, router_dir=router_dir)
    assert "error" not in r, r
    assert r["topology"] == topology
    relay = r["relay"]
    assert r["agents_measured"] == 2 and relay["ticks"] >= 1
    # Replies still in flight when the relay stops are not counted; a loaded machine
    # slows the relay, not the agents' answers.
    assert relay["replies_min"] >= 0.5 * relay["ticks"], relay
    assert r["agent_cpu_percent"]["mean"] > 0.0
    if router_dir is None:
        assert "router_cpu_percent" not in r
    else:
        # Every message went through the router, which worked for it; it is gone after.
        assert r["router_cpu_percent"] > 0.0, r
        assert running_with(str(router_dir / ROUTER_CONFIG)) == []


def test_idle_zenoh_process_is_measured(swarm_name: str) -> None:
    r = idle_run(NetworkOptions(swarm=swarm_name), 1.0)
    assert r["role"] == "idle" and 0.0 <= r["cpu_percent"] < 50.0, r
