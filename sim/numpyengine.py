"""The numpy engine of the in-process simulator: sim/batchsim.py's flights with the law's
array forms (core/batched.py) over all robots and runs at once, one numpy call per
formula per tick.  It flies a law from outside (its ``rate`` per robot per tick, the
interpreted path of sim/batchcontrol.py), and the built-in laws as the baseline the
compiled engine (sim/engine.py) is measured against.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from uavswarm.core.dynamics import FleetState, QuadrotorModel
from uavswarm.sim.batchcontrol import BatchControl
from uavswarm.sim.batchmeter import BatchMeter
from uavswarm.sim.batchradio import BatchRadio
from uavswarm.sim.batchresult import BatchResult
from uavswarm.sim.gusts import Gusts
from uavswarm.sim.neighbours import NeighbourTable

if TYPE_CHECKING:
    from uavswarm.sim.batchsim import BatchSpec


def simulate_numpy(spec: BatchSpec) -> BatchResult:
    """Fly ``spec.runs`` flights of the timeline and measure each formation."""
    from uavswarm.sim.batchsim import start_positions

    m, n = spec.runs, spec.agents
    rng = np.random.default_rng(spec.seed)
    dist = spec.disturbance
    tick = 1.0 / spec.control_rate
    substeps = round(spec.physics_rate / spec.control_rate)
    h = tick / substeps
    ticks = math.ceil(spec.duration / tick - 1e-9)

    model = QuadrotorModel(spec.vehicle)
    fleet = FleetState.landed_at(start_positions(spec).reshape(m * n, 2))
    fleet.pos[:, 2] = spec.timeline[0][1].altitude
    pos = fleet.pos.reshape(m, n, 3)  # views: the model updates them in place
    vel = fleet.vel.reshape(m, n, 3)
    gusts = Gusts(dist, m * n, h, rng) if dist.gust_accel > 0.0 and dist.gust_rate > 0.0 else None
    control = BatchControl(spec.controller, spec.vehicle, pos, tick=tick, rho_comm=spec.rho_comm)
    radio = BatchRadio(
        m,
        n,
        delay_ticks=round(dist.latency / tick),
        rho_comm=spec.rho_comm,
        loss=dist.loss,
        timeout=spec.neighbour_timeout,
    )
    table = NeighbourTable(m, n, spec.rho_comm, spec.neighbour_timeout)
    table.build(pos[..., 0:2], radio.heard_t, 0.0)
    command_ticks = [round(t / tick) for t, _ in spec.timeline]
    meter = BatchMeter(spec, table, pos, [*command_ticks[1:], ticks], tick)

    xy2, _, _ = meter.distances()
    current = -1
    for k in range(ticks):
        now = k * tick
        while current + 1 < len(command_ticks) and command_ticks[current + 1] <= k:
            current += 1
            # (All pairs for the first one's start phases: the table's distances are over its slots.)
            control.command(spec.timeline[current][1], pos, xy2 if table.dense else None)
        dt = tick if k > 0 else 0.0
        u = control.step(now, dt, pos, vel, *radio.heard_now(now, table))
        # Publish this tick's state; deliver the one sent delay_ticks ago over today's links.
        radio.publish(k, now, control.phase, pos, vel, control.ref_xy, control.rates)
        radio.deliver(k, now, xy2, table, rng)
        model.advance(
            fleet, u.reshape(m * n, 4), h, substeps, None if gusts is None else gusts.over(substeps)
        )
        # Measure on the true positions after the physics step (over a table that still
        # holds every pair within rho_comm).
        if table.stale(pos[..., 0:2]):
            table.build(pos[..., 0:2], radio.heard_t, now)
        assert control.formation is not None
        xy2 = meter.after_step(k, current, control.formation, control.ref_xy, control.phase)
    result = meter.result()
    result.engine = "numpy"
    return result
