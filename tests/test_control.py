"""LQR with integral action, repulsion and the vehicle model against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavswarm.core.constants import G
from uavswarm.core.dynamics import (
    NO_WIND,
    SMALL_TURN,
    FleetState,
    QuadrotorModel,
    advance_fleet,
    rotation_matrices,
    turned,
)
from uavswarm.core.jit import interpreted
from uavswarm.core.position_control import LqrWeights, PositionController, design_lqr, linear_model
from uavswarm.core.repulsion import RepulsionParams, pair_force, potential, total_force
from uavswarm.core.vehicles import CRAZYFLIE, MAMBO


def test_linear_model_is_eq_6_and_7() -> None:
    a, b = (np.asarray(m) for m in linear_model())
    assert a[0:3, 3:6] == pytest.approx(np.eye(3))
    assert b[3, 1] == pytest.approx(G)  # x'' = theta g
    assert b[4, 0] == pytest.approx(-G)  # y'' = -phi g
    assert b[5, 3] == pytest.approx(1 / MAMBO.mass)  # z'' = T / m


def test_lqr_closed_loop_poles_in_left_half_plane() -> None:
    gains = design_lqr()
    poles = np.asarray(gains.closed_loop_poles())
    assert poles.shape == (9,)
    assert np.all(poles.real < 0.0)
    a, b = (np.asarray(m) for m in linear_model())
    a_aug = np.block([[a, np.zeros((6, 3))], [np.hstack([np.eye(3), np.zeros((3, 3))]), np.zeros((3, 3))]])
    b_aug = np.vstack([b, np.zeros((3, 4))])
    k = np.hstack([gains.k_state, gains.k_int])
    eig = np.linalg.eigvals(a_aug - b_aug @ k)
    assert np.sort_complex(eig) == pytest.approx(np.sort_complex(poles))


def test_lqr_weights_validation() -> None:
    with pytest.raises(ValueError, match="9 diagonal"):
        LqrWeights(q=(1.0, 2.0))
    with pytest.raises(ValueError, match="> 0"):
        LqrWeights(r=(1.0, 1.0, 0.0, 1.0))


def test_vertical_repulsion_enters_the_thrust() -> None:
    ctrl = PositionController(design_lqr())
    _, _, _, thrust = ctrl.update((0, 0, 1), (0, 0, 0), (0, 0, 1), (0, 0, 0), 0.0, repulsion=(0.0, 0.0, -2.0))
    assert thrust == pytest.approx(MAMBO.mass * (G - 2.0))


def test_hover_command_is_u_eq() -> None:
    ctrl = PositionController(design_lqr())
    u = ctrl.update((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), 0.01)
    assert u == pytest.approx((0.0, 0.0, 0.0, MAMBO.mass * G))


def test_position_error_gives_eq_7_signs_and_saturation() -> None:
    ctrl = PositionController(design_lqr())
    # Reference ahead in +x: pitch up (x'' = theta g > 0); ahead in +y: roll negative.
    roll, pitch, _, _ = ctrl.update((0, 0, 1), (0, 0, 0), (0.1, 0.0, 1), (0, 0, 0), 0.0, integrate=False)
    assert pitch > 0 and roll == pytest.approx(0.0)
    roll, pitch, _, _ = ctrl.update((0, 0, 1), (0, 0, 0), (0.0, 0.1, 1), (0, 0, 0), 0.0, integrate=False)
    assert roll < 0 and pitch == pytest.approx(0.0)
    roll, pitch, _, thrust = ctrl.update(
        (0, 0, 1), (0, 0, 0), (50.0, -50.0, 30), (0, 0, 0), 0.0, integrate=False
    )
    assert pitch == pytest.approx(MAMBO.max_tilt) and roll == pytest.approx(MAMBO.max_tilt)
    assert thrust <= MAMBO.max_thrust


def test_repulsion_eq_22_mapping() -> None:
    ctrl = PositionController(design_lqr())
    roll, pitch, _, _ = ctrl.update(
        (0, 0, 1), (0, 0, 0), (0, 0, 1), (0, 0, 0), 0.0, repulsion=(0.5, 0.0, 0.0)
    )
    assert pitch == pytest.approx(0.5 / G)
    roll, pitch, _, _ = ctrl.update(
        (0, 0, 1), (0, 0, 0), (0, 0, 1), (0, 0, 0), 0.0, repulsion=(0.0, 0.5, 0.0)
    )
    assert roll == pytest.approx(-0.5 / G)


@pytest.mark.parametrize("rho", [0.2, 0.35, 0.6, 0.95])
def test_repulsive_force_is_minus_gradient_of_eq_18(rho: float) -> None:
    p = RepulsionParams(k_rep_v=0.0)
    direction = np.array([0.6, -0.3, 0.2])
    direction /= np.linalg.norm(direction)
    xi = tuple(rho * direction)
    xj = (0.0, 0.0, 0.0)
    f = pair_force(xi, (0, 0, 0), xj, (0, 0, 0), p)  # type: ignore[arg-type]
    h = 1e-6
    grad = []
    for k in range(3):
        plus = np.array(xi)
        minus = np.array(xi)
        plus[k] += h
        minus[k] -= h
        grad.append(
            (potential(float(np.linalg.norm(plus)), p) - potential(float(np.linalg.norm(minus)), p)) / (2 * h)
        )
    assert f == pytest.approx(tuple(-g for g in grad), rel=1e-5)


def test_repulsion_vanishes_beyond_rho0_and_damps_relative_velocity() -> None:
    p = RepulsionParams(k_rep_close=0.0)  # eq. (20) as printed
    assert pair_force((1.2, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0), p) == (0.0, 0.0, 0.0)
    approaching = pair_force((0.5, 0, 0), (-1.0, 0, 0), (0, 0, 0), (0, 0, 0), p)
    static = pair_force((0.5, 0, 0), (0.0, 0, 0), (0, 0, 0), (0, 0, 0), p)
    assert approaching[0] == pytest.approx(static[0] + p.k_rep_v * 1.0)  # eq. (20)
    big = total_force((0.06, 0, 0), (0, 0, 0), [((0, 0, 0), (0, 0, 0))] * 3, p)
    assert math.hypot(*big) == pytest.approx(p.max_accel)


def test_closing_speed_is_damped_and_sliding_past_or_parting_is_not() -> None:
    """k_rep_close adds k (closing speed) along the line between the pair, only while
    they close in: 1 m/s head-on at 0.5 m adds 1.5 N/kg with k = 1.5; sliding past or
    moving apart, the force is eq. (20)'s."""
    paper = RepulsionParams(k_rep_close=0.0)
    p = RepulsionParams(k_rep_close=1.5)
    me, other, still = (0.3, 0.4, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    toward = (-0.6, -0.8, 0.0)  # 1 m/s straight at the other
    got = pair_force(me, toward, other, still, p)
    base = pair_force(me, toward, other, still, paper)
    assert got == pytest.approx((base[0] + 1.5 * 0.6, base[1] + 1.5 * 0.8, 0.0))
    # Both move: only the relative velocity counts (the other flies into me at 1 m/s).
    hit = pair_force(me, still, other, (0.6, 0.8, 0.0), p)
    hit_paper = pair_force(me, still, other, (0.6, 0.8, 0.0), paper)
    assert hit == pytest.approx((hit_paper[0] + 1.5 * 0.6, hit_paper[1] + 1.5 * 0.8, 0.0))
    for v in [(0.6, 0.8, 0.0), (-0.8, 0.6, 0.0), (0.0, 0.0, 0.0)]:  # apart, sideways, still
        assert pair_force(me, v, other, still, p) == pytest.approx(pair_force(me, v, other, still, paper))
    with pytest.raises(ValueError, match="k_rep_close"):
        RepulsionParams(k_rep_close=-1.0)


def test_rotation_matrix_is_orthonormal_eq_4() -> None:
    e = np.array([[0.1, -0.2, 0.7], [0.0, 0.0, 0.0]])
    r = rotation_matrices(e)
    for m in r:
        assert m @ m.T == pytest.approx(np.eye(3), abs=1e-12)
        assert np.linalg.det(m) == pytest.approx(1.0)
    assert r[1] == pytest.approx(np.eye(3))


def test_a_small_turn_gives_the_sine_and_cosine_to_rounding() -> None:
    """The physics steps turn their sines and cosines by the angle's step: within 1e-15 of
    math.sin and math.cos of the new angle (a double's rounding is 1.1e-16 near 1)."""
    rng = np.random.default_rng(5)
    worst = 0.0
    for a, d in zip(rng.uniform(-7.0, 7.0, 20000), rng.uniform(-SMALL_TURN, SMALL_TURN, 20000), strict=True):
        angle = float(a + d)
        s, c = turned(math.sin(a), math.cos(a), float(d), angle)
        worst = max(worst, abs(s - math.sin(angle)), abs(c - math.cos(angle)))
    assert worst < 1e-15
    # The step at the bound, and a larger one, which takes the functions of the angle.
    assert turned(0.0, 1.0, SMALL_TURN, SMALL_TURN)[0] == pytest.approx(math.sin(SMALL_TURN), abs=1e-16)
    assert turned(0.0, 1.0, 0.3, 0.3) == (math.sin(0.3), math.cos(0.3))


def test_dynamics_hold_hover_with_u_eq() -> None:
    state = FleetState.landed_at(np.array([[0.3, -0.4], [1.0, 1.0]]))
    state.pos[:, 2] = 1.0
    model = QuadrotorModel()
    u = np.tile([0.0, 0.0, 0.0, MAMBO.hover_thrust], (2, 1))
    for _ in range(2500):  # 5 s at 500 Hz
        model.step(state, u, 0.002)
    assert state.pos[:, 2] == pytest.approx([1.0, 1.0], abs=1e-9)
    assert state.pos[:, :2] == pytest.approx(np.array([[0.3, -0.4], [1.0, 1.0]]), abs=1e-9)


def test_dynamics_pitch_accelerates_along_x_as_eq_7() -> None:
    state = FleetState.landed_at(np.zeros((1, 2)))
    state.pos[:, 2] = 5.0
    model = QuadrotorModel()
    theta = 0.05
    u = np.array([[0.0, theta, 0.0, MAMBO.hover_thrust / math.cos(theta)]])
    for _ in range(1000):  # 2 s
        model.step(state, u, 0.002)
    # After the attitude loop settles (~0.3 s), x'' = g tan(theta): v_x ~ g tan(theta) (2 - lag).
    assert state.vel[0, 0] == pytest.approx(G * math.tan(theta) * 2.0, rel=0.12)
    assert state.euler[0, 1] == pytest.approx(theta, abs=1e-3)
    assert state.pos[0, 2] == pytest.approx(5.0, abs=0.02)


def test_ground_holds_a_landed_vehicle() -> None:
    state = FleetState.landed_at(np.zeros((1, 2)))
    model = QuadrotorModel()
    for _ in range(100):
        model.step(state, np.array([[0.0, 0.0, 0.0, 0.5 * MAMBO.hover_thrust]]), 0.002)
    assert state.pos[0, 2] == 0.0 and np.all(state.vel == 0.0)


def test_influence_follows_the_spacing_and_its_floor_yields_to_a_tight_formation() -> None:
    p = RepulsionParams()  # rho_0 = 1, fraction 0.8, floor 0.25
    assert p.influence(None) == p.rho_0
    assert p.influence(0.5) == pytest.approx(0.4)
    assert p.influence(0.1) == pytest.approx(0.25)  # references close in a reconfiguration
    assert p.influence(0.1, 0.41) == pytest.approx(0.25)  # lambda = 0.41 m: the floor stands
    # N = 16 in a sector of R = 0.8 m: lambda = 0.22 m, the floor drops to 0.8 lambda, so the
    # evenly spaced neighbours (0.22 m apart) are outside it.
    assert p.influence(0.22, 0.22) == pytest.approx(0.176)
    assert p.influence(0.05, 0.22) == pytest.approx(0.176)
    assert RepulsionParams(spacing_fraction=None).influence(0.1, 0.22) == p.rho_0


def _tumbling_fleet(vehicles: int, seed: int) -> FleetState:
    rng = np.random.default_rng(seed)
    a = FleetState.landed_at(rng.uniform(-2.0, 2.0, (vehicles, 2)))
    a.pos[:, 2] = rng.uniform(0.0, 0.01, vehicles)  # some touch the ground
    a.vel[:] = rng.normal(0.0, 0.5, (vehicles, 3))
    a.euler[:] = rng.normal(0.0, 0.2, (vehicles, 3))
    a.euler[0, 2] = 3.1  # the yaw error wraps
    a.rates[:] = rng.normal(0.0, 2.0, (vehicles, 3))
    return a


def _copy(a: FleetState) -> FleetState:
    return FleetState(a.pos.copy(), a.vel.copy(), a.euler.copy(), a.rates.copy())


@pytest.mark.parametrize("vehicles", [2, 5, 40])
@pytest.mark.parametrize("wind", [False, True])
def test_the_compiled_model_is_the_interpreted_one_bitwise(vehicles: int, wind: bool) -> None:
    """advance_fleet compiled gives exactly what its Python source gives, through ground
    contact, yaw wrap, the limits and wind, for a mixed fleet; and five steps at once
    are five single steps, to the rounding of the sines turned step by step (``turned``)."""
    rng = np.random.default_rng(vehicles)
    profiles = [CRAZYFLIE if i % 2 else MAMBO for i in range(vehicles)]
    model = QuadrotorModel(profiles)
    a = _tumbling_fleet(vehicles, vehicles)
    b, c = _copy(a), _copy(a)
    grounded = 0
    for _ in range(10):
        u = np.column_stack(
            [rng.normal(0.0, 0.6, (vehicles, 2)), np.full(vehicles, -3.0), rng.uniform(0.0, 1.4, vehicles)]
        )
        u[0::2, 3] = 0.0  # these fall to the ground
        winds = rng.normal(0.0, 0.5, (5, vehicles, 3)) if wind else NO_WIND
        model.advance(a, u, 0.002, 5, winds if wind else None)
        interpreted(advance_fleet)(b.pos, b.vel, b.euler, b.rates, u, model.params, 0.002, 5, winds)
        for k in range(5):
            model.step(c, u, 0.002, winds[k] if wind else None)
        grounded += int((a.pos[:, 2] == 0.0).sum())
    assert grounded > 0 and a.pos[:, 2].max() > 0.0  # through ground contact, and flying
    for name in ("pos", "vel", "euler", "rates"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        np.testing.assert_allclose(getattr(a, name), getattr(c, name), rtol=0.0, atol=1e-12)


def test_the_model_clips_the_command_to_the_vehicles_limits() -> None:
    """Commanded tilt beyond max_tilt and thrust beyond max_thrust fly as the limits."""
    model = QuadrotorModel()
    over, limit = FleetState.landed_at(np.zeros((1, 2))), FleetState.landed_at(np.zeros((1, 2)))
    for s in (over, limit):
        s.pos[:, 2] = 5.0
    for _ in range(200):
        model.step(over, np.array([[1.5, -1.5, 0.0, 10.0]]), 0.002)
        model.step(limit, np.array([[MAMBO.max_tilt, -MAMBO.max_tilt, 0.0, MAMBO.max_thrust]]), 0.002)
    np.testing.assert_array_equal(over.pos, limit.pos)
    with pytest.raises(ValueError, match="commands must be"):
        model.step(over, np.zeros((2, 4)), 0.002)


def test_influence_grows_in_transit_and_with_speed() -> None:
    """A robot 0.2 m from its slot at 0.5 m/s is repelled from 0.176 + 2 x 0.2 + 0.6 x 0.5 m;
    settled (at its slot, still) it has the formation's influence again."""
    p = RepulsionParams()
    assert p.influence(0.22, 0.22, tracking_error=0.2, speed=0.5) == pytest.approx(0.176 + 0.4 + 0.3)
    assert p.influence(0.22, 0.22, tracking_error=0.0, speed=0.0) == pytest.approx(0.176)
    assert p.influence(0.5, None, tracking_error=0.4, speed=1.0) == p.rho_0  # bounded by rho_0
    assert p.influence(None, None, tracking_error=0.4) == p.rho_0  # not in formation: the paper's
    plain = RepulsionParams(transit_gain=0.0, braking_time=0.0)
    assert plain.influence(0.22, 0.22, tracking_error=0.2, speed=0.5) == pytest.approx(0.176)
    with pytest.raises(ValueError, match="braking_time"):
        RepulsionParams(braking_time=-1.0)
