"""LQR position control with integral action (Section III-B, eqs. (6)-(9)).

The gains are computed once with an LQR (core/lqr.py, pinned equal to
python-control's ``lqr`` by tests/test_lqr.py) on the translational model
linearised about hover, eq. (6): X = [x, y, z, vx, vy, vz] (world frame,
m and m/s), U = [phi, theta, psi, T] (rad, rad, rad, N deviation from m g),
augmented with the integral of the position error.  Pure code: the caller
passes dt and the states, the controller returns U.  The formulas are the scalar
kernels of core/control_kernels.py, which the simulator compiles.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

from uavswarm.core.constants import G, VehicleParams
from uavswarm.core.control_kernels import (
    bounded_error_xy,
    integrated,
    lagged_xy,
    lqr_command,
    observed_xy,
)
from uavswarm.core.lqr import Matrix, lqr
from uavswarm.core.types import Vec3
from uavswarm.core.vehicles import MAMBO

INTEGRAL_LIMIT = 2.0
"""Bound on each integral state of eq. (9) [m s], so that a long obstruction cannot wind it up."""
INTEGRAL_LEAK = 0.5
"""Time constant with which the integral decays while it does not integrate [s]."""


@dataclass(frozen=True, slots=True)
class ObserverParams:
    """The horizontal acceleration-disturbance observer of ``DisturbanceObserver``.

    Not in the paper: eq. (9)'s integral action removes a constant push, but a
    gust of 1-3 s is over before the integral has grown, and it moves the vehicle
    several centimetres off its reference.
    """

    time_constant: float = 0.05
    """Low-pass time constant of the estimate [s]: shorter follows gusts more
    closely, longer passes less measurement noise.  Measured on one hovering Mambo
    (tests/test_observer.py's harness), a 2 s 1 - cos gust of 0.3 m/s^2 moves it
    9.1 mm at 0.1 s, 6.7 mm at 0.05 s, 5.7 mm at 0.03 s (29 mm without the
    observer); with velocity noise of 3 cm/s (1 sigma) its hover error is 3.2, 4.1
    and 8.0 mm RMS (2.6 mm without), and at 1 cm/s 1.1 mm for all three."""
    attitude_lag: float = 0.08
    """Time constant of the first-order model of the onboard attitude loop [s]
    (2 zeta / omega_n of its PD loop, VehicleParams.attitude_damping/_bandwidth)."""
    limit: float = 1.5
    """Bound on each axis of the estimate [m/s^2]."""

    def __post_init__(self) -> None:
        for name in ("time_constant", "attitude_lag", "limit"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"ObserverParams.{name} must be positive and finite, got {v}")


def linear_model(vehicle: VehicleParams = MAMBO) -> tuple[Matrix, Matrix]:
    """A (6x6) and B (6x4) of eq. (6) as lists of rows; B_lin rows give eq. (7)."""
    a = [[0.0] * 6 for _ in range(6)]
    for i in range(3):
        a[i][3 + i] = 1.0
    b = [[0.0] * 4 for _ in range(6)]
    b[3][1] = G  # x'' = theta g
    b[4][0] = -G  # y'' = -phi g
    b[5][3] = 1.0 / vehicle.mass  # z'' = T / m
    return a, b


@dataclass(frozen=True, slots=True)
class LqrWeights:
    """Diagonal LQR weights.

    ``q`` weighs [x, y, z, vx, vy, vz, ix, iy, iz] (m, m/s, m s); ``r`` weighs the
    inputs [phi, theta, psi, T] (rad, rad, rad, N).  The defaults were tuned in
    simulation of the nonlinear model for a ~1.5 s position response without
    saturating the 20 degree tilt limit on a 1 m step.
    """

    q: tuple[float, ...] = (6.0, 6.0, 10.0, 2.5, 2.5, 3.0, 10.0, 10.0, 3.0)
    r: tuple[float, ...] = (40.0, 40.0, 1.0, 4000.0)

    def __post_init__(self) -> None:
        if len(self.q) != 9:
            raise ValueError(f"LQR q needs 9 diagonal entries, got {len(self.q)}")
        if len(self.r) != 4:
            raise ValueError(f"LQR r needs 4 diagonal entries, got {len(self.r)}")
        if any(not (math.isfinite(v) and v >= 0.0) for v in self.q):
            raise ValueError(f"LQR q entries must be finite and >= 0, got {self.q}")
        if any(not (math.isfinite(v) and v > 0.0) for v in self.r):
            raise ValueError(f"LQR r entries must be finite and > 0, got {self.r}")


@dataclass(frozen=True)
class LqrGains:
    """K of eq. (9) split by role: U = U_eq - K_x (X - X_ref) - K_i z, z' = xi - xi_ref.

    Rows of plain floats: the agent imports no numpy (core/lqr.py)."""

    k_state: tuple[tuple[float, ...], ...]
    """4x6 gain on the state error [K_P K_D] of eq. (9)."""
    k_int: tuple[tuple[float, ...], ...]
    """4x3 gain on the integral of the position error, K_I of eq. (9)."""
    a_aug: tuple[tuple[float, ...], ...]
    """The 9x9 augmented A the gains were designed on (for ``closed_loop_poles``)."""
    b_aug: tuple[tuple[float, ...], ...]
    """The 9x4 augmented B."""
    flat: tuple[float, ...] = field(init=False, repr=False, compare=False)
    """[K_x K_I] row-major, rows of ``GAIN_ROW`` (``lqr_command``'s gains), made once here:
    every control tick reads it.  A field, not a cached property: in the agent's compiled
    build (agent/native.py) a class has no ``__dict__`` to cache in, and a cached property
    there is made again at each read."""

    def __post_init__(self) -> None:
        flat = tuple(v for ks, ki in zip(self.k_state, self.k_int, strict=True) for v in (*ks, *ki))
        object.__setattr__(self, "flat", flat)

    def closed_loop_poles(self) -> list[complex]:
        """Eigenvalues of A_aug - B_aug K (numpy, imported here: analysis, not the agent's loop)."""
        import numpy as np

        k = np.hstack([np.asarray(self.k_state), np.asarray(self.k_int)])
        return [complex(v) for v in np.linalg.eigvals(np.asarray(self.a_aug) - np.asarray(self.b_aug) @ k)]


@functools.lru_cache(maxsize=32)
def design_lqr(weights: LqrWeights = LqrWeights(), vehicle: VehicleParams = MAMBO) -> LqrGains:
    """LQR gains with integral action on the linearised model (6) (as control.lqr gives them).

    Kept per weights and vehicle (both frozen, the gains too): the simulator asks for the
    same gains for every cell of a study, and solving the Riccati equation takes a few
    milliseconds."""
    a, b = linear_model(vehicle)
    # Augmented with the integral of the position error: z' = [I 0] X.
    a_aug = [row + [0.0] * 3 for row in a] + [[1.0 if j == i else 0.0 for j in range(9)] for i in range(3)]
    b_aug = [list(row) for row in b] + [[0.0] * 4 for _ in range(3)]
    q = [[weights.q[i] if i == j else 0.0 for j in range(9)] for i in range(9)]
    r = [[weights.r[i] if i == j else 0.0 for j in range(4)] for i in range(4)]
    k, _s = lqr(a_aug, b_aug, q, r)
    return LqrGains(
        k_state=tuple(tuple(row[:6]) for row in k),
        k_int=tuple(tuple(row[6:]) for row in k),
        a_aug=tuple(tuple(row) for row in a_aug),
        b_aug=tuple(tuple(row) for row in b_aug),
    )


@dataclass
class DisturbanceObserver:
    """Estimate of the horizontal acceleration the commands do not explain [m/s^2, world x-y].

    d_hat follows, through a first-order low-pass of ``time_constant``, the measured
    acceleration (the difference of two measured velocities over their time
    difference) less the acceleration the last commands give: eq. (7)'s
    x'' = g theta, y'' = -g phi (with tan, as the thrust is raised by 1 / cos to
    hold the altitude) through a first-order model of the attitude loop.  The
    position controller subtracts d_hat from its commanded acceleration
    (disturbance feedforward).  Because the repulsion of eq. (22) is part of the
    command, it is not mistaken for a disturbance.  Pure code, plain floats.
    """

    params: ObserverParams = ObserverParams()
    estimate: tuple[float, float] = (0.0, 0.0)
    _applied: tuple[float, float] = (0.0, 0.0)
    """The attitude-lag model's horizontal acceleration [m/s^2]."""
    _last: tuple[float, float, float] | None = None
    """(time [s], vx, vy) of the last measurement used."""

    def reset(self) -> None:
        self.estimate = (0.0, 0.0)
        self._applied = (0.0, 0.0)
        self._last = None

    def observe(self, t: float, vel_x: float, vel_y: float) -> tuple[float, float]:
        """Update from a measured velocity [m/s] at time ``t`` [s]; returns the estimate.

        A measurement no newer than the last one changes nothing.
        """
        last = self._last
        if last is not None and t <= last[0]:
            return self.estimate
        self._last = (t, vel_x, vel_y)
        if last is None:
            return self.estimate
        p = self.params
        self.estimate = observed_xy(
            *self.estimate,
            *self._applied,
            vel_x,
            vel_y,
            last[1],
            last[2],
            t - last[0],
            p.time_constant,
            p.limit,
        )
        return self.estimate

    def command(self, roll: float, pitch: float, dt: float) -> None:
        """Record the attitude just commanded [rad], held for dt [s]."""
        self._applied = lagged_xy(*self._applied, roll, pitch, dt, self.params.attitude_lag)


@dataclass
class PositionController:
    """Eq. (9) with saturation and anti-windup, one vehicle.

    ``update`` takes the measured and reference state and the elapsed time dt [s]
    and returns U = [phi, theta, psi, T] (rad, rad, rad, N, absolute thrust)
    before the repulsive term of eq. (22) is added by the caller.
    """

    gains: LqrGains
    vehicle: VehicleParams = MAMBO
    integral_limit: float = INTEGRAL_LIMIT
    """Bound on each integral state [m s], so that a long obstruction cannot wind it up."""
    observer: DisturbanceObserver | None = None
    """Gust rejection: its estimate is fed forward (None: eq. (9) alone, as in the paper)."""
    _integral: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def reset(self) -> None:
        self._integral = [0.0, 0.0, 0.0]
        if self.observer is not None:
            self.observer.reset()

    def update(
        self,
        pos: Vec3,
        vel: Vec3,
        ref_pos: Vec3,
        ref_vel: Vec3,
        dt: float,
        repulsion: tuple[float, float, float] = (0.0, 0.0, 0.0),
        integrate: bool = True,
        max_error_xy: float | None = None,
        measured_at: float | None = None,
    ) -> tuple[float, float, float, float]:
        """U = U_eq + K(X_ref - X) - K_I z, plus eq. (22), saturated.

        ``measured_at`` [s] is the time of the measurement ``vel``: with an
        ``observer``, a newer one updates its estimate, which is subtracted from the
        commanded horizontal acceleration like a repulsion (eq. (22)); None while
        on the ground, where the contact forces are no wind (the estimate is reset).

        ``max_error_xy`` bounds the horizontal position error the gains see [m].
        ``repulsion`` is the repulsive force F_rep_i of eq. (21) [m/s^2]. Its x-y
        part enters as [-F_y/g, F_x/g, 0, 0] on the attitude commands, eq. (22).
        Its z part, which eq. (22) drops because the paper's robots share one
        altitude, is added to the thrust as m F_z: it keeps a robot taking off or
        landing from flying into one above or below it.
        """
        ex, ey, ez = pos[0] - ref_pos[0], pos[1] - ref_pos[1], pos[2] - ref_pos[2]
        z = self._integral
        lim = self.integral_limit
        # On the true error; the gains below see its x-y part bounded.
        z[0] = integrated(z[0], ex, dt, integrate, lim, INTEGRAL_LEAK)
        z[1] = integrated(z[1], ey, dt, integrate, lim, INTEGRAL_LEAK)
        z[2] = integrated(z[2], ez, dt, integrate, lim, INTEGRAL_LEAK)
        bx, by = bounded_error_xy(ex, ey, math.inf if max_error_xy is None else max_error_xy)
        fx, fy = repulsion[0], repulsion[1]
        obs = self.observer
        if obs is not None:
            if measured_at is None:
                obs.reset()
            else:
                dx, dy = obs.observe(measured_at, vel[0], vel[1])
                fx, fy = fx - dx, fy - dy
        v = self.vehicle
        roll, pitch, thrust = lqr_command(
            self.gains.flat,
            bx,
            by,
            ez,
            vel[0] - ref_vel[0],
            vel[1] - ref_vel[1],
            vel[2] - ref_vel[2],
            z[0],
            z[1],
            z[2],
            fx,
            fy,
            repulsion[2],
            v.mass,
            v.hover_thrust,
            v.max_tilt,
            v.max_thrust,
        )
        if obs is not None and measured_at is not None:
            obs.command(roll, pitch, dt)
        return roll, pitch, 0.0, thrust


FAULT_DESCENT_SPEED = 0.3
"""Descent speed of ``FaultDescent`` [m/s]."""


@dataclass
class FaultDescent:
    """A descent that does not need the vehicle's mass: PI control of the vertical speed.

    When the vehicle does not fly as its profile says (it climbs away from its
    reference: lighter or stronger than believed), the hover thrust m g of eq. (9)
    is wrong and so is every thrust the LQR computes.  This descent starts from the
    last thrust commanded and integrates the vertical speed error, so the thrust
    settles wherever the true weight needs it for a steady descent at ``speed``:
    T' = -k_i (v_z + speed), T = T_int - k_p (v_z + speed).  The gains are per
    kilogram of the assumed mass, so that the loop m_true v_z'' = -k_i e - k_p e'
    stays stable whatever the true mass (its damping 0.45 / sqrt(m_true / m)).
    """

    thrust: float
    """The integral state: the thrust of a steady descent, once found [N]."""
    mass: float
    """The mass the agent believed [kg]."""
    speed: float = FAULT_DESCENT_SPEED
    kp: float = 1.6
    """Proportional gain per kilogram of assumed mass [N/(m/s)/kg]."""
    ki: float = 3.2
    """Integral gain per kilogram of assumed mass [N/(m/s)/(s kg)]."""

    def update(self, vel_z: float, dt: float, max_thrust: float) -> float:
        """The vertical thrust [N] for measured vertical speed ``vel_z`` [m/s, z up] over dt [s]."""
        err = vel_z + self.speed
        self.thrust = min(max_thrust, max(0.0, self.thrust - self.ki * self.mass * err * dt))
        return min(max_thrust, max(0.0, self.thrust - self.kp * self.mass * err))
