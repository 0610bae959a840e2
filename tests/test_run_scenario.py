"""The scenario's timeline (operator/scenario.py) against a fake observer: how it ends."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import pytest

from uavswarm.core.formation import Formation, Shape
from uavswarm.core.types import AgentState, FaultCommand, FormationCommand, Truth
from uavswarm.operator import scenario as scenario_module
from uavswarm.operator.observer import EpochsExhaustedError, TruthSample
from uavswarm.operator.scenario import Scenario, run_scenario

CIRCLE = Formation(shape=Shape.CIRCLE, radius=0.8)
LINE = Formation(shape=Shape.LINE, radius=0.8)


class FakeObserver:
    """What run_scenario reads and calls of a SwarmObserver, with no swarm behind it."""

    def __init__(self) -> None:
        self.record = False
        self.truth = None
        self.truth_log: list[object] = []
        self.state_log: list[tuple[float, AgentState]] = []
        self.alive_agents: set[int] = set()
        self.epoch = 0

    def command(self, formation: Formation) -> FormationCommand:
        self.epoch += 1
        return FormationCommand(epoch=self.epoch, formation=formation)

    def fault(self, cmd: FaultCommand) -> None:
        pass

    def wait_until(self, predicate: Callable[[FakeObserver], bool], timeout: float) -> bool:
        return predicate(self)

    def live_states(self) -> dict[int, AgentState]:
        return {}


def test_a_stop_before_the_timeline_ends_is_an_interruption_never_a_pass() -> None:
    scenario = Scenario(name="x", events=((0.0, CIRCLE), (60.0, LINE)), end=120.0)
    stop = threading.Event()
    threading.Timer(0.3, stop.set).start()
    began = time.monotonic()
    report, flight = run_scenario(FakeObserver(), scenario, stop, progress=False)  # type: ignore[arg-type]
    assert time.monotonic() - began < 5.0
    assert report.interrupted and not report.passed
    assert [p.label for p in report.phases] == ["circle"] and report.phases[0].end < 5.0
    assert report.to_json()["interrupted"] is True and report.to_json()["passed"] is False
    assert "INTERRUPTED" in report.render() and "PASS" not in report.render()
    assert "phases flown: circle" in report.render()
    assert flight.events[-1][1] == "interrupted"


def test_a_timeline_run_to_its_end_is_not_interrupted() -> None:
    scenario = Scenario(name="x", events=((0.0, CIRCLE),), end=0.2)
    report, flight = run_scenario(FakeObserver(), scenario, threading.Event(), progress=False)  # type: ignore[arg-type]
    assert not report.interrupted and report.to_json()["interrupted"] is False
    assert "INTERRUPTED" not in report.render()
    assert all(text != "interrupted" for _, text in flight.events)


class ExhaustedObserver(FakeObserver):
    """A swarm that applies the largest epoch there is once the first command is in."""

    def command(self, formation: Formation) -> FormationCommand:
        if self.epoch:
            raise EpochsExhaustedError("the swarm applies formation epoch 9, the largest there is")
        return super().command(formation)


def test_a_swarm_that_takes_no_new_command_ends_the_timeline_stalled_with_what_was_flown() -> None:
    """The report and the flight of the phases flown, not an exception that loses them."""
    scenario = Scenario(name="x", events=((0.0, CIRCLE), (0.1, LINE)), end=60.0)
    began = time.monotonic()
    report, flight = run_scenario(ExhaustedObserver(), scenario, threading.Event(), progress=False)  # type: ignore[arg-type]
    assert time.monotonic() - began < 5.0
    assert report.interrupted and not report.passed
    assert report.stalled is not None and "the largest there is" in report.stalled
    assert [p.label for p in report.phases] == ["circle"]
    assert "STALLED" in report.render()
    assert flight.events[-1][1] == "stalled"


def test_a_stop_while_waiting_for_the_worlds_first_truth_ends_the_wait_at_once() -> None:
    """On the world's time, with no truth yet: a signal then is an interruption before
    the first command, not 30 s of waiting and a stalled world."""
    scenario = Scenario(name="x", events=((3.0, CIRCLE),), end=60.0)
    stop = threading.Event()
    stop.set()
    report, _ = run_scenario(FakeObserver(), scenario, stop, progress=False, sim_clock=True)  # type: ignore[arg-type]
    assert report.interrupted and report.phases == []
    assert "INTERRUPTED before the first command" in report.render()


def test_a_world_whose_time_stops_ends_the_timeline_stalled_with_what_was_flown(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The world's time held at 5 s from the start: the circle is commanded at 0, then
    the stall ends the timeline there, reported (never a pass) rather than raised."""
    monkeypatch.setattr(scenario_module, "WORLD_STALL", 0.3)
    observer = FakeObserver()
    frozen = Truth(t=5.0, vehicles=(), links=())
    observer.truth = TruthSample(received=0.0, truth=frozen)  # type: ignore[assignment]
    observer.truth_log = [observer.truth]
    scenario = Scenario(name="x", events=((0.0, CIRCLE), (60.0, LINE)), end=120.0)
    began = time.monotonic()
    report, flight = run_scenario(observer, scenario, threading.Event(), progress=False, sim_clock=True)  # type: ignore[arg-type]
    assert 0.3 <= time.monotonic() - began < 5.0
    assert report.interrupted and not report.passed
    assert report.stalled == "the world's time stopped at t = 0.0 s of the scenario for 0 s"
    assert report.to_json()["stalled"] == report.stalled and report.to_json()["passed"] is False
    assert [p.label for p in report.phases] == ["circle"]
    assert report.verdict() == "STALLED at t = 0.0 s (phases flown: circle; the last cut short)"
    assert "PASS" not in report.render() and "INTERRUPTED" not in report.render()
    assert flight.events[-1] == (0.0, "stalled") and len(flight.truth) == 1


def test_a_stop_is_not_a_stall() -> None:
    scenario = Scenario(name="x", events=((0.0, CIRCLE),), end=60.0)
    stop = threading.Event()
    threading.Timer(0.2, stop.set).start()
    report, flight = run_scenario(FakeObserver(), scenario, stop, progress=False)  # type: ignore[arg-type]
    assert report.interrupted and report.stalled is None and report.to_json()["stalled"] is None
    assert flight.events[-1][1] == "interrupted"
