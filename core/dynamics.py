"""Nonlinear quadrotor dynamics, eqs. (4)-(5), one kernel for a fleet.

Each vehicle is a 6-DoF rigid body: position xi and velocity v [m, m/s, world
frame, z up], Z-Y-X Euler angles eta = [phi, theta, psi] [rad] and body rates
Omega = [p, q, r] [rad/s].  The input is the paper's U = [phi, theta, psi, T]
(commanded angles [rad] and total thrust [N]); the paper assumes the inner loops,
so an onboard attitude loop (PD on the Euler angles, bandwidth and damping from
``VehicleParams``) turns the commanded angles into torques Gamma.  The ground is
the plane z = 0.  Pure code: ``advance`` takes dt and changes nothing but the state.

The model is written once, in scalar arithmetic over each vehicle (``advance_fleet``),
and compiled with numba (core/jit.py): numpy's ~1 us per call on 3-element vectors
was most of a step, and a loop of floats compiled costs a few nanoseconds per line.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from uavswarm.core.constants import G, VehicleParams
from uavswarm.core.jit import compiled, inlined
from uavswarm.core.vehicles import MAMBO

Array = NDArray[np.float64]


@dataclass
class FleetState:
    """States of n vehicles, one row each."""

    pos: Array
    """Position xi [m, world frame], shape (n, 3)."""
    vel: Array
    """Velocity v [m/s, world frame], shape (n, 3)."""
    euler: Array
    """Z-Y-X Euler angles [phi, theta, psi] [rad], shape (n, 3)."""
    rates: Array
    """Body angular rates Omega = [p, q, r] [rad/s, body frame], shape (n, 3)."""

    @classmethod
    def landed_at(cls, positions_xy: Array) -> FleetState:
        n = positions_xy.shape[0]
        pos = np.zeros((n, 3))
        pos[:, :2] = positions_xy
        return cls(pos=pos, vel=np.zeros((n, 3)), euler=np.zeros((n, 3)), rates=np.zeros((n, 3)))

    @property
    def count(self) -> int:
        return int(self.pos.shape[0])


def rotation_matrices(euler: Array) -> Array:
    """R^{B->I} of eq. (4) for each row of ``euler``, shape (n, 3, 3)."""
    phi, theta, psi = euler[:, 0], euler[:, 1], euler[:, 2]
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    r = np.empty((euler.shape[0], 3, 3))
    r[:, 0, 0] = ct * cp
    r[:, 0, 1] = sf * st * cp - cf * sp
    r[:, 0, 2] = cf * st * cp + sf * sp
    r[:, 1, 0] = ct * sp
    r[:, 1, 1] = sf * st * sp + cf * cp
    r[:, 1, 2] = cf * st * sp - sf * cp
    r[:, 2, 0] = -st
    r[:, 2, 1] = sf * ct
    r[:, 2, 2] = cf * ct
    return r


PARAMS = (
    "kp",
    "kd",
    "jxx",
    "jyy",
    "jzz",
    "inv_jxx",
    "inv_jyy",
    "inv_jzz",
    "hover",
    "max_tilt",
    "max_thrust",
    "mass",
)
"""The columns of a fleet's parameter rows (``QuadrotorModel.params``): the attitude
loop's gains w_n^2 and 2 zeta w_n [1/s^2, 1/s], the inertia J and its inverse
[kg m^2, 1/(kg m^2)], the hover thrust [N], the tilt and thrust limits [rad, N], the
mass [kg]."""

NO_WIND = np.zeros((0, 0, 3))
"""``advance_fleet``'s ``winds`` when there is no external acceleration."""


SMALL_TURN = 0.05
"""Largest angle step [rad] whose sine and cosine ``turned`` takes from their series."""

_S3, _S5, _S7 = 1.0 / 6.0, 1.0 / 120.0, 1.0 / 5040.0
_C2, _C4, _C6, _C8 = 0.5, 1.0 / 24.0, 1.0 / 720.0, 1.0 / 40320.0


@inlined
def turned(s: float, c: float, d: float, angle: float) -> tuple[float, float]:
    """The sine and cosine of ``angle`` = a + d [rad] from those of a (``s``, ``c``).

    The angle-addition formulas, with sin d and cos d from their Taylor series up to
    d^7 and d^8: for |d| <= SMALL_TURN the remainders (below 6e-18 and 3e-20) are
    under a double's rounding, so this agrees with math.sin and math.cos of ``angle``
    to a few units in the last place, at a fraction of their cost.  A larger step
    takes math.sin and math.cos of ``angle``.  A physics step turns the Euler angles
    by a few milliradians, and taking the sines and cosines of eqs. (4)-(5) afresh
    at each step was over a third of its cost."""
    if abs(d) > SMALL_TURN:
        return math.sin(angle), math.cos(angle)
    d2 = d * d
    sd = d * (1.0 - d2 * (_S3 - d2 * (_S5 - d2 * _S7)))
    cd = 1.0 - d2 * (_C2 - d2 * (_C4 - d2 * (_C6 - d2 * _C8)))
    return s * cd + c * sd, c * cd - s * sd


@compiled
def advance_fleet(
    pos: Array,
    vel: Array,
    euler: Array,
    rates: Array,
    commands: Array,
    params: Array,
    dt: float,
    steps: int,
    winds: Array,
) -> None:
    """Eqs. (5a)-(5d) with the attitude loop: ``steps`` semi-implicit Euler steps of dt [s]
    for each vehicle, in place, under its command U = ``commands[i]`` = [phi, theta, psi, T]
    held over them, clipped to its limits.

    ``pos``, ``vel``, ``euler``, ``rates`` (n, 3) as in ``FleetState``; ``params`` one row
    per vehicle, or one row for all, columns ``PARAMS``; ``winds`` (steps, n, 3) external
    accelerations [m/s^2] per step and vehicle (wind), or ``NO_WIND``.
    """
    two_pi = 2.0 * math.pi
    inv_two_pi = 1.0 / two_pi
    g_dt = G * dt
    shared = params.shape[0] == 1
    windy = winds.shape[0] > 0
    for i in range(pos.shape[0]):
        row = 0 if shared else i
        kp, kd = params[row, 0], params[row, 1]
        j0, j1, j2 = params[row, 2], params[row, 3], params[row, 4]
        ij0, ij1, ij2 = params[row, 5], params[row, 6], params[row, 7]
        hover, tilt, max_thrust, mass = params[row, 8], params[row, 9], params[row, 10], params[row, 11]
        # The command as the vehicle applies it: tilt and thrust within its limits.
        c0 = max(min(commands[i, 0], tilt), -tilt)
        c1 = max(min(commands[i, 1], tilt), -tilt)
        c2 = commands[i, 2]
        thrust = min(max(commands[i, 3], 0.0), max_thrust)
        a = thrust * (dt / mass)  # T dt / m: the thrust's velocity change over one step [m/s]
        x, y, z = pos[i, 0], pos[i, 1], pos[i, 2]
        vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
        f, t, ps = euler[i, 0], euler[i, 1], euler[i, 2]
        p, q, r = rates[i, 0], rates[i, 1], rates[i, 2]
        # The sines and cosines of the angles, exact at the start of each call, then turned
        # with the angles step by step (``turned``).
        sf, cf, st, ct = math.sin(f), math.cos(f), math.sin(t), math.cos(t)
        sp, cp = math.sin(ps), math.cos(ps)
        for k in range(steps):
            # The onboard attitude loop: PD on the Euler angles, torques Gamma = J (kp e - kd Omega);
            # eq. (5d): J Omega' = -Omega x J Omega + Gamma, divided through by J.
            e0, e1, e2 = c0 - f, c1 - t, c2 - ps
            if e2 > math.pi or e2 < -math.pi:  # the yaw error the short way round; rarely taken
                e2 -= two_pi * round(e2 * inv_two_pi)
            jw0, jw1, jw2 = p * j0, q * j1, r * j2
            g0, g1, g2 = q * jw2 - r * jw1, r * jw0 - p * jw2, p * jw1 - q * jw0
            p += (e0 * kp - p * kd - g0 * ij0) * dt
            q += (e1 * kp - q * kd - g1 * ij1) * dt
            r += (e2 * kp - r * kd - g2 * ij2) * dt
            # Eq. (5c), written with Z-Y-X Euler angle rates.
            yz = sf * q + cf * r
            df, dtheta, dpsi = (p + yz * (st / ct)) * dt, (cf * q - sf * r) * dt, (yz / ct) * dt
            f, t, ps = f + df, t + dtheta, ps + dpsi
            sf, cf = turned(sf, cf, df, f)
            st, ct = turned(st, ct, dtheta, t)
            sp, cp = turned(sp, cp, dpsi, ps)
            # Eq. (5b): m v' = -m g i3 + R T b3, R b3 the third column of eq. (4); eq. (5a).
            cfst = cf * st
            d0, d1, d2 = (cfst * cp + sf * sp) * a, (cfst * sp - sf * cp) * a, cf * ct * a - g_dt
            if windy:
                d0, d1, d2 = d0 + winds[k, i, 0] * dt, d1 + winds[k, i, 1] * dt, d2 + winds[k, i, 2] * dt
            vx, vy, vz = vx + d0, vy + d1, vz + d2
            x, y, z = x + vx * dt, y + vy * dt, z + vz * dt
            # Ground contact: a vehicle cannot go below z = 0; resting on the ground it is level.
            if z <= 0.0:
                z, vx, vy, vz = 0.0, 0.0, 0.0, 0.0
                if thrust <= hover:
                    f = t = p = q = r = 0.0
                    sf, cf, st, ct = math.sin(f), math.cos(f), math.sin(t), math.cos(t)
        pos[i, 0], pos[i, 1], pos[i, 2] = x, y, z
        vel[i, 0], vel[i, 1], vel[i, 2] = vx, vy, vz
        euler[i, 0], euler[i, 1], euler[i, 2] = f, t, ps
        rates[i, 0], rates[i, 1], rates[i, 2] = p, q, r


@inlined
def outside(pos: Array, vel: Array, euler: Array, i: int, arena: tuple[float, float, float]) -> bool:
    """Whether vehicle ``i`` of ``pos``, ``vel``, ``euler`` (n, 3) is outside ``arena`` =
    (half-width [m], speed [m/s], angle [rad]): a coordinate, a velocity component or an
    Euler angle beyond +- its bound, or a state that is no number."""
    half_width, max_speed, max_angle = arena
    for a in range(3):
        inside = abs(pos[i, a]) <= half_width and abs(vel[i, a]) <= max_speed
        if not (inside and abs(euler[i, a]) <= max_angle):
            return True
    return False


class QuadrotorModel:
    """Eq. (5a)-(5d) with an onboard attitude loop, integrated by semi-implicit Euler."""

    def __init__(self, vehicle: VehicleParams | Sequence[VehicleParams] = MAMBO) -> None:
        """One profile for every vehicle, or one per vehicle (index id - 1: a mixed fleet)."""
        fleet = (vehicle,) if isinstance(vehicle, VehicleParams) else tuple(vehicle)
        if not fleet:
            raise ValueError("a mixed fleet needs a profile per vehicle, got none")
        self.vehicles = fleet
        """The profiles: one for all, or one per vehicle."""
        self.params = np.array(
            [
                [
                    v.attitude_bandwidth**2,
                    2.0 * v.attitude_damping * v.attitude_bandwidth,
                    v.jxx,
                    v.jyy,
                    v.jzz,
                    1.0 / v.jxx,
                    1.0 / v.jyy,
                    1.0 / v.jzz,
                    v.hover_thrust,
                    v.max_tilt,
                    v.max_thrust,
                    v.mass,
                ]
                for v in fleet
            ]
        )
        """One row per profile, columns ``PARAMS``."""

    def hover_thrust(self, i: int) -> float:
        """The hover thrust m g of vehicle index ``i`` [N]."""
        return self.vehicles[0 if len(self.vehicles) == 1 else i].hover_thrust

    def advance(
        self, state: FleetState, commands: Array, dt: float, steps: int = 1, winds: Array | None = None
    ) -> None:
        """Advance ``state`` in place by ``steps`` steps of dt [s] under ``commands`` (n, 4) =
        U per vehicle, held over them; ``winds`` (steps, n, 3) [m/s^2] adds external
        forces per unit mass (wind), per step."""
        n = state.count
        if len(self.vehicles) > 1 and n != len(self.vehicles):
            raise ValueError(f"a fleet of {n} vehicles for {len(self.vehicles)} profiles")
        if commands.shape != (n, 4):
            raise ValueError(f"commands must be ({n}, 4), got {commands.shape}")
        if winds is not None and winds.shape != (steps, n, 3):
            raise ValueError(f"winds must be ({steps}, {n}, 3), got {winds.shape}")
        advance_fleet(
            state.pos,
            state.vel,
            state.euler,
            state.rates,
            np.ascontiguousarray(commands, dtype=np.float64),
            self.params,
            float(dt),
            int(steps),
            NO_WIND if winds is None else np.ascontiguousarray(winds, dtype=np.float64),
        )

    def step(
        self, state: FleetState, commands: Array, dt: float, accel_disturbance: Array | None = None
    ) -> None:
        """One step of dt [s]; ``accel_disturbance`` (n, 3) [m/s^2] external forces per unit mass."""
        self.advance(state, commands, dt, 1, None if accel_disturbance is None else accel_disturbance[None])
