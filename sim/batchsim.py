"""The fast in-process simulator: many flights of N robots at once, on a simulated clock.

Every robot runs the agent's control law: the virtual-phase law of its neighbours'
phases, the mapping to its reference, repulsion from the neighbours it hears, LQR
with integral action and the gust observer, at the control rate; the vehicles fly
the world's model (core/dynamics.py) at the physics rate; the radio is the world's
link model (core/radio.py: range in the X-Y plane) with loss and latency.  ``runs``
independent flights (one seed each) are flown together.  From N = 32 the terms over
pairs run over each robot's neighbour table instead of all N^2 pairs: the same
numbers, for a fraction of the work.

One engine flies it (sim/engine.py): the agent's own kernels of core/ compiled with
numba into one loop, with the law's rate kernel, a built-in law's or the one a law
from outside offers (core/lawapi.py ``LawKernel``).  The same loop runs as Python
(``Engine.INTERPRETED``) for a law that offers no kernel or whose kernel does not
compile, its ``rate`` called per robot per tick: slower, and the same numbers.

What it leaves out of the agent: take-off, landing and the failure modes of
agent/controller.py.  Each flight starts hovering at its start positions when the
first command arrives; for take-off, faults and the paper's scenarios with the exact
AgentController and World, use sim/closedloop.py (slower).

This module is the spec, the choice of engine, and the split of a batch into chunks of
runs (for a cluster, sim/cluster.py) and the join of their results.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from uavswarm.agent.config import AgentConfig
from uavswarm.core.constants import RHO_COMM, VehicleParams
from uavswarm.core.formation import Formation
from uavswarm.core.lawapi import FormationLaw
from uavswarm.core.metrics import SETTLE_WINDOW
from uavswarm.core.vehicles import MAMBO
from uavswarm.sim.batchresult import BatchResult
from uavswarm.world.layout import Layout, initial_positions

if TYPE_CHECKING:
    from uavswarm.sim.engine import Spread

Array = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Disturbance:
    """What the real world adds: a lossy, late radio and wind gusts."""

    loss: float = 0.0
    """Probability that one delivery is lost [-]."""
    latency: float = 0.0
    """Delay of every delivery [s], rounded to control ticks."""
    gust_accel: float = 0.0
    """Peak acceleration of one gust [m/s^2] (a 1 - cos gust, random direction)."""
    gust_rate: float = 0.0
    """Gusts per second per vehicle (Poisson)."""
    gust_duration: tuple[float, float] = (1.0, 3.0)
    """A gust lasts a uniform random time in this range [s]."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.loss < 1.0:
            raise ValueError(f"loss must be in [0, 1), got {self.loss}")
        if not (math.isfinite(self.latency) and 0.0 <= self.latency <= 2.0):
            raise ValueError(f"latency must be in [0, 2] s, got {self.latency}")
        if not (self.gust_accel >= 0.0 and self.gust_rate >= 0.0):
            raise ValueError("gust acceleration and rate must be >= 0")

    @property
    def any(self) -> bool:
        return self.loss > 0.0 or self.latency > 0.0 or (self.gust_accel > 0.0 and self.gust_rate > 0.0)


NO_DISTURBANCE = Disturbance()
DISTURBED = Disturbance(loss=0.2, latency=0.05, gust_accel=0.3, gust_rate=0.1)
"""The study's disturbance: 20 % loss, 50 ms latency, and 0.3 m/s^2 gusts of 1-3 s
about once every 10 s per vehicle (about a 0.5 m/s gust on a 63 g quadrotor)."""


@dataclass(frozen=True, slots=True)
class BatchSpec:
    agents: int
    timeline: tuple[tuple[float, Formation], ...]
    """(time [s], formation) in time order; the first is the first formation."""
    duration: float
    runs: int = 1
    seed: int = 0
    """Run r uses seed + r for its start positions, losses and gusts."""
    controller: AgentConfig = AgentConfig(id=1)
    """The agents' configuration (its ``id`` is unused): law, gains, repulsion, bounds."""
    layout: Layout = Layout.RANDOM
    rho_comm: float = RHO_COMM
    disturbance: Disturbance = NO_DISTURBANCE
    control_rate: float = 100.0
    physics_rate: float = 500.0
    sample_rate: float = 20.0
    neighbour_timeout: float = 0.3
    """A neighbour not heard for this long is forgotten [s], as agent/node.py does."""
    vehicle: VehicleParams = MAMBO
    start_positions: tuple[tuple[float, float], ...] | None = None
    """Start positions of all runs (overrides ``layout``)."""
    settle_window: float = SETTLE_WINDOW
    """The end of each phase over which positions are averaged, and how long the error must
    have held within a tolerance at the end for the phase to count as converged [s]
    (``PhaseResult.converge_s``)."""
    record: bool = False
    """Keep positions, references and phases at every sample (for plots and traces)."""

    def __post_init__(self) -> None:
        if self.agents < 2:
            raise ValueError(f"a formation needs at least 2 agents, got {self.agents}")
        if self.runs < 1:
            raise ValueError(f"runs must be >= 1, got {self.runs}")
        if not self.timeline:
            raise ValueError("the timeline needs at least one formation")
        if any(b[0] < a[0] for a, b in zip(self.timeline, self.timeline[1:], strict=False)):
            raise ValueError("the timeline must be in time order")
        if not (math.isfinite(self.duration) and self.duration > self.timeline[-1][0]):
            raise ValueError("the duration must end after the last command")
        steps = self.physics_rate / self.control_rate
        if abs(steps - round(steps)) > 1e-9 or steps < 1:
            raise ValueError("the physics rate must be a whole multiple of the control rate")


def start_positions(spec: BatchSpec) -> Array:
    """(runs, N, 2) start positions [m]."""
    if spec.start_positions is not None:
        p = np.asarray(spec.start_positions, dtype=float)
        if p.shape != (spec.agents, 2):
            raise ValueError(f"start_positions must be {spec.agents} (x, y) pairs")
        return np.broadcast_to(p, (spec.runs, spec.agents, 2)).copy()
    return np.stack([initial_positions(spec.layout, spec.agents, spec.seed + r) for r in range(spec.runs)])


class Engine(StrEnum):
    """How ``simulate_batch`` runs the engine's loop."""

    COMPILED = "compiled"
    """Compiled with numba, the law's kernel in it (sim/engine.py)."""
    INTERPRETED = "interpreted"
    """The same loop as Python, the law's ``rate`` called per robot per tick: the fallback
    for a law the engine cannot compile (sim/enginelaw.py ``fallback_reason``)."""


def engine_for(law: FormationLaw) -> Engine:
    """The engine ``simulate_batch`` flies ``law`` on by default."""
    from uavswarm.sim.enginelaw import fallback_reason

    return Engine.COMPILED if fallback_reason(law) is None else Engine.INTERPRETED


def simulate_batch(
    spec: BatchSpec, *, engine: Engine | None = None, parallel: bool | Spread | None = None
) -> BatchResult:
    """Fly ``spec.runs`` flights of the timeline and measure each formation, on ``engine``
    (None: ``engine_for`` the law); ``parallel`` as ``simulate_compiled`` takes it.
    ValueError if ``engine`` is COMPILED and the law cannot be compiled."""
    from uavswarm.sim.engine import simulate_compiled

    chosen = engine_for(spec.controller.law) if engine is None else engine
    return simulate_compiled(spec, parallel=parallel, interpreted=chosen is Engine.INTERPRETED)


def shares_stream(spec: BatchSpec) -> bool:
    """Whether the runs draw their losses and gusts from one random stream (seeded by
    ``spec.seed``, drawn for all runs tick by tick): then a run's draws depend on how many
    runs fly beside it, and the batch cannot be split without changing its numbers.  The
    start positions are per run (seed + r) either way."""
    d = spec.disturbance
    return d.loss > 0.0 or (d.gust_accel > 0.0 and d.gust_rate > 0.0)


def split_runs(spec: BatchSpec, parts: int) -> list[BatchSpec]:
    """``spec`` as up to ``parts`` batches of consecutive seeds, sizes within one of each
    other; one batch if the runs share a random stream (``shares_stream``).  Flown and
    joined (``join_runs``) they give the numbers of ``spec`` flown whole."""
    parts = 1 if shares_stream(spec) else max(1, min(parts, spec.runs))
    base, extra = divmod(spec.runs, parts)
    out, first = [], 0
    for k in range(parts):
        size = base + (1 if k < extra else 0)
        out.append(dataclasses.replace(spec, seed=spec.seed + first, runs=size))
        first += size
    return out


def join_runs(spec: BatchSpec, results: list[BatchResult]) -> BatchResult:
    """The result of ``spec`` from those of its ``split_runs`` chunks, in seed order."""
    if not results:
        raise ValueError("nothing to join")
    if sum(r.spec.runs for r in results) != spec.runs:
        raise ValueError("the chunks do not add up to the batch's runs")
    if len(results) == 1:
        return dataclasses.replace(results[0], spec=spec)

    def cat(arrays: list[Array], axis: int = 0) -> Array:
        return np.concatenate(arrays, axis=axis)

    phases = [
        dataclasses.replace(
            ph,
            adjacent=cat([r.phases[p].adjacent for r in results]),
            errors=cat([r.phases[p].errors for r in results]),
            min_distance=cat([r.phases[p].min_distance for r in results]),
            adjacent_mean=cat([r.phases[p].adjacent_mean for r in results]),
        )
        for p, ph in enumerate(results[0].phases)
    ]
    recorded = spec.record
    first = results[0]
    return BatchResult(
        spec=spec,
        phases=phases,
        min_distance=cat([r.min_distance for r in results]),
        rho_c_violations=np.concatenate([r.rho_c_violations for r in results]),
        final_positions=cat([r.final_positions for r in results]),
        sim_seconds=first.sim_seconds,
        engine=first.engine,
        times=first.times,
        positions=cat([r.positions for r in results], 1) if recorded else first.positions,
        references=cat([r.references for r in results], 1) if recorded else first.references,
        phases_trace=cat([r.phases_trace for r in results], 1) if recorded else first.phases_trace,
    )
