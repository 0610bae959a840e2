"""A flood of malformed and hostile messages on every key kills nothing and
moves no robot out of its formation; a replayed old command changes nothing."""

from __future__ import annotations

import json
import math
import random
import time
from collections.abc import Callable

import msgpack
import pytest

from uavswarm.common import messages as msg
from uavswarm.common.clock import PeriodicClock
from uavswarm.common.keys import Keys
from uavswarm.common.session import NetworkOptions, open_session
from uavswarm.core.constants import RHO_C
from uavswarm.core.formation import Formation, Shape
from uavswarm.core.metrics import min_pairwise_distance, spacing
from uavswarm.core.types import AgentMode, FormationCommand

from .conftest import RunningSwarm, operator_cli

pytestmark = [pytest.mark.system, pytest.mark.realtime]

CIRCLE = Formation(Shape.CIRCLE, 0.8)


def hostile_payloads(rng: random.Random) -> list[bytes]:
    """Things that are not valid messages: each must be dropped and counted."""
    nan, inf = math.nan, math.inf
    state = {
        "id": 2,
        "t": 1.0,
        "pos": [0.0, 0.0, 0.8],
        "vel": [0.0, 0.0, 0.0],
        "phase": 0.1,
        "mode": "in_formation",
        "epoch": 1,
        "ref": [0.0, 0.0, 0.8],
        "formation": None,
        "neighbours": [],
    }
    cmd = {
        "epoch": 2**40,
        "shape": "circle",
        "radius": 0.8,
        "alpha": 0.0,
        "target": [0.0, 0.0],
        "altitude": 0.8,
    }
    out = [
        b"",
        b"\xc1",  # never valid msgpack
        bytes(rng.getrandbits(8) for _ in range(64)),
        b"x" * (70 * 1024),  # over the size limit
        msgpack.packb([1, 2, 3]),
        msgpack.packb("circle"),
        msgpack.packb({"id": "one"}),
        msgpack.packb({**state, "pos": [1e9, 0.0, 0.8]}),
        msgpack.packb({**state, "pos": [nan, 0.0, 0.8]}),
        msgpack.packb({**state, "phase": inf}),
        msgpack.packb({**state, "mode": "berserk"}),
        msgpack.packb({**state, "id": 3}),  # the sender disagrees with the key (agent 2's)
        msgpack.packb({**cmd, "radius": -1.0}),
        msgpack.packb({**cmd, "radius": nan}),
        msgpack.packb({**cmd, "shape": "hexagon"}),
        msgpack.packb({**cmd, "altitude": 1e9}),
        msgpack.packb({**cmd, "target": [1e12, 0.0]}),
        msgpack.packb({"action": "explode", "id": 1}),
        msgpack.packb({"action": "fail", "id": -4}),
        msgpack.packb({"id": 2, "u": [nan, 0.0, 0.0, 0.6]}),
        msgpack.packb({"id": 2, "u": [0.0, 0.0, 0.0]}),
        msgpack.packb({"t": 1.0, "vehicles": [{"id": 1, "pos": [inf, 0, 0]}], "links": []}),
    ]
    # Radio deliveries (as the world puts them): malformed, or carrying bad states.
    good = msgpack.packb(state)
    out += [
        msgpack.packb({"states": []}),
        msgpack.packb({"states": [[2, good]] * 200}),  # more states than one delivery holds
        msgpack.packb({"states": [[0, good]]}),
        msgpack.packb({"states": [["2", good]]}),
        msgpack.packb({"states": [[2, "not bytes"]]}),
        msgpack.packb({"states": [[3, good]]}),  # the state's id disagrees with its sender
        msgpack.packb({"states": [[2, b"\xc1"], [2, msgpack.packb({**state, "phase": inf})]]}),
    ]
    return out


def test_flood_of_hostile_messages(start_swarm: Callable[..., RunningSwarm], swarm_name: str) -> None:
    swarm = start_swarm(4, swarm_name, clock="realtime")
    obs = swarm.observer
    r = operator_cli("set-formation", "circle", "--swarm", swarm_name)
    assert r.returncode == 0, r.stderr

    def even(tol: float) -> Callable[[object], bool]:
        def check(o: object) -> bool:
            states = obs.live_states()
            if len(states) != 4 or any(s.mode is not AgentMode.IN_FORMATION for s in states.values()):
                return False
            return spacing(CIRCLE, [(s.pos[0], s.pos[1]) for s in states.values()]).max_error <= tol

        return check

    swarm.wait(even(0.02), 40.0, "four evenly spaced before the flood")
    applied = max(s.epoch for s in obs.live_states().values())

    keys = Keys(swarm_name)
    targets = [keys.formation_command, keys.fault_command, keys.truth]
    for i in (1, 2, 3, 4, 99):
        targets += [keys.agent_state(i), keys.vehicle_control(i), keys.vehicle_measured(i)]
        targets += [keys.radio_delivery(i)]
        targets += [keys.diagnostics("agent", i)]
    rng = random.Random(7)
    payloads = hostile_payloads(rng)
    sent = 0
    closest = math.inf
    with open_session(NetworkOptions(swarm=swarm_name)) as session:
        pubs = [session.declare_publisher(k) for k in targets]
        pace = PeriodicClock(0.01)  # the flood's pace: 100 rounds a second
        t_end = time.monotonic() + 4.0
        while pace.wait() < t_end:
            for pub in pubs:
                pub.put(rng.choice(payloads))
                sent += 1
            truth = obs.truth
            if truth is not None:
                air = [v.pos for v in truth.truth.vehicles if v.pos[2] > 0.05]
                if len(air) >= 2:
                    closest = min(closest, min_pairwise_distance(air))
        # A replayed old command (a lower epoch than the one applied) changes nothing.
        old = FormationCommand(epoch=max(1, applied - 1), formation=Formation(Shape.LINE, 0.8, 0.5))
        session.put(keys.formation_command, msg.encode_formation_command(old))
        for p in pubs:
            p.undeclare()
    assert sent >= 2000, sent
    assert not swarm.local.crashed(), swarm.local.tail_logs(40)
    assert closest > RHO_C, closest
    swarm.wait(even(0.05), 10.0, "still within 5 % of lambda after the flood")

    # For a second after the replay, no agent heard applies it, and every agent is heard
    # (the observer's own queue may still hold the flood's payloads on the state keys,
    # which it refuses: an agent can go unheard for a moment without having changed).
    def replay_applied(o: object) -> bool:
        return any(
            s.epoch != applied or s.command is None or s.command.formation.shape is not Shape.CIRCLE
            for s in obs.live_states().values()
        )

    assert not obs.wait_until(replay_applied, 1.0), obs.live_states()
    assert set(obs.live_states(max_age=1.0)) == {1, 2, 3, 4}, obs.live_states(max_age=1.0)

    # operator status shows what every process dropped.
    r = operator_cli("status", "--json", "--swarm", swarm_name)
    assert r.returncode == 0, r.stderr
    table = json.loads(r.stdout)
    dropped = table["dropped"]
    assert dropped["world"]["total"] > 100, dropped
    for i in (1, 2, 3, 4):
        assert dropped[f"agent {i}"]["total"] > 100, dropped
    r = operator_cli("status", "--swarm", swarm_name)
    assert "messages dropped" in r.stdout
