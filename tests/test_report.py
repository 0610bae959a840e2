"""The scenario report on synthetic samples."""

from __future__ import annotations

import math

from uavswarm.core.formation import Formation, Shape
from uavswarm.core.types import AgentMode, AgentState, FormationCommand, Truth, VehicleStatus, VehicleTruth
from uavswarm.operator.verdict import Phase, evaluate

CIRCLE = FormationCommand(epoch=5, formation=Formation(shape=Shape.CIRCLE, radius=0.8))


def square(scale: float, z: float = 0.8) -> Truth:
    pts = [(0.8 * scale, 0.0), (0.0, 0.8), (-0.8, 0.0), (0.0, -0.8)]
    return Truth(
        t=0.0,
        vehicles=tuple(
            VehicleTruth(id=i + 1, pos=(x, y, z), vel=(0, 0, 0), status=VehicleStatus.FLYING)
            for i, (x, y) in enumerate(pts)
        ),
        links=(),
    )


def state(i: int, err: float) -> AgentState:
    return AgentState(
        id=i,
        t=0.0,
        pos=(0.0, 0.0, 0.8),
        vel=(0, 0, 0),
        phase=0.0,
        mode=AgentMode.IN_FORMATION,
        ref=(err, 0.0, 0.8),
        command=CIRCLE,
    )


def test_settled_phase_passes() -> None:
    truths = [(t * 0.1, square(1.3 if t < 50 else 1.0)) for t in range(200)]
    states = [(19.5, state(i, 0.01)) for i in range(1, 5)]
    r = evaluate("x", [Phase(0.0, 20.0, CIRCLE)], truths, states)
    p = r.phases[0]
    assert p.agents == 4
    assert math.isclose(p.expected_spacing, 2 * 0.8 * math.sin(math.pi / 4))
    assert p.settle_time is not None and abs(p.settle_time - 5.0) < 1e-9
    assert p.objective_1 and p.objective_2 and p.objective_3 and r.passed


def test_unsettled_or_close_phase_fails() -> None:
    truths = [(t * 0.1, square(1.3)) for t in range(200)]
    r = evaluate("x", [Phase(0.0, 20.0, CIRCLE)], truths, [(19.5, state(1, 0.5))])
    assert not r.phases[0].objective_2 and not r.phases[0].objective_1 and not r.passed
    near = Truth(
        t=0.0,
        vehicles=tuple(
            VehicleTruth(id=i + 1, pos=(0.1 * i, 0.0, 0.8), vel=(0, 0, 0), status=VehicleStatus.FLYING)
            for i in range(3)
        ),
        links=(),
    )
    close = [(t * 0.1, near) for t in range(10)]
    r = evaluate("x", [Phase(0.0, 1.0, CIRCLE)], close, [])
    assert not r.phases[0].objective_3 and math.isclose(r.min_distance, 0.1)
    assert "FAIL" in r.render()


def test_tracking_is_judged_on_the_last_second_heard_of_the_phase() -> None:
    """The observer heard nothing in the phase's final 1.05 s (a loaded machine in
    lockstep): the agents heard last are judged all the same; agent 1, silent since the
    phase began (failed), is not; and a state after the phase's end is not either."""
    truths = [(t * 0.1, square(1.0)) for t in range(260)]
    states = [(15.1, state(1, 0.9))]
    states += [(24.0 + 0.05 * k, state(i, 0.02)) for k in range(18) for i in (2, 3, 4)]
    states += [(26.0, state(2, 0.9))]
    r = evaluate("x", [Phase(15.0, 25.9, CIRCLE)], truths, states)
    p = r.phases[0]
    assert p.tracking_error is not None and math.isclose(p.tracking_error, 0.02)
    assert p.objective_1
    drifting = [(t, state(3, 0.3) if s.id == 3 else s) for t, s in states]
    assert not evaluate("x", [Phase(15.0, 25.9, CIRCLE)], truths, drifting).phases[0].objective_1
