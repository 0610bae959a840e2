"""The start-up bench's topologies: the world as the agents' router (lab/benchstartup.py)."""

from __future__ import annotations

import json
from pathlib import Path

from uavswarm.common.session import NetworkOptions, as_argv, build_config
from uavswarm.lab.benchdocclock import WORLD_ROUTER, startup_section
from uavswarm.lab.benchstartup import TOPOLOGIES, _world_router


def test_the_world_router_is_a_router_its_agents_are_clients_of(tmp_path: Path) -> None:
    base = NetworkOptions(swarm="s")
    world, clients, port = _world_router(base, tmp_path)
    endpoint = f"tcp/127.0.0.1:{port}"
    # The world: a router listening on the port, found by scouting on the loopback only.
    cfg = build_config(world)
    assert json.loads(cfg.get_json("mode")) == "router"
    assert json.loads(cfg.get_json("listen/endpoints")) == [endpoint]
    assert json.loads(cfg.get_json("scouting/multicast/interface")) == "lo"
    assert world.connect == () and not world.no_multicast
    assert as_argv(world) == ["--swarm", "s", "--config", str(tmp_path / "world-router.json5")]
    # The agents and the observer: its clients, scouting off.
    cfg = build_config(clients)
    assert json.loads(cfg.get_json("mode")) == "client"
    assert json.loads(cfg.get_json("connect/endpoints")) == [endpoint]
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    assert "world-router" in TOPOLOGIES


def test_the_page_describes_the_world_router_when_it_has_a_run_of_it() -> None:
    peer = {"agents": 64, "topology": "peer", "all_alive_s": 18.1, "all_hovering_s": 34.2}
    world = {"agents": 64, "topology": "world-router", "all_alive_s": 8.5, "all_hovering_s": 19.2}
    without = "\n".join(startup_section([peer]))
    assert WORLD_ROUTER.strip() not in without
    with_it = "\n".join(startup_section([peer, world]))
    assert WORLD_ROUTER.strip() in with_it
    assert "| 64 | world-router | 8.5 | 19.2 |" in with_it
