"""Physical constants and the paper's default parameters.

Every quantity carries its unit in the name or the comment.  Frames: world frame
is ENU-like, x and y horizontal, z up, metres; ids are 1-based as in the paper.
"""

from __future__ import annotations

from dataclasses import dataclass

G: float = 9.81
"""Gravitational acceleration [m/s^2]."""


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """Rigid-body parameters of one quadrotor (Parrot Mambo defaults).

    The inertia values are those of MathWorks' Mambo minidrone model.
    """

    mass: float = 0.063
    """Total mass m [kg]."""
    jxx: float = 5.82857e-5
    """Moment of inertia about body x [kg m^2]."""
    jyy: float = 7.16914e-5
    """Moment of inertia about body y [kg m^2]."""
    jzz: float = 1.0e-4
    """Moment of inertia about body z [kg m^2]."""
    max_thrust: float = 2.0 * 0.063 * G
    """Largest total thrust the rotors can give [N] (about 2x the weight)."""
    max_tilt: float = 0.35
    """Largest roll or pitch the autopilot accepts [rad] (20 degrees)."""
    attitude_bandwidth: float = 20.0
    """Natural frequency of the simulated onboard attitude loop [rad/s]."""
    attitude_damping: float = 0.8
    """Damping ratio of the simulated onboard attitude loop [-]."""

    def __post_init__(self) -> None:
        for name in ("mass", "jxx", "jyy", "jzz", "max_thrust", "max_tilt"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"VehicleParams.{name} must be positive, got {getattr(self, name)}")
        if self.max_thrust <= self.mass * G:
            raise ValueError(
                f"VehicleParams.max_thrust={self.max_thrust} N cannot lift the weight {self.mass * G:.4f} N"
            )

    @property
    def hover_thrust(self) -> float:
        """Thrust of the hover equilibrium U_eq = [0, 0, 0, m g] [N]."""
        return self.mass * G


MAMBO = VehicleParams()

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
