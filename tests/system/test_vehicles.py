"""Vehicle profiles with real processes on the lockstep clock: a mixed fleet flies the
paper's scenario 2 holding its altitude, and agents that believe a heavier vehicle than
the world flies stop climbing, land, and say so in their diagnostics."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest

from uavswarm.core.types import AgentMode, VehicleStatus
from uavswarm.operator.observer import SwarmObserver

from .conftest import RunningSwarm, logs_on_failure, up_scenario

pytestmark = pytest.mark.system


def test_a_mixed_fleet_flies_scenario_2_within_5_cm_of_its_altitude(swarm_name: str, tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = up_scenario(
        # The paper's formations, each held 12 s: every one settles in under 8 s.
        "paper-2",
        4,
        swarm_name,
        out,
        *("--clock", "lockstep", "--start", "5", "--hold", "12"),
        *("--vehicle", "crazyflie", "--vehicle", "2=mambo"),
    )
    with logs_on_failure(proc, out):
        assert proc.returncode == 0, proc.stderr[-3000:]
        report = json.loads(proc.stdout)
        assert report["passed"] is True
        for phase in report["phases"]:
            assert phase["agents"] == 4
            assert phase["altitude_error"] is not None and phase["altitude_error"] < 0.05, phase
        world_log = (out / "world.log").read_text()
        assert "vehicles: 1, 3-4 crazyflie (0.027 kg); 2 mambo (0.063 kg)" in world_log


def test_agents_that_believe_a_mambo_on_a_crazyflie_stop_climbing_and_report_it(
    start_swarm: Callable[..., RunningSwarm],
) -> None:
    swarm = start_swarm(3, "mismatch", ["--vehicle", "crazyflie"], ["--vehicle", "mambo"])
    highest = [0.0]

    def faulted_and_landed(o: SwarmObserver) -> bool:
        if o.truth is None:
            return False
        highest[0] = max(highest[0], *(v.pos[2] for v in o.truth.truth.vehicles))
        diags = [o.diagnostics.get(("agent", i)) for i in (1, 2, 3)]
        return all(d is not None and d.fault is not None for d in diags) and all(
            v.status is VehicleStatus.LANDED and v.pos[2] == 0.0 for v in o.truth.truth.vehicles
        )

    swarm.wait(faulted_and_landed, 20.0, "every agent reports the fault and every vehicle has landed")
    assert 0.5 < highest[0] < 1.5
    for i in (1, 2, 3):
        d = swarm.observer.diagnostics[("agent", i)]
        assert d.vehicle == "mambo"
        assert d.fault is not None and "above its reference" in d.fault
    # Landed it stays: a few more seconds, nobody takes off again.
    swarm.wait(lambda o: False if o.truth is None else o.truth.truth.t > 12.0, 20.0, "12 s of world time")
    assert all(s.mode is AgentMode.LANDED for s in swarm.observer.live_states().values())
    assert all(v.pos[2] == 0.0 for v in swarm.observer.truth.truth.vehicles)  # type: ignore[union-attr]
