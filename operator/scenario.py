"""Scenarios run against a live swarm over zenoh; the timelines are in
core/timelines.py, shared with the in-process simulator."""

from __future__ import annotations

import logging
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import replace

from uavswarm.core.formation import Formation
from uavswarm.core.timelines import SCENARIOS, Fault, Scenario, ScenarioParams
from uavswarm.core.types import AgentState, FaultCommand, Truth
from uavswarm.operator.observer import EpochsExhaustedError, SwarmObserver
from uavswarm.operator.verdict import Phase, RunReport, evaluate
from uavswarm.record.flightlog import FlightLog

__all__ = ["SCENARIOS", "Scenario", "ScenarioParams", "WorldStalledError", "run_scenario"]

LOG = logging.getLogger("operator")


class _SimClock:
    """The world's simulated time, as its ground truth reports it [s]."""

    def __init__(self, observer: SwarmObserver) -> None:
        self.observer = observer

    def __call__(self) -> float:
        truth = self.observer.truth
        return truth.truth.t if truth is not None else 0.0


def _later_than(clock: Callable[[], float], t: float) -> Callable[[SwarmObserver], bool]:
    return lambda _o: clock() > t


WORLD_STALL = 10.0
"""A timeline on the world's time gives up when that time has not moved for this long [s]."""


class WorldStalledError(RuntimeError):
    """No ground truth came from the world for a scenario to run on its time."""


def run_scenario(
    observer: SwarmObserver,
    scenario: Scenario,
    stop: threading.Event,
    *,
    progress: bool = True,
    sim_clock: bool = False,
) -> tuple[RunReport, FlightLog]:
    """Play the timeline against the swarm, then report; also the run's flight log.

    ``sim_clock``: the timeline runs on the world's simulated time, and the recorded
    truths and states are placed on it too, so that the report means the same
    whatever the run's speed: a lockstep run, or a real-time one whose world fell
    behind on a loaded machine (its phases keep their simulated length). The
    report's ``real_time_factor`` says how fast that time went. Otherwise (no
    world: real vehicles) on the monotonic clock. Raises ``WorldStalledError`` when no
    ground truth comes in 30 s. A ``stop`` before the timeline's end ends it there, and
    so does the world's time stopped for ``WORLD_STALL`` seconds: the report is
    ``interrupted`` (what was flown, never a pass), and ``stalled`` says why in the
    second case, as when the swarm applies the largest formation epoch there is and no
    command of the timeline can supersede it (``EpochsExhaustedError``).
    """
    observer.record = True
    clock = _SimClock(observer) if sim_clock else time.monotonic
    # A stop meanwhile ends the wait at once: the report is then interrupted before the first command.
    if sim_clock and not observer.wait_until(lambda o: o.truth is not None or stop.is_set(), 30.0):
        raise WorldStalledError("no ground truth from the world in 30 s")
    start = clock()
    wall_start = time.monotonic()
    moved = (start, wall_start)
    phases: list[Phase] = []
    events: list[tuple[float, str]] = []
    pending = list(scenario.events)
    end = scenario.end
    next_progress = 0.0
    finished = False
    stalled: str | None = None
    while not stop.is_set():
        t = clock() - start
        if pending and t >= pending[0][0]:
            try:
                _play(observer, pending.pop(0)[1], t, end, phases, events)
            except EpochsExhaustedError as exc:
                # No command can supersede the swarm's: the timeline cannot go on, and
                # what was flown is reported and recorded, as when the world stalls.
                stalled = str(exc)
                LOG.warning("%s: the scenario ends there", stalled)
                break
        if t >= end:
            finished = True
            break
        if progress and t >= next_progress:
            _print_progress(observer, t, end)
            next_progress += 5.0
        if sim_clock:
            moved = _next_truth(observer, clock, start, t, moved)
            if time.monotonic() - moved[1] > WORLD_STALL:
                stalled = (
                    f"the world's time stopped at t = {moved[0] - start:.1f} s of the scenario "
                    f"for {WORLD_STALL:.0f} s"
                )
                LOG.warning("%s: the scenario ends there", stalled)
                break
        else:
            stop.wait(0.02)
    now = min(clock() - start, end)
    if phases:
        last = phases[-1]
        phases[-1] = Phase(last.start, now, last.command, last.label)
    truths, states = _recorded(observer, start, sim_clock)
    # A stop or a stall before the timeline's end is not its end: the report says so, and never passes.
    report = evaluate(scenario.name, phases, truths, states)
    report = replace(report, interrupted=not finished, stalled=stalled)
    if not finished:
        events.append((now, "interrupted" if stalled is None else "stalled"))
    if sim_clock:
        wall = time.monotonic() - wall_start
        report = replace(report, real_time_factor=(clock() - start) / wall if wall > 0 else None)
    return report, FlightLog.from_run(scenario.name, phases, truths, states, events)


def _play(
    observer: SwarmObserver,
    event: Formation | Fault,
    t: float,
    end: float,
    phases: list[Phase],
    events: list[tuple[float, str]],
) -> None:
    """Send ``event`` at ``t`` [s] of the scenario; a formation, or a fault once one is
    flown, starts a phase (the one before ends at ``t``)."""
    if isinstance(event, Fault):
        observer.fault(FaultCommand(action=event.action, id=event.id))
        LOG.info("t=%5.1f s: %s %d", t, event.action.value, event.id)
        if not phases:
            return
        cmd = phases[-1].command
        label = f"{event.action.value} {event.id}"
        events.append((t, f"UAV {event.id}: {event.action.value}"))
    else:
        cmd = observer.command(event)
        LOG.info("t=%5.1f s: %s (epoch %d)", t, event, cmd.epoch)
        label = event.shape.value
        events.append((t, f"formation {event.shape.value} R={event.radius:g} (epoch {cmd.epoch})"))
    if phases:
        phases[-1] = Phase(phases[-1].start, t, phases[-1].command, phases[-1].label)
    phases.append(Phase(start=t, end=end, command=cmd, label=label))


def _next_truth(
    observer: SwarmObserver, clock: Callable[[], float], start: float, t: float, moved: tuple[float, float]
) -> tuple[float, float]:
    """On the world's time, at ``t`` [s] of the scenario: wait for the next ground truth
    (every 20 ms of simulated time), however fast that comes. ``moved``: the world's
    time when it last moved and the wall clock then [s], as it is now."""
    observer.wait_until(_later_than(clock, start + t), 0.1)
    now = clock()
    return (now, time.monotonic()) if now > moved[0] else moved


def _recorded(
    observer: SwarmObserver, start: float, sim_clock: bool
) -> tuple[list[tuple[float, Truth]], list[tuple[float, AgentState]]]:
    """The truths and states the observer recorded, on the scenario's time [s]: the
    world's simulated time with ``sim_clock``, else their receipt's."""
    if sim_clock:
        truths = [(s.truth.t - start, s.truth) for s in observer.truth_log]
        states = [(s.t - start, s) for _, s in observer.state_log]
    else:
        truths = [(s.received - start, s.truth) for s in observer.truth_log]
        states = [(t - start, s) for t, s in observer.state_log]
    return truths, states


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
