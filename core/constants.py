"""Physical constants and the paper's default parameters.

Every quantity carries its unit in the name or the comment.  Frames: world frame
is ENU-like, x and y horizontal, z up, metres; ids are 1-based as in the paper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

G: float = 9.81
"""Gravitational acceleration [m/s^2]."""
MAX_POSITION: float = 1.0e3
"""The arena's half-width and height [m]: no vehicle, target or reference lies farther
along an axis (the wire refuses such a position, common/wire.py)."""
MAX_SPEED: float = 100.0
"""The fastest velocity component in the arena [m/s]."""
MAX_RADIUS: float = 100.0
"""The largest formation radius R [m] a command may give (the operator's flags and the
wire refuse a larger one)."""
MAX_ANGLE: float = 4 * math.pi
"""The largest |angle| [rad] (phases, Euler angles, a sector's or a line's alpha)."""
MIN_INERTIA: float = 1e-7
"""Smallest principal moment of inertia a profile may give [kg m^2]: a 27 g Crazyflie has
1.4e-5; the model divides by it."""
MAX_PROFILE_NAME = 64
"""The longest vehicle profile name [characters]: each agent's diagnostics carry it, and
the wire refuses a longer one (common/wire.py), so every observer would drop them."""
MIN_PHYSICS_RATE: float = 500.0
"""The slowest the world integrates the vehicles [Hz] (``uav-world --physics-rate``)."""
MAX_PHYSICS_RATE: float = 20000.0
"""The fastest [Hz]: 40 times the slowest, far past any accuracy the model has, while a
world of a few vehicles still keeps real time; a far higher rate only starves the loop."""
MAX_ATTITUDE_BANDWIDTH: float = MIN_PHYSICS_RATE / 5.0
"""Largest attitude-loop bandwidth a profile may give [rad/s]: a fifth of the slowest
physics rate, where its steps still resolve the loop (far above it the integration
diverges)."""


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """Rigid-body parameters of one quadrotor and of its simulated onboard attitude loop.

    The profiles shipped (Parrot Mambo, Crazyflie 2.1) and their sources are the
    TOML files of core/profiles/, read by core/vehicles.py.
    """

    name: str
    """The profile's name, as ``--vehicle`` takes it and the diagnostics show it."""
    mass: float
    """Total mass m [kg]."""
    jxx: float
    """Moment of inertia about body x [kg m^2]."""
    jyy: float
    """Moment of inertia about body y [kg m^2]."""
    jzz: float
    """Moment of inertia about body z [kg m^2]."""
    max_thrust: float
    """Largest total thrust the rotors can give [N]."""
    max_tilt: float
    """Largest roll or pitch the autopilot accepts [rad]."""
    attitude_bandwidth: float
    """Natural frequency of the simulated onboard attitude loop [rad/s]."""
    attitude_damping: float
    """Damping ratio of the simulated onboard attitude loop [-]."""

    def __post_init__(self) -> None:
        if not 1 <= len(self.name) <= MAX_PROFILE_NAME:
            raise ValueError(
                f"name {self.name!r} must be 1 to {MAX_PROFILE_NAME} characters, got {len(self.name)} "
                "(a file's name is its stem unless it sets name)"
            )
        for name in ("mass", "jxx", "jyy", "jzz", "max_thrust", "max_tilt", "attitude_bandwidth"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{self.name}: {name} must be positive and finite, got {v}")
        if min(self.jxx, self.jyy, self.jzz) < MIN_INERTIA:
            raise ValueError(
                f"{self.name}: jxx, jyy, jzz = {self.jxx}, {self.jyy}, {self.jzz} kg m^2: "
                f"each must be >= {MIN_INERTIA} kg m^2"
            )
        if self.attitude_bandwidth > MAX_ATTITUDE_BANDWIDTH:
            raise ValueError(
                f"{self.name}: attitude_bandwidth must be <= {MAX_ATTITUDE_BANDWIDTH} rad/s "
                f"(the world steps at {MIN_PHYSICS_RATE:g} Hz or more), got {self.attitude_bandwidth}"
            )
        if not (math.isfinite(self.attitude_damping) and 0.0 < self.attitude_damping <= 2.0):
            raise ValueError(f"{self.name}: attitude_damping must be in (0, 2], got {self.attitude_damping}")
        if self.max_tilt >= math.pi / 2:
            raise ValueError(f"{self.name}: max_tilt must be below pi/2 rad, got {self.max_tilt}")
        if self.max_thrust <= self.mass * G:
            raise ValueError(
                f"{self.name}: max_thrust = {self.max_thrust} N cannot lift the weight "
                f"m g = {self.mass * G:.4f} N of mass = {self.mass} kg"
            )
        if any(2.0 * j > self.jxx + self.jyy + self.jzz for j in (self.jxx, self.jyy, self.jzz)):
            raise ValueError(
                f"{self.name}: jxx, jyy, jzz = {self.jxx}, {self.jyy}, {self.jzz} kg m^2 break the "
                "triangle inequality of a rigid body's principal moments (each <= the sum of the others)"
            )

    @property
    def hover_thrust(self) -> float:
        """Thrust of the hover equilibrium U_eq = [0, 0, 0, m g] [N]."""
        return self.mass * G


RHO_COMM: float = 2.0
"""Communication range rho_comm, 2-D distance [m] (Section VI-A)."""
RHO_C: float = 0.16
"""Safe distance rho_c of Objective 3, eq. (3) [m] (Section VI-C)."""
RHO_0: float = 1.0
"""Influence distance rho_0 of the repulsive potential, eq. (18) [m]."""
PAPER_RADIUS: float = 0.8
"""Formation radius R used in all the paper's experiments [m]."""
CONTROL_RATE_HZ: float = 100.0
"""Control rate of the ground station in the paper [Hz] (Section VI-A)."""
