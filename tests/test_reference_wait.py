"""The reference that waits for its robot (``waiting_rate``): the kernel, and the circle of
64 robots that ran away without it (the agent's phase step: tests/test_agent_controller.py)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from uavswarm.agent.config import AgentConfig
from uavswarm.core.constants import RHO_C
from uavswarm.core.control_kernels import REFERENCE_LEAD, waiting_rate
from uavswarm.core.formation import CIRCLE_CODE, LINE_CODE, SECTOR_CODE, Formation, Shape
from uavswarm.sim.batchsim import BatchSpec, simulate_batch

LEAD = 0.5


def _circle_rate(rate: float, robot_bearing: float, radius: float = 3.0, lead: float = LEAD) -> float:
    """The waited rate of phase 0 on a circle about the origin, the robot on it at a bearing."""
    px, py = radius * math.cos(robot_bearing), radius * math.sin(robot_bearing)
    return waiting_rate(rate, CIRCLE_CODE, radius, 0.0, 0.0, 0.0, 0.0, math.pi, px, py, lead)


def test_a_reference_within_the_lead_moves_as_the_law_says() -> None:
    # The robot 0.1 rad behind on a circle of 3 m: the reference 0.3 m ahead of it.
    assert _circle_rate(0.07, -0.1) == 0.07
    assert _circle_rate(0.07, -0.1, lead=math.inf) == 0.07


def test_a_reference_far_ahead_stops_and_in_between_slows_linearly() -> None:
    # 1 rad behind on 3 m: the reference 3 sin(1) = 2.5 m ahead along its tangent.
    assert _circle_rate(0.1, -1.0) == 0.0
    # On a line the tangent is the line: the reference 1.5 leads ahead of the robot.
    ahead = 1.5 * LEAD
    alpha = 0.4
    fixed = math.pi
    # phase 0 on a line of R = 1 around the fixed node at pi: psi = 0 - pi + pi = 0, the target.
    px, py = -ahead * math.cos(alpha), -ahead * math.sin(alpha)
    got = waiting_rate(0.2, LINE_CODE, 1.0, alpha, 0.0, 0.0, 0.0, fixed, px, py, LEAD)
    assert got == pytest.approx(0.2 * (2.0 - 1.5))


def test_a_rate_that_brings_the_reference_back_is_never_changed() -> None:
    # The robot 1 rad ahead of its reference: moving the phase forward closes the gap...
    assert _circle_rate(0.1, 1.0) == 0.1
    # ...and moving it backward, with the robot behind, too.
    assert _circle_rate(-0.1, -1.0) == -0.1
    # Backward with the robot ahead of it along the backward direction: waits.
    assert _circle_rate(-0.1, 1.0) == 0.0


def test_the_sector_waits_along_its_arc() -> None:
    # alpha_S = pi: phase 0 (psi = 0 about the fixed node at pi) maps to angle 0 of the arc.
    px, py = 2.0 * math.cos(-0.8), 2.0 * math.sin(-0.8)
    assert waiting_rate(0.1, SECTOR_CODE, 2.0, math.pi, 0.0, 0.0, 0.0, math.pi, px, py, LEAD) == 0.0
    assert waiting_rate(-0.1, SECTOR_CODE, 2.0, math.pi, 0.0, 0.0, 0.0, math.pi, px, py, LEAD) == -0.1


def test_a_bad_lead_is_refused() -> None:
    for bad in (0.0, -0.5, math.inf, math.nan):
        with pytest.raises(ValueError, match="reference lead"):
            AgentConfig(id=1, reference_lead=bad)
    assert AgentConfig(id=1).reference_lead == REFERENCE_LEAD


@pytest.mark.parametrize(("lead", "settles"), [(REFERENCE_LEAD, True), (None, False)])
def test_a_circle_of_64_settles_when_the_reference_waits(lead: float | None, settles: bool) -> None:
    """64 robots from random hover positions to a circle of lambda = 1 m (R = 10.2 m): without
    the wait some robots' references get more than rho_comm ahead and lap the ring."""
    n = 64
    radius = 1.0 / (2.0 * math.sin(math.pi / n))
    spec = BatchSpec(
        agents=n,
        timeline=((0.0, Formation(Shape.CIRCLE, radius, altitude=1.0)),),
        duration=150.0,
        runs=1,
        seed=64000,
        controller=dataclasses.replace(AgentConfig(id=1), reference_lead=lead),
    )
    phase = simulate_batch(spec).phases[0]
    spread = float(phase.spread_mean[0])
    if settles:
        assert spread < 0.02, spread
        assert math.isfinite(float(phase.converge_s(0.05)[0]))
    else:
        assert spread > 0.2, spread
    assert float(phase.min_distance.min()) > RHO_C
