"""The world's simulation, pure: vehicles, their autopilots, ground truth, radio links.

``World.step(dt)`` advances the physics by a fixed step; the caller owns the clock
(world/node.py paces it to real time, the in-process simulator runs it as fast
as it can).  Vehicle ids are 1-based; index ``id - 1`` in the arrays.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from uavswarm.core.autopilot import CODES, FAILED, FLYING, LANDED, LANDING, NEVER, STATUSES, autopilot_steps
from uavswarm.core.constants import (
    MAX_ANGLE,
    MAX_PHYSICS_RATE,
    MAX_POSITION,
    MAX_SPEED,
    MIN_PHYSICS_RATE,
    VehicleParams,
)
from uavswarm.core.dynamics import FleetState, QuadrotorModel, outside
from uavswarm.core.radio import RadioParams, link_lists, link_matrix
from uavswarm.core.types import Truth, VehicleMeasurement, VehicleStatus, VehicleTruth
from uavswarm.core.vehicles import MAMBO
from uavswarm.world.layout import Layout, initial_positions

LOG = logging.getLogger("uav-world")

ARENA = (MAX_POSITION, MAX_SPEED, MAX_ANGLE)
"""The arena (core/dynamics.py ``outside``): its half-width and height [m], the fastest
[m/s] and the largest Euler angle [rad] a vehicle may have (core/constants.py), which
the wire's bounds are."""


@dataclass(frozen=True, slots=True)
class WorldConfig:
    agents: int
    layout: Layout = Layout.PAPER
    seed: int = 0
    physics_rate: float = MIN_PHYSICS_RATE
    """Fixed integration rate [Hz], in [MIN_PHYSICS_RATE, MAX_PHYSICS_RATE]."""
    failsafe_timeout: float = 0.5
    """A vehicle whose agent sends no command for this long lands by itself [s]; the world
    process wants at least two measurement periods of it (world/options.py ``check_failsafe``)."""
    failsafe_descent: float = 0.5
    """Descent speed of the failsafe landing [m/s]."""
    radio: RadioParams = RadioParams()
    vehicle: VehicleParams | tuple[VehicleParams, ...] = MAMBO
    """The vehicles' profile, or one per vehicle (index id - 1): a mixed fleet."""

    def __post_init__(self) -> None:
        if not 1 <= self.agents <= 1024:
            raise ValueError(f"agents must be in [1, 1024], got {self.agents}")
        if isinstance(self.vehicle, tuple) and len(self.vehicle) != self.agents:
            raise ValueError(f"{len(self.vehicle)} vehicle profiles for {self.agents} vehicles")
        if not MIN_PHYSICS_RATE <= self.physics_rate <= MAX_PHYSICS_RATE:  # nan too
            bounds = f"[{MIN_PHYSICS_RATE:g}, {MAX_PHYSICS_RATE:g}] Hz"
            raise ValueError(f"--physics-rate must be in {bounds}, got {self.physics_rate}")
        if not (math.isfinite(self.failsafe_timeout) and self.failsafe_timeout > 0.0):
            raise ValueError(f"failsafe timeout must be positive and finite, got {self.failsafe_timeout}")

    @property
    def profiles(self) -> tuple[VehicleParams, ...]:
        """The profile of each vehicle, index id - 1."""
        v = self.vehicle
        return v if isinstance(v, tuple) else (v,) * self.agents


@dataclass
class World:
    config: WorldConfig
    t: float = 0.0
    """Simulation time [s]."""
    fleet: FleetState = field(init=False)
    _model: QuadrotorModel = field(init=False)
    _status: np.ndarray = field(init=False)
    """Each vehicle's status code (core/autopilot.py)."""
    _commands: np.ndarray = field(init=False)
    _last_command_t: np.ndarray = field(init=False)
    """When each vehicle's command last arrived [s], or ``NEVER``."""
    _failed: set[int] = field(default_factory=set)

    def __post_init__(self) -> None:
        n = self.config.agents
        self.fleet = FleetState.landed_at(initial_positions(self.config.layout, n, self.config.seed))
        self._model = QuadrotorModel(self.config.vehicle)
        self._status = np.full(n, CODES[VehicleStatus.LANDED], dtype=np.int64)
        self._commands = np.zeros((n, 4))
        self._last_command_t = np.full(n, NEVER)

    @property
    def dt(self) -> float:
        return 1.0 / self.config.physics_rate

    @property
    def ids(self) -> range:
        return range(1, self.config.agents + 1)

    @property
    def status(self) -> list[VehicleStatus]:
        """Each vehicle's status, index id - 1."""
        return [STATUSES[c] for c in self._status.tolist()]

    def flying(self) -> list[int]:
        """The ids of the vehicles flying under their agents' control."""
        return [i + 1 for i in np.flatnonzero(self._status == FLYING).tolist()]

    def _index(self, vehicle_id: int) -> int:
        if not 1 <= vehicle_id <= self.config.agents:
            raise ValueError(f"no vehicle {vehicle_id} in a world of {self.config.agents}")
        return vehicle_id - 1

    def apply_control(self, vehicle_id: int, u: tuple[float, float, float, float]) -> None:
        """The agent's command U reaches vehicle ``vehicle_id`` now."""
        i = self._index(vehicle_id)
        if vehicle_id in self._failed:
            return
        self._commands[i] = u
        self._last_command_t[i] = self.t
        s = self._status[i]
        if s == LANDING or (s == LANDED and u[3] > self._model.hover_thrust(i)):
            self._status[i] = FLYING

    def fail(self, vehicle_id: int) -> None:
        """Radio dead and the vehicle leaves the formation: it lands in place."""
        i = self._index(vehicle_id)
        self._failed.add(vehicle_id)
        self._status[i] = FAILED

    def recover(self, vehicle_id: int) -> None:
        """Radio back; the vehicle waits, landed, for its agent to take it off again."""
        i = self._index(vehicle_id)
        if vehicle_id not in self._failed:
            return
        self._failed.discard(vehicle_id)
        self._last_command_t[i] = NEVER
        self._status[i] = LANDED if self.fleet.pos[i, 2] <= 0.0 else LANDING

    def is_failed(self, vehicle_id: int) -> bool:
        return vehicle_id in self._failed

    def step(self) -> None:
        """Advance the physics by one fixed step."""
        self.advance(1)

    def advance(self, steps: int) -> None:
        """Advance the physics by ``steps`` fixed steps, the commands held: the vehicles'
        autopilots and dynamics in one compiled call (core/autopilot.py)."""
        f = self.fleet
        self.t, left = autopilot_steps(
            self.t,
            self.dt,
            int(steps),
            self._status,
            self._last_command_t,
            self._commands,
            self.config.failsafe_timeout,
            self.config.failsafe_descent,
            f.pos,
            f.vel,
            f.euler,
            f.rates,
            self._model.params,
            ARENA,
        )
        if left:
            self._contain()

    def _contain(self) -> None:
        """A vehicle that has left the ``ARENA`` (a runaway, or a model gone wrong) is lost:
        failed, and stopped where it left (it lands from there), so that every message
        about it stays within the protocol's bounds."""
        f = self.fleet
        for i in [i for i in range(self.config.agents) if outside(f.pos, f.vel, f.euler, i, ARENA)]:
            LOG.warning(
                "vehicle %d left the arena at t = %.2f s (position %s m, velocity %s m/s): lost, failed",
                i + 1,
                self.t,
                np.round(f.pos[i], 1).tolist(),
                np.round(f.vel[i], 1).tolist(),
            )
            f.pos[i] = np.clip(np.nan_to_num(f.pos[i]), [-MAX_POSITION, -MAX_POSITION, 0.0], MAX_POSITION)
            f.vel[i] = f.euler[i] = f.rates[i] = 0.0
            self.fail(i + 1)

    def measurement(self, vehicle_id: int, tick: int | None = None) -> VehicleMeasurement:
        """Vehicle ``vehicle_id`` now; ``tick`` stamps it in the lockstep clock."""
        i = self._index(vehicle_id)
        f = self.fleet
        return VehicleMeasurement(
            id=vehicle_id,
            t=self.t,
            pos=(float(f.pos[i, 0]), float(f.pos[i, 1]), float(f.pos[i, 2])),
            vel=(float(f.vel[i, 0]), float(f.vel[i, 1]), float(f.vel[i, 2])),
            euler=(float(f.euler[i, 0]), float(f.euler[i, 1]), float(f.euler[i, 2])),
            status=STATUSES[int(self._status[i])],
            tick=tick,
        )

    def measurements(self, tick: int | None = None, only: set[int] | None = None) -> list[VehicleMeasurement]:
        """Every vehicle whose radio works (``only``: of those ids), as ``measurement`` gives them."""
        f = self.fleet
        pos, vel, euler = f.pos.tolist(), f.vel.tolist(), f.euler.tolist()
        status = self.status
        return [
            VehicleMeasurement(
                id=vid,
                t=self.t,
                pos=(pos[i][0], pos[i][1], pos[i][2]),
                vel=(vel[i][0], vel[i][1], vel[i][2]),
                euler=(euler[i][0], euler[i][1], euler[i][2]),
                status=status[i],
                tick=tick,
            )
            for i, vid in enumerate(self.ids)
            if vid not in self._failed and (only is None or vid in only)
        ]

    def receivers(self, alive: set[int] | None = None) -> dict[int, tuple[int, ...]]:
        """For each vehicle id, the ids its radio reaches now, in ascending order."""
        linked = self._link_lists(alive)
        ids, counts = (linked + 1).tolist(), linked[:, 0].tolist()
        return {i + 1: tuple(row[1 : 1 + c]) for i, (row, c) in enumerate(zip(ids, counts, strict=True))}

    def radio_up(self, alive: set[int] | None = None) -> np.ndarray:
        """Which radios work: not failed and, when ``alive`` is given, with a live agent."""
        failed = self._failed
        if alive is None:
            return np.array([vid not in failed for vid in self.ids], dtype=np.bool_)
        return np.array([vid not in failed and vid in alive for vid in self.ids], dtype=np.bool_)

    def _link_lists(self, alive: set[int] | None) -> np.ndarray:
        """core/radio.py ``link_lists`` of the fleet now: (n, n + 1) indices."""
        n = self.config.agents
        linked = np.empty((n, n + 1), dtype=np.int64)
        rho = self.config.radio.rho_comm
        link_lists(self.fleet.pos, self.radio_up(alive), rho * rho, linked)
        return linked

    def links(self, alive: set[int] | None = None) -> np.ndarray:
        """links[i, j] between indices, per the radio model."""
        return link_matrix(self.fleet.pos[:, :2], self.radio_up(alive), self.config.radio.rho_comm)

    def truth(self, alive: set[int] | None = None) -> Truth:
        f = self.fleet
        linked = self._link_lists(alive).tolist()
        status = self.status
        pairs = tuple((i + 1, j + 1) for i, row in enumerate(linked) for j in row[1 : 1 + row[0]] if j > i)
        pos, vel = f.pos.tolist(), f.vel.tolist()
        vehicles = tuple(
            VehicleTruth(id=i + 1, pos=(p[0], p[1], p[2]), vel=(v[0], v[1], v[2]), status=status[i])
            for i, (p, v) in enumerate(zip(pos, vel, strict=True))
        )
        return Truth(t=self.t, vehicles=vehicles, links=pairs)
