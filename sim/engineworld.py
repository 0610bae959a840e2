"""The world the compiled engine's loops fly (sim/engineloop.py's ``w``), laid out: one
builder per element of the tuple the loops take apart, each returning that element in
the order the loops unpack it, so that each can be checked against its unpacking on its
own.  numba reads the world as plain tuples of arrays and numbers; the arrays are the
loops' to read and write, the numbers the flight's constants.

Shapes: m runs of n robots; the fleet's arrays are (m n, 3), run after run; the rest are
(m, n, ...) or (m, ...).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from uavswarm.core.constants import RHO_C
from uavswarm.core.dynamics import QuadrotorModel
from uavswarm.core.formation import Formation, Shape, expected_spacing
from uavswarm.core.laws import MAX_HOPS
from uavswarm.sim.enginecontrol import CTL, STATE, Z_REF
from uavswarm.sim.engineradio import G_LEN, GUST

if TYPE_CHECKING:
    from uavswarm.sim.batchsim import BatchSpec

Array = NDArray[np.float64]
CHUNK = 100
"""Ticks flown between two draws of the random numbers they use (and two parallel launches)."""
BUFFER = 40_000_000
"""Bytes of those draws at most."""


def fleet_arrays(spec: BatchSpec) -> tuple[Array, Array, Array, Array, Any]:
    """The vehicles (``w[6]``): position, velocity, Euler angles and body rates, each
    (m n, 3), and the model's parameters; at the spec's start positions, at the first
    formation's altitude, at rest."""
    from uavswarm.sim.batchsim import start_positions

    m, n = spec.runs, spec.agents
    pos = np.zeros((m * n, 3))
    pos[:, :2] = start_positions(spec).reshape(m * n, 2)
    pos[:, 2] = spec.timeline[0][1].altitude
    vel, euler, rates = np.zeros((m * n, 3)), np.zeros((m * n, 3)), np.zeros((m * n, 3))
    return pos, vel, euler, rates, QuadrotorModel(spec.vehicle).params


def control_state(pos: Array, m: int, n: int) -> Array:
    """Each robot's control state (``w[7]``, m x n x CTL): zero, its height reference at
    its height."""
    ctl = np.zeros((m, n, CTL))
    ctl[..., Z_REF] = pos[:, 2].reshape(m, n)
    return ctl


def radio_arrays(
    spec: BatchSpec, pos: Array, delay: int
) -> tuple[NDArray[np.int64], Array, Array, int, float, float, float, Array]:
    """The radio (``w[9]``): each robot's slot of the last state it heard from each other
    one and when, the states sent in a ring, the delay in ticks, rho_comm squared, the
    loss, the neighbour timeout, and the X-Y positions the links are of.

    The ring is deep enough to hold every state still fresh enough to be used (sent at
    most the latency plus the neighbour timeout ago).  The links of a tick are of the X-Y
    positions at its start, kept apart from ``pos`` (the world's part of each tick writes
    them), so that robots can move meanwhile."""
    m, n = spec.runs, spec.agents
    tick = 1.0 / spec.control_rate
    ring = delay + math.ceil(spec.neighbour_timeout / tick) + 2
    return (
        np.zeros((m, n, n), dtype=np.int64),
        np.full((m, n, n), -np.inf),
        np.zeros((ring, m, n, STATE)),
        delay,
        spec.rho_comm**2,
        spec.disturbance.loss,
        spec.neighbour_timeout,
        pos[:, :2].copy(),
    )


def table_arrays(
    m: int, n: int
) -> tuple[NDArray[np.int64], NDArray[np.int64], Array, NDArray[np.int64], Array]:
    """The neighbour table (``w[10]``, sim/engineradio.py ``build_table``): each robot's
    columns and their count, the X-Y it was built at, and the spare slot's robot and time."""
    return (
        np.zeros((m, n, n), dtype=np.int64),
        np.zeros((m, n), dtype=np.int64),
        np.zeros((m, n, 2)),
        np.zeros((m, n), dtype=np.int64),
        np.full((m, n), -np.inf),
    )


def scratch_arrays(rows: int, n: int) -> tuple[Array, Array, NDArray[np.int64], Array, Array, Array, Array]:
    """The control's scratch (``w[11]``): a row per run, or over the robots a row per block
    of them (sim/engineloop.py ``fly_robots``)."""
    return (
        np.zeros((rows, n)),
        np.zeros((rows, n)),
        np.zeros((rows, n), dtype=np.int64),
        np.zeros((rows, MAX_HOPS)),
        np.zeros((rows, MAX_HOPS)),
        np.zeros((rows, n)),
        np.zeros((rows, n)),
    )


def wind_arrays(spec: BatchSpec, substeps: int) -> tuple[tuple[Any, ...], int]:
    """The random draws (``w[12]``: the generator, whether there are gusts, each vehicle's
    gust, the buffers of the gusts and of the losses, the gusts' rate, strength and
    shortest and longest duration) and ``chunk``, the ticks whose draws the buffers hold:
    they are made before the runs fly them, about ``BUFFER`` bytes at most."""
    m, n, dist = spec.runs, spec.agents, spec.disturbance
    gusty = dist.gust_accel > 0.0 and dist.gust_rate > 0.0
    gust = np.zeros((m * n, GUST))
    gust[:, G_LEN] = 1.0
    per_tick = (m * n * n if dist.loss > 0.0 else 0) + (substeps * m * n * 3 if gusty else 0)
    chunk = max(1, min(CHUNK, BUFFER // (8 * max(1, per_tick))))
    wind = (
        np.random.default_rng(spec.seed),
        gusty,
        gust,
        np.zeros((chunk, substeps if gusty else 0, m * n, 3)),
        np.zeros((chunk, m * n * n if dist.loss > 0.0 else 0)),
        dist.gust_rate,
        dist.gust_accel,
        float(dist.gust_duration[0]),
        float(dist.gust_duration[1]),
    )
    return wind, chunk


class Totals:
    """What the meter (``w[18]``) sums over the whole flight: each run's closest approach,
    the pairs that came within rho_c, and the positions' sums of the averaging window."""

    def __init__(self, m: int, n: int) -> None:
        self.run_min = np.full(m, np.inf)
        self.violated = np.zeros((m, n, n), dtype=bool)
        self.pos_sum = np.zeros((m, n, 3))


def meter_arrays(
    spec: BatchSpec, f: Formation, samples: int, totals: Totals, form: tuple[Any, ...]
) -> tuple[Any, ...]:
    """The meter of one formation (``w[18]``): its spacing, rho_c, rho_comm, the flight's
    ``totals``, the formation's closest approach per run, its errors at each of the
    ``samples``, the adjacent spacings at its end and averaged, whether to record, the
    recordings (empty unless ``spec.record``), and the formation's shape, alpha and target."""
    m, n = spec.runs, spec.agents
    pairs = n if f.shape is Shape.CIRCLE and n > 2 else max(1, n - 1)
    shape = (samples, m, n) if spec.record else (0, m, n)
    return (
        expected_spacing(f, n),
        RHO_C,
        spec.rho_comm,
        totals.run_min,
        np.full(m, np.inf),
        totals.violated,
        totals.pos_sum,
        np.zeros((m, samples)),
        np.zeros((m, pairs)),
        np.zeros((m, pairs)),
        spec.record,
        np.zeros((*shape, 3)),
        np.zeros((*shape, 2)),
        np.zeros(shape),
        form[0],
        form[2],
        form[3],
        form[4],
    )


__all__ = [
    "BUFFER",
    "CHUNK",
    "Totals",
    "control_state",
    "fleet_arrays",
    "meter_arrays",
    "radio_arrays",
    "scratch_arrays",
    "table_arrays",
    "wind_arrays",
]
