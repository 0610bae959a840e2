"""lab/coldstep.py: its timing of the agent's step leaves the flight as it is, and its
eviction goes through memory that is really there."""

from __future__ import annotations

from uavswarm.agent.controller import AgentController
from uavswarm.core.formation import Formation, Shape
from uavswarm.core.types import FormationCommand
from uavswarm.lab import coldstep
from uavswarm.lab.agentjit import final_positions
from uavswarm.sim.closedloop import SimSpec, simulate


def test_the_evictor_is_written_through_and_eviction_keeps_it() -> None:
    # Pages never written all map the kernel's one zero page: reading them evicts nothing.
    buf = coldstep.evictor(0.25)
    assert len(buf) == 256 * 1024
    assert buf.count(1) == len(buf)
    coldstep.evict(buf)
    assert buf.count(1) == len(buf)


def test_timed_flight_is_the_untimed_one_and_times_agent_one_after_the_warm_up() -> None:
    step = AgentController.step
    out = coldstep.fly(agents=4, duration=1.0, radius=0.8, flush_mb=0.25, warm_up=0.5)
    assert AgentController.step is step
    circle = Formation(shape=Shape.CIRCLE, radius=0.8, altitude=0.8)
    plain = simulate(
        SimSpec(agents=4, timeline=((0.0, FormationCommand(epoch=1, formation=circle)),), duration=1.0)
    )
    assert out["final_positions"] == final_positions(plain)
    # Agent 1's ticks at 0.5 <= t < 1.0 s, 100 Hz: one timed step each, no other agent's,
    # warm and cold in turn.
    assert (out["warm_steps"], out["cold_steps"]) == (25, 25)
    for median, p90 in (out["warm_us"], out["cold_us"]):
        assert 0.0 < median <= p90
