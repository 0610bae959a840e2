"""In-process closed loop: the same World and AgentController the processes run, no zenoh.

A simulated clock drives N agent controllers at the control rate and the world at
its physics rate; the radio medium is the world's link model (range, loss).
Used by the tests and by ``operator sim``.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

import numpy as np

from uavswarm.agent.config import AgentConfig
from uavswarm.agent.controller import AgentController, Measurement, Neighbour
from uavswarm.core.constants import VehicleParams
from uavswarm.core.formation import Formation
from uavswarm.core.lawapi import FormationLaw
from uavswarm.core.laws import PhaseLaw
from uavswarm.core.position_control import LqrWeights
from uavswarm.core.radio import RadioParams, delivered
from uavswarm.core.repulsion import RepulsionParams
from uavswarm.core.timelines import ScenarioParams, paper_2
from uavswarm.core.types import AgentMode, AgentState, FormationCommand, VehicleStatus
from uavswarm.core.vehicles import MAMBO
from uavswarm.world.layout import Layout
from uavswarm.world.sim import World, WorldConfig


@dataclass(frozen=True, slots=True)
class SimSpec:
    agents: int
    timeline: tuple[tuple[float, FormationCommand], ...]
    """(time [s], command) pairs, in time order."""
    duration: float
    law: FormationLaw = PhaseLaw()
    layout: Layout = Layout.PAPER
    seed: int = 0
    radio: RadioParams = RadioParams()
    control_rate: float = 100.0
    sample_rate: float = 20.0
    neighbour_timeout: float = 0.3
    command_delays: tuple[float, ...] = ()
    """Extra delay of each command at agent i (index i - 1) [s]: the network never
    delivers a put to every agent in the same tick."""
    lqr: LqrWeights = LqrWeights()
    repulsion: RepulsionParams = RepulsionParams()
    vehicle: VehicleParams = MAMBO
    """The vehicle the agents believe they fly (their LQR, hover thrust and limits)."""
    world_vehicle: VehicleParams | tuple[VehicleParams, ...] | None = None
    """The vehicles the world flies, one for all or one per vehicle; None: ``vehicle``."""


@dataclass
class SimResult:
    times: list[float] = field(default_factory=list)
    positions: list[np.ndarray] = field(default_factory=list)
    """Each (n, 3) [m]."""
    modes: list[list[AgentMode]] = field(default_factory=list)
    phases: list[list[float]] = field(default_factory=list)
    status: list[list[VehicleStatus]] = field(default_factory=list)

    def positions_array(self) -> np.ndarray:
        return np.stack(self.positions)


def simulate(spec: SimSpec) -> SimResult:
    flown = spec.vehicle if spec.world_vehicle is None else spec.world_vehicle
    world = World(
        WorldConfig(agents=spec.agents, layout=spec.layout, seed=spec.seed, radio=spec.radio, vehicle=flown)
    )
    agents = [
        AgentController(
            AgentConfig(id=i, law=spec.law, lqr=spec.lqr, repulsion=spec.repulsion, vehicle=spec.vehicle)
        )
        for i in world.ids
    ]
    inboxes: list[dict[int, Neighbour]] = [{} for _ in agents]
    rng = random.Random(spec.seed)
    steps_per_tick = round(world.config.physics_rate / spec.control_rate)
    tick_dt = steps_per_tick * world.dt
    sample_every = max(1, round(spec.control_rate / spec.sample_rate))
    delays = list(spec.command_delays) + [0.0] * (spec.agents - len(spec.command_delays))
    timeline = sorted(
        ((t + delays[i], i, cmd) for t, cmd in spec.timeline for i in range(spec.agents)), key=lambda e: e[0]
    )
    result = SimResult()
    ticks = math.ceil(spec.duration / tick_dt)
    for k in range(ticks):
        now = k * tick_dt
        while timeline and timeline[0][0] <= now + 1e-9:
            _, i, cmd = timeline.pop(0)
            agents[i].offer_command(cmd)
        states: list[AgentState | None] = []
        for idx, agent in enumerate(agents):
            vid = idx + 1
            m = world.measurement(vid)
            inbox = inboxes[idx]
            for stale in [j for j, n in inbox.items() if now - n.heard_at > spec.neighbour_timeout]:
                del inbox[stale]
            out = agent.step(
                now,
                Measurement(t=m.t, pos=m.pos, vel=m.vel, airborne=m.status is VehicleStatus.FLYING),
                inbox,
            )
            if out.u is not None:
                world.apply_control(vid, out.u)
            states.append(out.state)
        links = world.links()
        for tx, st in enumerate(states):
            if st is None:
                continue
            for rx in np.nonzero(links[tx])[0]:
                if delivered(spec.radio, rng):
                    inboxes[int(rx)][tx + 1] = Neighbour(state=st, heard_at=now)
        world.advance(steps_per_tick)
        if k % sample_every == 0:
            result.times.append(world.t)
            result.positions.append(world.fleet.pos.copy())
            result.modes.append([a.mode for a in agents])
            result.phases.append([a.phase if a.phase is not None else math.nan for a in agents])
            result.status.append(list(world.status))
    return result


def paper_scenario_2(
    radius: float = 0.8,
    altitude: float = 0.8,
    target: tuple[float, float] = (0.0, 0.0),
    alpha_f: float = math.pi / 4,
    alpha_s: float = 3 * math.pi / 2,
) -> tuple[tuple[float, FormationCommand], ...]:
    """The timeline of Section VI-C (core/timelines.py) as epoch-numbered commands."""
    params = ScenarioParams(
        radius=radius, altitude=altitude, target=target, line_alpha=alpha_f, sector_alpha=alpha_s
    )
    events = paper_2(params).events
    return tuple(
        (t, FormationCommand(epoch=k + 1, formation=f))
        for k, (t, f) in enumerate(events)
        if isinstance(f, Formation)
    )
