"""The agent's configuration: its law, its position loop's weights and bounds, its
repulsion, the vehicle it believes it flies; checked when made."""

from __future__ import annotations

import math
from dataclasses import dataclass

from uavswarm.core.constants import VehicleParams
from uavswarm.core.control_kernels import REFERENCE_LEAD
from uavswarm.core.lawapi import FormationLaw
from uavswarm.core.laws import PhaseLaw
from uavswarm.core.position_control import LqrWeights, ObserverParams
from uavswarm.core.repulsion import RepulsionParams
from uavswarm.core.vehicles import MAMBO


@dataclass(frozen=True, slots=True)
class AgentConfig:
    id: int
    law: FormationLaw = PhaseLaw()
    lqr: LqrWeights = LqrWeights()
    repulsion: RepulsionParams = RepulsionParams()
    takeoff_altitude: float = 0.8
    """Hover altitude before the first formation command [m]."""
    vertical_speed: float = 0.5
    """Speed of the altitude reference during take-off, altitude changes and landing [m/s]."""
    integrate_within: float = 0.4
    """The integral action of eq. (9) runs only while |position error| < this [m]."""
    max_tracking_error: float | None = 0.2
    """The LQR sees a horizontal reference at most this far away [m], so a robot far
    from its slot flies to it at a bounded speed (about 0.5 m/s); None: unbounded.  Finite
    and positive: the bound divides the error (core/control_kernels.py ``bounded_error_xy``)."""
    reference_lead: float | None = REFERENCE_LEAD
    """The reference waits for a robot it is more than this far ahead of along its shape
    (``waiting_rate``) [m], so that a robot lagging its reference still hears neighbours
    on both sides of its phase; None: it never waits."""
    observer: ObserverParams | None = ObserverParams()
    """Gust rejection: the horizontal acceleration-disturbance observer whose estimate
    the position loop feeds forward (core/position_control.py); None: eq. (9) alone."""
    vehicle: VehicleParams = MAMBO
    """The vehicle the agent believes it flies: its LQR is designed for it, eq. (6)."""
    max_altitude_excess: float | None = 0.5
    """Airborne more than this above its altitude reference, the vehicle does not fly as
    its profile says (lighter or stronger): a fault, and it descends (``FaultDescent``)
    and stays landed [m]; None: no bound."""

    def __post_init__(self) -> None:
        if self.id < 1:
            raise ValueError(f"agent id must be >= 1, got {self.id}")
        if not (0.1 <= self.takeoff_altitude <= 50.0):
            raise ValueError(f"take-off altitude must be in [0.1, 50] m, got {self.takeoff_altitude}")
        if not self.vertical_speed > 0.0:
            raise ValueError(f"vertical speed must be positive, got {self.vertical_speed}")
        if self.max_altitude_excess is not None and not (
            math.isfinite(self.max_altitude_excess) and self.max_altitude_excess > 0.0
        ):
            raise ValueError(f"max altitude excess must be positive, got {self.max_altitude_excess}")
        if self.max_tracking_error is not None and not (
            math.isfinite(self.max_tracking_error) and self.max_tracking_error > 0.0
        ):
            raise ValueError(f"max tracking error must be a positive distance, got {self.max_tracking_error}")
        if self.reference_lead is not None and not (
            math.isfinite(self.reference_lead) and self.reference_lead > 0.0
        ):
            raise ValueError(f"reference lead must be positive, got {self.reference_lead}")

    @property
    def waiting_lead(self) -> float:
        """``reference_lead`` as ``waiting_rate`` takes it: infinite for never."""
        return math.inf if self.reference_lead is None else self.reference_lead
