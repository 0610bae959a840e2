"""Scenarios: the paper's timelines, run against a live swarm over zenoh.

paper-1 (Section VI-B): take-off; t = 15 s circle R = 0.8 m at 0.9 m; t = 30 s
UAV 1 fails; t = 50 s it recovers; end at 70 s.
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

from uavswarm.common import messages as msg
from uavswarm.core.formation import Formation, Shape
from uavswarm.operator.observer import SwarmObserver
from uavswarm.operator.report import Phase, RunReport, evaluate

LOG = logging.getLogger("operator")


@dataclass(frozen=True, slots=True)
class Fault:
    action: msg.FaultAction
    id: int


@dataclass(frozen=True, slots=True)
class ScenarioParams:
    radius: float = 0.8
    altitude: float | None = None
    """Hover altitude [m]; None: the paper's (0.9 m in scenario 1, 0.8 m in scenario 2)."""
    target: tuple[float, float] = (0.0, 0.0)
    line_alpha: float = math.pi / 4
    sector_alpha: float = 3 * math.pi / 2
    fail_id: int = 1
    """The UAV that leaves in scenario 1."""


@dataclass(frozen=True, slots=True)
class Scenario:
    name: str
    events: tuple[tuple[float, Formation | Fault], ...]
    """(time after the start [s], formation or fault) in time order."""
    end: float
    """Duration [s]."""


def paper_1(p: ScenarioParams = ScenarioParams()) -> Scenario:
    altitude = 0.9 if p.altitude is None else p.altitude
    circle = Formation(shape=Shape.CIRCLE, radius=p.radius, target=p.target, altitude=altitude)
    return Scenario(
        name="paper-1",
        events=(
            (15.0, circle),
            (30.0, Fault(msg.FaultAction.FAIL, p.fail_id)),
            (50.0, Fault(msg.FaultAction.RECOVER, p.fail_id)),
        ),
        end=70.0,
    )


def paper_2(p: ScenarioParams = ScenarioParams()) -> Scenario:
    altitude = 0.8 if p.altitude is None else p.altitude

    def f(shape: Shape, alpha: float = 0.0) -> Formation:
        return Formation(shape=shape, radius=p.radius, alpha=alpha, target=p.target, altitude=altitude)

    return Scenario(
        name="paper-2",
        events=(
            (15.0, f(Shape.CIRCLE)),
            (30.0, f(Shape.LINE, p.line_alpha)),
            (50.0, f(Shape.SECTOR, p.sector_alpha)),
        ),
        end=70.0,
    )


SCENARIOS = {"paper-1": paper_1, "paper-2": paper_2}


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
            _, event = pending.pop(0)
            if isinstance(event, Fault):
                observer.fault(msg.FaultCommand(action=event.action, id=event.id))
                LOG.info("t=%5.1f s: %s %d", t, event.action.value, event.id)
                if not phases:
                    continue
                cmd = phases[-1].command
                label = f"{event.action.value} {event.id}"
            else:
                cmd = observer.command(event)
                LOG.info("t=%5.1f s: %s (epoch %d)", t, event, cmd.epoch)
                label = event.shape.value
            if phases:
                phases[-1] = Phase(phases[-1].start, t, phases[-1].command, phases[-1].label)
            phases.append(Phase(start=t, end=end, command=cmd, label=label))
        if t >= end:
            break
        if progress and t >= next_progress:
            _print_progress(observer, t, end)
            next_progress += 5.0
        stop.wait(0.02)
    if phases:
        last = phases[-1]
        phases[-1] = Phase(last.start, min(time.monotonic() - start, end), last.command, last.label)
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
