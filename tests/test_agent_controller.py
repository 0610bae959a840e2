"""The agent's pure controller: mode machine, command order, joining, failures."""

from __future__ import annotations

import math

import msgspec
import pytest

from uavswarm.agent.config import AgentConfig
from uavswarm.agent.controller import (
    AgentController,
    Measurement,
    Neighbour,
    command_order,
)
from uavswarm.core.control_kernels import REFERENCE_LEAD
from uavswarm.core.formation import Formation, Shape, joining_phase
from uavswarm.core.laws import ring_rate
from uavswarm.core.types import AgentMode, AgentState, FormationCommand

CIRCLE = Formation(shape=Shape.CIRCLE, radius=0.8)


def cmd(epoch: int, formation: Formation = CIRCLE) -> FormationCommand:
    return FormationCommand(epoch=epoch, formation=formation)


def meas(z: float, airborne: bool = True, xy: tuple[float, float] = (0.5, 0.0)) -> Measurement:
    return Measurement(t=0.0, pos=(xy[0], xy[1], z), vel=(0.0, 0.0, 0.0), airborne=airborne)


def peer(i: int, phase: float, mode: AgentMode = AgentMode.IN_FORMATION) -> Neighbour:
    state = AgentState(
        id=i,
        t=0.0,
        pos=(0.0, 0.0, 0.8),
        vel=(0, 0, 0),
        phase=phase,
        mode=mode,
        ref=(0.0, 0.0, 0.8),
        command=cmd(1),
    )
    return Neighbour(state=state, heard_at=0.0)


def test_newer_epochs_win_and_ties_are_ordered_by_content() -> None:
    a = AgentController(AgentConfig(id=1))
    assert a.offer_command(cmd(5))
    assert not a.offer_command(cmd(4))
    line = cmd(5, Formation(shape=Shape.LINE, radius=0.8, alpha=0.3))
    b = AgentController(AgentConfig(id=2))
    # Two operators, same epoch, arriving in opposite orders: both agents end on the same one.
    a.offer_command(line)
    b.offer_command(line)
    b.offer_command(cmd(5))
    assert a.command == b.command == max(cmd(5), line, key=command_order)


def test_command_learned_from_a_peer() -> None:
    a = AgentController(AgentConfig(id=3))
    out = a.step(0.0, meas(0.0, airborne=False), {1: peer(1, 0.0)})
    assert a.command == cmd(1) and out.state is not None and out.state.epoch == 1


@pytest.mark.parametrize(
    ("bearing", "phases", "fixed", "expected"),
    [
        (0.3, [], None, 0.3),  # alone: the bearing
        (1.5, [0.0, math.pi], None, 1.5),  # free (delta = pi/4 from both): the bearing
        (0.3, [0.0, math.pi], None, math.pi / 4),  # too close to 0: delta away from it
        (-0.3, [0.0, math.pi], None, -math.pi / 4),
        (0.0, [0.0], None, math.pi / 3),  # on a taken phase: delta = pi/3 past it, not the far side
        (math.radians(53), [math.radians(46)], None, math.radians(46) + math.pi / 3),
        (3.0, [1.0], math.pi, math.pi - math.pi / 4),  # delta short of the fixed node
        (0.5, [0.0, 0.6], None, 0.3),  # a gap narrower than 2 delta: its middle
    ],
)
def test_joining_phase(bearing: float, phases: list[float], fixed: float | None, expected: float) -> None:
    assert math.cos(joining_phase(bearing, phases, fixed) - expected) == pytest.approx(1.0)


def fly_to_formation(a: AgentController, t0: float = 0.0) -> float:
    t = t0
    a.step(t, meas(0.0, airborne=False), {})
    assert a.mode is AgentMode.TAKING_OFF
    z = 0.0
    while a.mode not in (AgentMode.HOVERING, AgentMode.IN_FORMATION):
        t += 0.01
        z = min(0.8, z + 0.005)
        a.step(t, meas(z), {})
        assert t < t0 + 10.0
    return t


def test_mode_machine_takes_off_hovers_and_enters_formation() -> None:
    a = AgentController(AgentConfig(id=1))
    t = fly_to_formation(a)
    a.offer_command(cmd(1))
    opposite = peer(2, 0.0, AgentMode.HOVERING)
    opposite = Neighbour(state=msgspec.structs.replace(opposite.state, pos=(-0.5, 0.0, 0.8)), heard_at=0.0)
    out = a.step(t + 0.01, meas(0.8), {2: opposite})
    assert a.mode is AgentMode.IN_FORMATION
    # The command that starts the formation came while hovering: the bearing, as in the paper.
    assert a.phase is not None and a.phase == pytest.approx(0.0, abs=0.1)
    assert out.u is not None


def test_start_phase_tie_with_a_hovering_peer_is_broken_by_id() -> None:
    """A hovering peer on the same ray from the target has the same bearing: the robot
    with the lower id starts behind it, a quarter of the even gap apart (pi/4 for two)."""
    a = AgentController(AgentConfig(id=1))
    t = fly_to_formation(a)
    a.offer_command(cmd(1))
    behind = peer(2, 0.0, AgentMode.HOVERING)
    behind = Neighbour(state=msgspec.structs.replace(behind.state, pos=(1.0, 0.0, 0.8)), heard_at=0.0)
    a.step(t + 0.01, meas(0.8), {2: behind})
    assert a.phase is not None
    start = a.phase - 0.01 * a._phase_rate  # before this tick's step of the law
    assert start == pytest.approx(-math.pi / 8, abs=1e-9)


def test_late_joiner_takes_a_free_phase() -> None:
    a = AgentController(AgentConfig(id=1))
    a.offer_command(cmd(1))  # known before it is airborne: the formation is under way
    t = fly_to_formation(a)
    a.step(t + 0.01, meas(0.8), {2: peer(2, 0.0)})
    assert a.mode is AgentMode.IN_FORMATION
    # Bearing 0 is taken by peer 2: it moves delta = pi/3 past it, not to the far side.
    assert a.phase is not None and a.phase == pytest.approx(math.pi / 3, abs=0.1)


def test_heard_phase_is_read_at_the_measurement_time() -> None:
    """The default law sees a neighbour's phase moved on by its phase_rate over the age
    of its state (--predict-phases)."""
    a = AgentController(AgentConfig(id=1))
    t = fly_to_formation(a)
    a.offer_command(cmd(1))
    a.step(t + 0.01, meas(0.8), {})
    assert a.phase is not None
    own = a.phase
    moving = peer(2, own + 0.2)
    moving = Neighbour(state=msgspec.structs.replace(moving.state, t=1.0, phase_rate=0.3), heard_at=0.0)
    still = peer(3, own - 0.2)
    still = Neighbour(state=msgspec.structs.replace(still.state, t=1.0), heard_at=0.0)
    m = Measurement(t=1.1, pos=(0.5, 0.0, 0.8), vel=(0.0, 0.0, 0.0), airborne=True)
    out = a.step(t + 0.02, m, {2: moving, 3: still})
    # Heard as is, the two peers are symmetric and the rate would be 0.  Peer 2's
    # phase is held from its t + one tick (0.01 s): 0.09 s old at m.t.
    want = a.config.law.gain * ring_rate(1, own, [(2, own + 0.2 + 0.3 * 0.09), (3, own - 0.2)], None)
    assert 0.0 < want < a.config.law.max_rate(CIRCLE)
    assert out.state is not None
    assert out.state.phase_rate == pytest.approx(want)
    assert a.phase == pytest.approx(own + 0.01 * out.state.phase_rate)


def test_vehicle_on_the_ground_under_a_flying_agent_takes_off_again() -> None:
    a = AgentController(AgentConfig(id=1))
    t = fly_to_formation(a)
    a.offer_command(cmd(1))
    a.step(t + 0.01, meas(0.8), {})
    assert a.mode is AgentMode.IN_FORMATION
    a.step(t + 0.02, meas(0.0, airborne=False), {})
    assert a.mode is AgentMode.TAKING_OFF and a.phase is None


def test_frozen_agent_picks_a_free_phase_on_resume() -> None:
    a = AgentController(AgentConfig(id=1))
    t = fly_to_formation(a)
    a.offer_command(cmd(1))
    a.step(t + 0.01, meas(0.8), {})
    old = a.phase
    assert old is not None
    # Frozen for 3 s; the others now use old +- 0 and old + pi.
    t += 3.0
    out = a.step(t, meas(0.8, xy=(0.1, 0.7)), {})
    assert a.phase is None  # listening first, holding where it is
    assert out.state is not None and out.state.ref[:2] == pytest.approx((0.1, 0.7))
    a.step(t + 0.01, meas(0.8), {2: peer(2, old), 3: peer(3, old + math.pi)})
    assert a.phase is not None
    assert (
        min(abs(math.remainder(a.phase - p, 2 * math.pi)) for p in (old, old + math.pi)) > math.pi / 4 - 0.05
    )


def test_landing_on_request_then_done() -> None:
    a = AgentController(AgentConfig(id=1))
    t = fly_to_formation(a)
    a.request_landing()
    out = a.step(t + 0.01, meas(0.8), {})
    assert a.mode is AgentMode.LANDING and not out.done
    out = a.step(t + 0.02, meas(0.0, airborne=False), {})
    assert a.mode is AgentMode.LANDED and out.done and out.u is None
    assert a.step(t + 0.03, None, {}).done


@pytest.mark.parametrize(("lead", "waits"), [(REFERENCE_LEAD, True), (None, False)])
def test_the_agent_holds_a_phase_whose_reference_ran_ahead(lead: float | None, waits: bool) -> None:
    """The runaway's signature: every robot it hears is behind it in phase, so the ring law
    drives its phase forward at the bound; its vehicle is 1 rad behind on a circle of 3 m."""
    a = AgentController(AgentConfig(id=1, reference_lead=lead))
    circle = Formation(Shape.CIRCLE, 3.0)
    t = fly_to_formation(a)
    a.offer_command(FormationCommand(epoch=1, formation=circle))
    a.step(t + 0.01, meas(0.8, xy=(3.0, 0.0)), {})
    assert a.phase is not None
    own = a.phase
    behind = {2: peer(2, own - 0.2), 3: peer(3, own - 0.4)}
    lagging = Measurement(t=0.0, pos=(3.0 * math.cos(own - 1.0), 3.0 * math.sin(own - 1.0), 0.8),
                          vel=(0.0, 0.0, 0.0), airborne=True)  # fmt: skip
    out = a.step(t + 0.02, lagging, behind)
    assert out.state is not None
    bound = a.config.law.max_rate(circle)
    if waits:
        assert out.state.phase_rate == 0.0 and a.phase == own
    else:
        assert out.state.phase_rate == pytest.approx(bound)
