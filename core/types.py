"""The values the processes exchange, as the pure core computes with them.

Frozen ``msgspec.Struct`` classes and Enums with no knowledge of any encoding: the
controller, the world's simulation and the in-process simulator build and read these,
and common/messages.py maps them to and from the wire (docs/protocol.md).  They are
Structs, not frozen dataclasses, because every tick builds several: a frozen
dataclass's constructor sets each field through ``object.__setattr__`` (1.6-2.2 us
for an ``AgentState``), a frozen Struct's sets them in C (0.2-0.3 us; docs/codec.md).
Lengths in metres, times in seconds, angles in radians, forces in newtons; the world
frame has x and y horizontal and z up.  Vehicle and agent ids are integers >= 1.
"""

from __future__ import annotations

from enum import Enum

import msgspec

from uavswarm.core.formation import Formation

Vec3 = tuple[float, float, float]


class AgentMode(Enum):
    """The agent's mode machine: landed -> taking_off -> hovering -> in_formation -> landing."""

    LANDED = "landed"
    TAKING_OFF = "taking_off"
    HOVERING = "hovering"
    IN_FORMATION = "in_formation"
    LANDING = "landing"


class VehicleStatus(Enum):
    """Status of a simulated vehicle in the world's ground truth (public contract)."""

    LANDED = "landed"
    FLYING = "flying"
    LANDING = "landing"
    """The autopilot's own failsafe landing: no command for a while."""
    FAILED = "failed"


class FaultAction(Enum):
    FAIL = "fail"
    """The vehicle's radio goes silent and its autopilot lands it in place."""
    RECOVER = "recover"
    """The radio comes back; the vehicle waits, landed, for its agent."""


class FormationCommand(msgspec.Struct, frozen=True):
    """A formation command; the newest epoch wins."""

    epoch: int
    """>= 1; of two commands, the one with the newer epoch wins."""
    formation: Formation


class FaultCommand(msgspec.Struct, frozen=True):
    """Fault injection on purpose: kill or restore vehicle ``id``'s radio (the world obeys)."""

    action: FaultAction
    id: int


class AgentState(msgspec.Struct, frozen=True):
    """What agent ``id`` publishes at its control rate on agent/<id>/state."""

    id: int
    t: float
    """Time of the measurement this state is based on [s, measurement source's clock]."""
    pos: Vec3
    """Measured position [m, world frame]."""
    vel: Vec3
    """Measured velocity [m/s, world frame]."""
    phase: float
    """Virtual phase phi_vi [rad], in (-pi, pi]."""
    mode: AgentMode
    ref: Vec3
    """Position reference xi_ref being tracked [m, world frame]."""
    command: FormationCommand | None
    """The formation command being applied (None before the first one)."""
    neighbours: tuple[int, ...] = ()
    """Ids of the neighbours currently in its neighbour set."""
    phase_rate: float = 0.0
    """d(phi_vi)/dt [rad/s] that took the phase to ``phase`` in the tick at ``t``, so
    that a receiver can read ``phase`` at its own time (core.laws.PhaseLaw.predicted);
    0 outside a formation."""
    sent: float | None = None
    """When it was published [s, the sender's monotonic clock]: on one host, the
    receiver's monotonic clock minus this is the radio's latency; None: not stamped."""

    @property
    def epoch(self) -> int:
        return self.command.epoch if self.command is not None else 0


class VehicleMeasurement(msgspec.Struct, frozen=True):
    """The world's measurement of one vehicle, as a motion-capture system would give it."""

    id: int
    t: float
    """Simulation time [s]."""
    pos: Vec3
    """Position [m, world frame]."""
    vel: Vec3
    """Velocity [m/s, world frame]."""
    euler: Vec3
    """Z-Y-X Euler angles [phi, theta, psi] [rad], body to world."""
    status: VehicleStatus
    tick: int | None = None
    """Lockstep clock only: the number of the control period this measurement opens;
    the world waits for every live agent's reply to it before advancing. None: real time."""


class ControlInput(msgspec.Struct, frozen=True):
    """U = [phi, theta, psi, T] (rad, rad, rad, N) sent by agent ``id`` to its vehicle:
    commanded roll, pitch and yaw and total thrust, the paper's U.

    In lockstep mode it is also the agent's reply to measurement ``tick``; ``u`` is
    then None when the agent has nothing to command (landed), and only then.
    """

    id: int
    u: tuple[float, float, float, float] | None
    tick: int | None = None
    t: float | None = None
    """The time of the measurement it was computed from [s, the measurement source's
    clock]; None: not said."""

    def __post_init__(self) -> None:
        if self.u is None and self.tick is None:
            raise ValueError("a control input without u must be a lockstep reply (carry a tick)")


class VehicleTruth(msgspec.Struct, frozen=True):
    id: int
    pos: Vec3
    """Position [m, world frame]."""
    vel: Vec3
    """Velocity [m/s, world frame]."""
    status: VehicleStatus


class Truth(msgspec.Struct, frozen=True):
    """Ground truth published by the world on world/truth (public contract)."""

    t: float
    """Simulation time [s]."""
    vehicles: tuple[VehicleTruth, ...]
    links: tuple[tuple[int, int], ...]
    """Radio links now, pairs of ids (i, j) with i < j."""
