"""Does the vehicle fly as the agent's profile says?  Two checks, pure.

The agent designs its LQR and its hover thrust for the vehicle profile it is given
(core/vehicles.py).  When the real vehicle is lighter or stronger, it climbs away
from its altitude reference; when it is heavier or weaker, it never leaves the
ground.  ``ProfileWatch`` sees both from the measurements alone: the first is a
fault after which the vehicle descends (``FaultDescent``) and stays landed, the
second is reported and cleared once the vehicle lifts off.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Protocol

from uavswarm.core.constants import VehicleParams
from uavswarm.core.position_control import FaultDescent
from uavswarm.core.types import Vec3

Input = tuple[float, float, float, float]
"""U = [phi, theta, psi, T]."""

LOG = logging.getLogger("agent")

DESCENDING = 0.05
"""A vehicle coming down faster than this [m/s] is not climbing away, however far above
its reference it is: a landing's reference runs ahead of the vehicle, down to below
the ground."""
TAKEOFF_TIMEOUT = 5.0
"""A vehicle still on the ground this long after its take-off began is reported: its
thrust limit or weight is not what the agent's profile says [s]."""


class Measured(Protocol):
    """What the watch reads of a measurement (agent/controller.py's ``Measurement``)."""

    @property
    def pos(self) -> Vec3: ...
    @property
    def vel(self) -> Vec3: ...
    @property
    def airborne(self) -> bool: ...


@dataclass
class ProfileWatch:
    vehicle: VehicleParams
    max_altitude_excess: float | None
    """Airborne more than this above its altitude reference, the vehicle is lighter or
    stronger than its profile [m]; None: no bound."""
    fault: str | None = None
    """Why the vehicle does not fly as the profile says, or None."""
    descent: FaultDescent | None = None
    """The descent after an altitude fault (latched until the process ends)."""
    _takeoff_since: float | None = None
    _last_thrust: float = 0.0

    def climbs_away(self, m: Measured, ref: Vec3) -> bool:
        """True at the tick the altitude bound is first crossed while the vehicle is not coming
        down (the descent then begins)."""
        bound = self.max_altitude_excess
        if (
            self.descent is not None
            or bound is None
            or not m.airborne
            or m.pos[2] - ref[2] <= bound
            or m.vel[2] < -DESCENDING
        ):
            return False
        v = self.vehicle
        self.fault = (
            f"altitude {m.pos[2]:.2f} m is {m.pos[2] - ref[2]:.2f} m above its reference {ref[2]:.2f} m "
            f"(bound {bound} m): the vehicle is lighter or stronger than profile {v.name} "
            f"({v.mass} kg) says; descending and staying landed"
        )
        LOG.error("%s", self.fault)
        self.descent = FaultDescent(thrust=self._last_thrust, mass=v.mass)
        return True

    def lift_off(self, now: float, m: Measured, taking_off: bool) -> None:
        """Report a take-off that does not leave the ground (cleared once it does)."""
        if not taking_off or m.airborne:
            self._takeoff_since = None
            if self.descent is None:
                self.fault = None
            return
        if self._takeoff_since is None:
            self._takeoff_since = now
        elif self.descent is None and now - self._takeoff_since > TAKEOFF_TIMEOUT:
            v = self.vehicle
            self.fault = (
                f"still on the ground {now - self._takeoff_since:.0f} s after take-off began: the vehicle "
                f"is heavier or weaker than profile {v.name} ({v.mass} kg, at most {v.max_thrust:.3f} N) says"
            )

    def thrust(self, u: Input, vel_z: float, dt: float) -> Input:
        """The input to send: ``u`` itself, or during the fault descent ``u`` with the
        descent's thrust (tilt-compensated) in place of the LQR's."""
        if self.descent is not None:
            tilt = max(0.5, math.cos(u[0]) * math.cos(u[1]))
            thrust = self.descent.update(vel_z, dt, self.vehicle.max_thrust)
            u = (u[0], u[1], u[2], min(self.vehicle.max_thrust, thrust / tilt))
        self._last_thrust = u[3]
        return u
