"""The simulated vehicles' onboard autopilot: their status and failsafe, one kernel for a fleet.

A vehicle is landed, flying, landing (its own failsafe: no command for a while) or
failed (radio dead, landing in place).  Each physics step the autopilot decides from
the age of its last command what the vehicle flies: the agent's command, or its own
failsafe landing (level, horizontal speed damped, a slow descent); then the vehicle
model (core/dynamics.py) advances it, and a vehicle on the ground with no thrust to
lift it is landed.  ``autopilot_steps`` runs ``steps`` such steps for every vehicle
in one compiled call (core/jit.py): the world's physics (world/sim.py) at any size.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from uavswarm.core.constants import G
from uavswarm.core.dynamics import NO_WIND, PARAMS, advance_fleet, outside
from uavswarm.core.jit import compiled
from uavswarm.core.types import VehicleStatus

Array = NDArray[np.float64]
Ints = NDArray[np.int64]

LANDED, FLYING, LANDING, FAILED = 0, 1, 2, 3
"""The status codes of ``autopilot_steps``'s ``status`` array."""
STATUSES = (VehicleStatus.LANDED, VehicleStatus.FLYING, VehicleStatus.LANDING, VehicleStatus.FAILED)
"""``VehicleStatus`` of each code."""
CODES = {s: code for code, s in enumerate(STATUSES)}
"""The code of each ``VehicleStatus``."""

NEVER = math.nan
"""``last_command_t`` of a vehicle that has had no command since it (re)started."""

# The columns of ``QuadrotorModel.params`` the autopilot reads.
_HOVER, _MASS = PARAMS.index("hover"), PARAMS.index("mass")


@compiled
def autopilot_steps(
    t: float,
    dt: float,
    steps: int,
    status: Ints,
    last_command_t: Array,
    commands: Array,
    timeout: float,
    descent: float,
    pos: Array,
    vel: Array,
    euler: Array,
    rates: Array,
    params: Array,
    arena: tuple[float, float, float],
) -> tuple[float, bool]:
    """Advance the fleet by ``steps`` physics steps of dt [s] from time ``t`` [s], in place;
    returns the time after them, and whether a vehicle is then ``outside`` the ``arena``.

    ``status`` (n,) codes ``LANDED`` ... ``FAILED``, updated; ``last_command_t`` (n,) when
    each vehicle's command last arrived [s] (``NEVER``: none); ``commands`` (n, 4) the
    commands U = [phi, theta, psi, T] held; ``timeout`` [s] the age of the last command
    after which the autopilot lands the vehicle itself, at ``descent`` [m/s]; the state
    arrays and ``params`` as ``advance_fleet`` takes them.
    """
    n = pos.shape[0]
    shared = params.shape[0] == 1
    flown = np.empty((n, 4))
    for _ in range(steps):
        for i in range(n):
            last = last_command_t[i]
            stale = math.isnan(last) or t - last > timeout
            s = status[i]
            if s == FLYING and stale:
                s = LANDING
                status[i] = s
            if s in (LANDING, FAILED) or (s == LANDED and stale):
                # The autopilot's own landing: level, damp horizontal speed, descend slowly.
                if pos[i, 2] <= 0.0:
                    flown[i, 0] = flown[i, 1] = flown[i, 2] = flown[i, 3] = 0.0
                else:
                    ax, ay = -1.5 * vel[i, 0], -1.5 * vel[i, 1]
                    az = 3.0 * (-descent - vel[i, 2])
                    flown[i, 0] = -ay / G
                    flown[i, 1] = ax / G
                    flown[i, 2] = 0.0
                    flown[i, 3] = params[0 if shared else i, _MASS] * (G + az)
            else:
                for c in range(4):
                    flown[i, c] = commands[i, c]
        advance_fleet(pos, vel, euler, rates, flown, params, dt, 1, NO_WIND)
        t += dt
        for i in range(n):
            s = status[i]
            if (
                s in (FLYING, LANDING)
                and pos[i, 2] <= 0.0
                and flown[i, 3] <= params[0 if shared else i, _HOVER]
            ):
                status[i] = LANDED
    for i in range(n):
        if outside(pos, vel, euler, i, arena):
            return t, True
    return t, False
