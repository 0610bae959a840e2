"""Scenarios: the paper's timelines, run against a live swarm over zenoh.

paper-2 (Section VI-C): take-off; t = 15 s circle R = 0.8 m at 0.8 m; t = 30 s
line alpha_F = pi/4; t = 50 s sector alpha_S = 3 pi/2; end at 70 s.
"""

from __future__ import annotations

import logging
import math
import sys
import threading
import time
from dataclasses import dataclass

from uavswarm.core.formation import Formation, Shape
from uavswarm.operator.observer import SwarmObserver
from uavswarm.operator.report import Phase, RunReport, evaluate

LOG = logging.getLogger("operator")


@dataclass(frozen=True, slots=True)
class ScenarioParams:
    radius: float = 0.8
    altitude: float = 0.8
    target: tuple[float, float] = (0.0, 0.0)
    line_alpha: float = math.pi / 4
    sector_alpha: float = 3 * math.pi / 2


@dataclass(frozen=True, slots=True)
class Scenario:
    name: str
    events: tuple[tuple[float, Formation], ...]
    """(time after the start [s], formation) in time order."""
    end: float
    """Duration [s]."""


def paper_2(p: ScenarioParams = ScenarioParams()) -> Scenario:
    def f(shape: Shape, alpha: float = 0.0) -> Formation:
        return Formation(shape=shape, radius=p.radius, alpha=alpha, target=p.target, altitude=p.altitude)

    return Scenario(
        name="paper-2",
        events=(
            (15.0, f(Shape.CIRCLE)),
            (30.0, f(Shape.LINE, p.line_alpha)),
            (50.0, f(Shape.SECTOR, p.sector_alpha)),
        ),
        end=70.0,
    )


SCENARIOS = {"paper-2": paper_2}


def run_scenario(
    observer: SwarmObserver,
    scenario: Scenario,
    stop: threading.Event,
    *,
    progress: bool = True,
) -> RunReport:
    """Play the timeline against the swarm, then report."""
    observer.record = True
    start = time.monotonic()
    phases: list[Phase] = []
    pending = list(scenario.events)
    end = scenario.end
    next_progress = 0.0
    while not stop.is_set():
        t = time.monotonic() - start
        if pending and t >= pending[0][0]:
            _, formation = pending.pop(0)
            cmd = observer.command(formation)
            if phases:
                phases[-1] = Phase(phases[-1].start, t, phases[-1].command)
            phases.append(Phase(start=t, end=end, command=cmd))
            LOG.info(
                "t=%5.1f s: %s R=%.3f alpha=%.3f (epoch %d)",
                t,
                formation.shape.value,
                formation.radius,
                formation.alpha,
                cmd.epoch,
            )
        if t >= end:
            break
        if progress and t >= next_progress:
            _print_progress(observer, t, end)
            next_progress += 5.0
        stop.wait(0.02)
    if phases:
        phases[-1] = Phase(phases[-1].start, min(time.monotonic() - start, end), phases[-1].command)
    truths = [(s.received - start, s.truth) for s in observer.truth_log]
    states = [(t - start, s) for t, s in observer.state_log]
    return evaluate(scenario.name, phases, truths, states)


def _print_progress(observer: SwarmObserver, t: float, end: float) -> None:
    states = observer.live_states()
    modes: dict[str, int] = {}
    for s in states.values():
        modes[s.mode.value] = modes.get(s.mode.value, 0) + 1
    summary = ", ".join(f"{n} {m}" for m, n in sorted(modes.items())) or "no agent heard"
    print(
        f"[{t:5.1f}/{end:.0f} s] {len(observer.alive_agents)} agents alive: {summary}",
        file=sys.stderr,
        flush=True,
    )
