"""Nonlinear quadrotor dynamics, eqs. (4)-(5), vectorised over vehicles.

Each vehicle is a 6-DoF rigid body: position xi and velocity v [m, m/s, world
frame, z up], Z-Y-X Euler angles eta = [phi, theta, psi] [rad] and body rates
Omega = [p, q, r] [rad/s].  The input is the paper's U = [phi, theta, psi, T]
(commanded angles [rad] and total thrust [N]); the paper assumes the inner loops,
so an onboard attitude loop (PD on the Euler angles, bandwidth and damping from
``VehicleParams``) turns the commanded angles into torques Gamma.  The ground is
the plane z = 0.  Pure code: ``step`` takes dt and returns nothing but the new state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from uavswarm.core.constants import MAMBO, G, VehicleParams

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


class QuadrotorModel:
    """Eq. (5a)-(5d) with an onboard attitude loop, integrated by semi-implicit Euler."""

    def __init__(self, vehicle: VehicleParams = MAMBO) -> None:
        self.vehicle = vehicle
        self._j = np.array([vehicle.jxx, vehicle.jyy, vehicle.jzz])
        wn, zeta = vehicle.attitude_bandwidth, vehicle.attitude_damping
        self._kp = wn * wn
        self._kd = 2.0 * zeta * wn

    def step(
        self, state: FleetState, commands: Array, dt: float, accel_disturbance: Array | None = None
    ) -> None:
        """Advance ``state`` in place by dt [s] under ``commands`` (n, 4) = U per vehicle.

        ``accel_disturbance`` (n, 3) [m/s^2] adds external forces per unit mass (wind).
        """
        v = self.vehicle
        tilt = v.max_tilt
        # Small arrays: plain ufuncs with out= beat np.clip/np.cross by several times.
        cmd_att = commands[:, 0:3].copy()
        np.minimum(cmd_att[:, 0:2], tilt, out=cmd_att[:, 0:2])
        np.maximum(cmd_att[:, 0:2], -tilt, out=cmd_att[:, 0:2])
        thrust = np.minimum(np.maximum(commands[:, 3], 0.0), v.max_thrust)

        # Onboard attitude loop: PD on the Euler angles, torques Gamma = J (kp e - kd Omega).
        att_err = cmd_att - state.euler
        yaw_err = att_err[:, 2]
        yaw_err -= 2.0 * np.pi * np.round(yaw_err / (2.0 * np.pi))
        torque = self._j * (self._kp * att_err - self._kd * state.rates)
        w = state.rates
        jw = w * self._j
        # Eq. (5d): J Omega' = -Omega x J Omega + Gamma.
        gyro = np.empty_like(w)
        gyro[:, 0] = w[:, 1] * jw[:, 2] - w[:, 2] * jw[:, 1]
        gyro[:, 1] = w[:, 2] * jw[:, 0] - w[:, 0] * jw[:, 2]
        gyro[:, 2] = w[:, 0] * jw[:, 1] - w[:, 1] * jw[:, 0]
        w += dt * (torque - gyro) / self._j

        # Eq. (5c) written with Z-Y-X Euler angle rates.
        phi, theta = state.euler[:, 0], state.euler[:, 1]
        p, q, r = w[:, 0], w[:, 1], w[:, 2]
        sf, cf = np.sin(phi), np.cos(phi)
        ct = np.cos(theta)
        tt = np.tan(theta)
        state.euler[:, 0] += dt * (p + sf * tt * q + cf * tt * r)
        state.euler[:, 1] += dt * (cf * q - sf * r)
        state.euler[:, 2] += dt * (sf / ct * q + cf / ct * r)

        # Eq. (5b): m v' = -m g i3 + R T b3, with R b3 the third column of eq. (4).
        phi, theta, psi = state.euler[:, 0], state.euler[:, 1], state.euler[:, 2]
        sf, cf = np.sin(phi), np.cos(phi)
        st, ct = np.sin(theta), np.cos(theta)
        sp, cp = np.sin(psi), np.cos(psi)
        a = thrust / v.mass
        accel = np.empty_like(state.vel)
        accel[:, 0] = (cf * st * cp + sf * sp) * a
        accel[:, 1] = (cf * st * sp - sf * cp) * a
        accel[:, 2] = cf * ct * a - G
        if accel_disturbance is not None:
            accel += accel_disturbance
        state.vel += dt * accel
        # Eq. (5a).
        state.pos += dt * state.vel

        # Ground contact: a vehicle cannot go below z = 0; resting on the ground it is level.
        grounded = state.pos[:, 2] <= 0.0
        if np.any(grounded):
            state.pos[grounded, 2] = 0.0
            state.vel[grounded] = 0.0
            resting = grounded & (thrust <= v.hover_thrust)
            state.euler[resting, 0:2] = 0.0
            state.rates[resting] = 0.0
