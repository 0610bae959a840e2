"""The position loop's formulas as scalar kernels: eq. (9) with integral action and its
bounds, the repulsion's entry into the commands, eq. (22), and the gust observer.

Plain functions of floats, bools and a flat sequence of gains, in the subset numba
compiles in nopython mode.  core/position_control.py's ``PositionController`` and
``DisturbanceObserver`` call them for the agent (as Python), and the simulator compiles
them (sim/kernels.py).  Positions in m, velocities in m/s, accelerations in m/s^2,
angles in rad, thrust in N, times in s.
"""

from __future__ import annotations

import math

from uavswarm.core.constants import G
from uavswarm.core.formation import reference_tangent, reference_xy, wrap
from uavswarm.core.kerneltypes import Floats

GAIN_ROW = 9
"""A row of the flat gains ``LqrGains.flat``: K_x's six entries, then K_I's three."""


def lqr_command(
    k: Floats,
    e0: float,
    e1: float,
    e2: float,
    e3: float,
    e4: float,
    e5: float,
    z0: float,
    z1: float,
    z2: float,
    fx: float,
    fy: float,
    fz: float,
    mass: float,
    hover: float,
    tilt: float,
    max_thrust: float,
) -> tuple[float, float, float]:
    """U = U_eq - K_x e - K_I z of eq. (9) plus eq. (22), saturated: (roll, pitch, thrust).

    ``k`` the gains, row-major in rows of ``GAIN_ROW`` (``LqrGains.flat``); e the state
    error [pos - ref, vel - ref_vel] (its x-y part as bounded); z the integral [m s];
    f the acceleration fed forward [m/s^2] (repulsion less the observed disturbance).
    Its x-y part enters as [-f_y/g, f_x/g] on the attitude, eq. (22); its z part, which
    eq. (22) drops because the paper's robots share one altitude, as m f_z on the thrust.
    Tilting loses vertical thrust: it is divided by cos to keep the altitude.  A kernel.
    """
    # Rows 0, 1 and 3 of [K_x K_I] [e z] (row 2, yaw, is not commanded), written out: a
    # function per row costs the agent more than the products.
    u0 = -(
        k[0] * e0 + k[1] * e1 + k[2] * e2 + k[3] * e3 + k[4] * e4 + k[5] * e5
        + k[6] * z0 + k[7] * z1 + k[8] * z2
    )  # fmt: skip
    u1 = -(
        k[9] * e0 + k[10] * e1 + k[11] * e2 + k[12] * e3 + k[13] * e4 + k[14] * e5
        + k[15] * z0 + k[16] * z1 + k[17] * z2
    )  # fmt: skip
    u3 = -(
        k[27] * e0 + k[28] * e1 + k[29] * e2 + k[30] * e3 + k[31] * e4 + k[32] * e5
        + k[33] * z0 + k[34] * z1 + k[35] * z2
    )  # fmt: skip
    u0 += -fy / G
    u1 += fx / G
    u3 += mass * fz
    roll = min(tilt, max(-tilt, u0))
    pitch = min(tilt, max(-tilt, u1))
    thrust = (hover + u3) / max(0.5, math.cos(roll) * math.cos(pitch))
    return roll, pitch, min(max_thrust, max(0.0, thrust))


def norm_xy(x: float, y: float) -> float:
    """sqrt(x^2 + y^2): a horizontal distance [m] or speed [m/s].  A kernel (not math.hypot,
    whose last bit differs between Python and numba)."""
    return math.sqrt(x * x + y * y)


def integrated(z: float, e: float, dt: float, integrate: bool, limit: float, leak: float) -> float:
    """One integral state z of eq. (9) [m s] after dt [s] of the position error e [m]: within
    +-``limit`` while it integrates; else it bleeds off with time constant ``leak`` [s]
    instead of freezing (a frozen, saturated integral would outpull the bounded error and
    fly the vehicle away from its reference).  A kernel."""
    if integrate:
        return min(limit, max(-limit, z + e * dt))
    if dt > 0.0:
        return z * math.exp(-dt / leak)
    return z


def integrates(ex: float, ey: float, ez: float, within: float) -> bool:
    """Whether the integral action runs: the position error (ex, ey, ez) [m] is shorter
    than ``within`` [m].  A kernel."""
    return math.sqrt(ex * ex + ey * ey + ez * ez) < within


def bounded_error_xy(ex: float, ey: float, max_error: float) -> tuple[float, float]:
    """The horizontal position error the gains see [m]: a reference far away is followed at
    a bounded speed, seen at most ``max_error`` away (inf: as it is).  A kernel."""
    e = norm_xy(ex, ey)
    if e > max_error:
        s = max_error / e
        return ex * s, ey * s
    return ex, ey


def observed_xy(
    est_x: float,
    est_y: float,
    applied_x: float,
    applied_y: float,
    vel_x: float,
    vel_y: float,
    last_x: float,
    last_y: float,
    h: float,
    time_constant: float,
    limit: float,
) -> tuple[float, float]:
    """The observer's new estimate [m/s^2] from two measured velocities h [s] apart: the
    measured acceleration less the attitude-lag model's ``applied``, through a first-order
    low-pass of ``time_constant`` [s], each axis within +-``limit``.  A kernel."""
    keep = math.exp(-h / time_constant)
    rx = (vel_x - last_x) / h - applied_x
    ry = (vel_y - last_y) / h - applied_y
    return (
        min(limit, max(-limit, rx + (est_x - rx) * keep)),
        min(limit, max(-limit, ry + (est_y - ry) * keep)),
    )


def lagged_xy(
    applied_x: float, applied_y: float, roll: float, pitch: float, dt: float, lag: float
) -> tuple[float, float]:
    """The attitude-lag model's horizontal acceleration [m/s^2] after the attitude (roll,
    pitch) [rad] is held for dt [s]: eq. (7)'s x'' = g theta, y'' = -g phi (with tan, the
    thrust being raised by 1 / cos) through a first order of time constant ``lag`` [s].
    A kernel."""
    if dt <= 0.0:
        return applied_x, applied_y
    keep = math.exp(-dt / lag)
    ax, ay = G * math.tan(pitch), -G * math.tan(roll)
    return ax + (applied_x - ax) * keep, ay + (applied_y - ay) * keep


def ramped(value: float, target: float, step: float) -> float:
    """``value`` moved toward ``target`` by at most ``step`` (the altitude reference [m] at a
    bounded vertical speed).  A kernel."""
    return value + max(-step, min(step, target - value))


MAX_PHASE_RATE = 1.0e3
"""The fastest a virtual phase moves [rad/s], whatever the law says: far beyond any rate
a formation needs, and the bound of the wire's ``phase_rate``."""


def bounded_phase_step(phase: float, rate: float, limit: float, dt: float) -> tuple[float, float]:
    """The virtual phase [rad] after dt [s] at ``rate`` [rad/s] bounded to +-``limit`` (inf:
    unbounded) and +-MAX_PHASE_RATE, wrapped to (-pi, pi], and the rate applied.  A rate
    that is not a number (a law's fault) moves the phase not at all: min and max would
    make it the bound.  A kernel."""
    if math.isnan(rate):
        rate = 0.0
    bound = min(limit, MAX_PHASE_RATE)
    applied = max(-bound, min(bound, rate))
    return wrap(phase + dt * applied), applied


REFERENCE_LEAD = 0.5
"""How far a reference may run ahead of its robot along the shape before it waits
(``waiting_rate``) [m].  A robot whose reference is less than rho_comm - lambda ahead of
it still hears a neighbour ahead of its phase (1 m with lambda = 1 m and rho_comm = 2 m;
the reference stops at twice this lead).  Measured in the in-process simulator
(docs/formation-laws.md): a circle of N = 64 at lambda = 1 m settles in every flight
at 0.3-0.5 m, and in 2 of 8 at 1 m; at 0.3 m the paper's scenario with N = 6 took
15.2 s instead of 13.4 s to form its sector."""


def waiting_rate(
    rate: float,
    shape: int,
    radius: float,
    alpha: float,
    tx: float,
    ty: float,
    phase: float,
    fixed_phase: float,
    px: float,
    py: float,
    lead: float,
) -> float:
    """The phase rate [rad/s] with the reference waiting for its robot at (px, py) [m].

    The reference of ``phase`` moves along its shape (``reference_xy``) in the direction
    of ``rate``; ``ahead`` is how far it is ahead of the robot along that direction [m],
    the robot's error projected on the shape's tangent.  Up to ``lead`` ahead the rate is
    as given; beyond, it shrinks linearly to zero at twice ``lead``, so the reference
    waits for a robot that lags it instead of running on (inf: never).  A rate that
    brings the reference back toward the robot is never changed.  This is the
    path-following coordination's virtual target that slows for its vehicle: a robot
    whose reference got more than the radio's range ahead of it would hear its
    neighbours on one side only, and the ring laws would hold its phase rate at the
    bound, the reference lapping the ring at the robot's own speed.  A kernel.
    """
    if rate == 0.0 or not math.isfinite(lead):
        return rate
    sx, sy = reference_tangent(shape, alpha, phase, fixed_phase)
    if rate < 0.0:
        sx, sy = -sx, -sy
    rx, ry = reference_xy(shape, radius, alpha, tx, ty, phase, fixed_phase)
    ahead = (rx - px) * sx + (ry - py) * sy
    if ahead <= lead:
        return rate
    return rate * max(0.0, 2.0 - ahead / lead)
