"""Real time: which measurement each vehicle's control answers, and the world's bounded
wait for the answers it is missing before it flies a period (world/answers.py, and
world/realtime.py ``await_answers`` fed as zenoh's control queue feeds it)."""

from __future__ import annotations

import threading
from collections import deque
from typing import Any, cast

import pytest

from uavswarm.common import messages as msg
from uavswarm.common.keys import Keys
from uavswarm.core.types import ControlInput
from uavswarm.operator import cli as operator_cli
from uavswarm.operator import up
from uavswarm.world.answers import Answers
from uavswarm.world.node import WorldNode
from uavswarm.world.options import WorldNodeOptions
from uavswarm.world.realtime import await_answers, note_published, run_realtime
from uavswarm.world.sim import World, WorldConfig

from .fakes import FakePayload, FakeSample

KEYS = Keys("t")
CLIMB = (0.0, 0.0, 0.0, 1.0)
"""A thrust above the Mambo's hover thrust: the vehicle takes off, so it is flying."""


def test_fresh_late_and_stale_periods_are_counted_per_flying_vehicle() -> None:
    a = Answers()
    a.published(0.00, [1, 2])  # the first measurement: no period flown before it
    a.answered(1, 0.00)
    a.published(0.01, [1, 2])  # 1 fresh; 2 never answered: stale
    a.answered(2, 0.00)  # 2's answer to 0.00 comes after 0.01 went out
    a.answered(1, 0.01)
    a.published(0.02, [1, 2])  # 1 fresh; 2 flew on its answer to the one before: late
    a.answered(2, 0.02)
    a.answered(1, 0.01)  # an older answer changes nothing
    a.published(0.03, [1, 2, 3])  # 1 late; 2 caught up: fresh; 3 never answered: stale
    a.published(0.04, [1])  # 1's newest answer is two periods old: stale
    stats = a.window()
    assert (stats.fresh, stats.late, stats.stale) == (3, 2, 3)
    assert a.window().fresh == 0  # the window is reset


def test_missing_are_the_answers_one_period_behind_from_those_that_gave_the_one_before() -> None:
    a = Answers()
    a.published(0.00, [1, 2, 3, 4])
    for vid in (1, 2, 3):
        a.answered(vid, 0.00)
    a.published(0.01, [1, 2, 3, 4])
    assert a.missing([1, 2, 3, 4]) == set()  # nothing is older than a period yet
    a.published(0.02, [1, 2, 3, 4])
    # Before flying on from 0.02, the answers to 0.01: from 1, 2 and 3, who answered 0.00;
    # 4 never answered and is not waited for.
    assert a.missing([1, 2, 3, 4]) == {1, 2, 3}
    a.answered(1, 0.01)
    assert a.missing([1, 2, 3, 4]) == {2, 3}
    a.answered(2, 0.02)  # an answer to the newest will do
    assert a.missing([1, 2, 3, 4]) == {3}
    a.published(0.03, [1, 2, 3, 4])
    # 3 went silent (killed, frozen): it is not waited for again ...
    assert a.missing([1, 2, 3, 4]) == {1}
    a.answered(3, 0.01)  # ... until it answers the one before after all
    assert a.missing([1, 2, 3, 4]) == {1, 3}
    assert a.missing([1]) == {1}  # only the vehicles flying count


def test_each_answers_round_trip_is_timed_from_its_measurements_put() -> None:
    a = Answers()
    a.published(0.00, [1, 2], wall=10.000)
    a.answered(1, 0.00, 10.004)  # 4 ms after its measurement went out
    a.published(0.01, [1, 2], wall=10.010)
    a.answered(2, 0.00, 10.023)  # 2 answers 0.00 late: 23 ms, over the two periods
    a.answered(1, 0.01, 10.016)  # 6 ms
    a.answered(1, 0.01, 10.019)  # the same answer again: not timed twice
    a.answered(2, 0.01)  # taken with no wall time: noted, not timed
    stats = a.window()
    assert stats.round_trip is not None
    assert stats.round_trip.count == 3
    assert stats.round_trip.max == pytest.approx(0.023)
    assert stats.round_trip.p50 == pytest.approx(0.006)
    assert stats.slowest == 2
    assert (stats.fresh, stats.late, stats.stale) == (1, 0, 1)
    empty = a.window()  # the window is reset
    assert (empty.round_trip, empty.slowest) == (None, None)
    # A measurement put with no wall time times none of its answers.
    a.published(0.02, [1, 2])
    a.answered(1, 0.02, 10.030)
    assert a.window().round_trip is None


def test_an_answer_to_no_measurement_published_is_not_noted() -> None:
    a = Answers()
    a.answered(1, 0.00)  # before any measurement
    a.published(0.00, [1])
    a.answered(1, 1e12)  # far ahead of the world's time: an earlier world's agent, or a bad message
    a.published(0.01, [1])
    a.published(0.02, [1])
    assert a.window().stale == 2  # not fresh: its agent answered nothing
    a.answered(1, 0.01)
    assert a.missing([1]) == set()  # not waited for until it answers one measurement ...
    a.published(0.03, [1])
    assert a.missing([1]) == {1}  # ... and then as any other


class ControlQueue:
    """zenoh's control queue as the real-time loop takes from it: each ``try_recv``
    returns the next sample, or None; a sample scheduled for a later poll waits for it."""

    def __init__(self) -> None:
        self.polls = 0
        self._due: deque[tuple[int, FakeSample]] = deque()

    def add(self, sample: FakeSample, *, at_poll: int = 0) -> None:
        self._due.append((at_poll, sample))

    def try_recv(self) -> FakeSample | None:
        if self._due and self._due[0][0] <= self.polls:
            return self._due.popleft()[1]
        self.polls += 1
        return None


def control(vid: int, t: float) -> FakeSample:
    payload = msg.encode_control_input(ControlInput(id=vid, u=CLIMB, t=t))
    return FakeSample(KEYS.vehicle_control(vid), FakePayload(payload))


def behind(answer_wait: float) -> tuple[WorldNode, ControlQueue, float]:
    """A world of 3 behind real time: its agents answered its first measurement (so all
    fly), its third just published; with the time of the second, whose answers are due."""
    world = World(WorldConfig(agents=3))
    node = WorldNode(cast(Any, None), KEYS, world, WorldNodeOptions(answer_wait=answer_wait))
    queue = ControlQueue()
    node._control_queue = cast(Any, queue)
    note_published(node)
    for vid in world.ids:
        queue.add(control(vid, world.t))
    node.take_controls()
    assert world.flying() == [1, 2, 3]
    world.advance(5)
    note_published(node)
    due = world.t
    world.advance(5)
    note_published(node)
    return node, queue, due


def test_the_world_waits_for_the_answers_as_they_come() -> None:
    node, queue, due = behind(answer_wait=5.0)
    queue.add(control(1, due))
    queue.add(control(2, due), at_poll=queue.polls + 2)
    queue.add(control(3, node.world.t), at_poll=queue.polls + 4)
    await_answers(node, node.world.flying(), threading.Event())
    stats = node.answers.window()
    assert (stats.waits, stats.gave_up) == (1, 0)
    assert stats.waited < 5.0  # ended by the last answer, not by the bound
    assert not node.answers.missing([1, 2, 3])


def test_no_wait_when_every_answer_is_in() -> None:
    node, queue, due = behind(answer_wait=5.0)
    for vid in (1, 2, 3):
        queue.add(control(vid, due))
    await_answers(node, node.world.flying(), threading.Event())
    assert node.answers.window().waits == 0


def test_a_silent_agent_holds_the_world_for_the_bound_once() -> None:
    node, queue, due = behind(answer_wait=0.02)
    queue.add(control(1, due))
    queue.add(control(2, due))
    await_answers(node, node.world.flying(), threading.Event())  # 3 does not answer
    stats = node.answers.window()
    assert (stats.waits, stats.gave_up) == (1, 1)
    assert stats.waited >= 0.02
    due = node.world.t
    node.world.advance(5)
    note_published(node)
    for vid in (1, 2):
        queue.add(control(vid, due))
    await_answers(node, node.world.flying(), threading.Event())
    assert node.answers.window().waits == 0  # 3 is no longer waited for


def test_no_wait_at_zero() -> None:
    node, queue, _ = behind(answer_wait=0.0)
    polls = queue.polls
    await_answers(node, node.world.flying(), threading.Event())
    assert node.answers.window().waits == 0
    assert queue.polls == polls


def test_answer_wait_out_of_range_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    for bad in (-0.1, 11.0):
        with pytest.raises(ValueError, match="answer wait"):
            WorldNodeOptions(answer_wait=bad)
    for argv, said in (
        (["--answer-wait", "-1"], "--answer-wait: answer wait must be in [0, 10] s, got -1.0"),
        (["--answer-wait", "0.2", "--clock", "lockstep"], "--answer-wait is for --clock realtime"),
    ):
        with pytest.raises(SystemExit) as exit_:
            operator_cli.main(["up", "--agents", "2", *argv])
        assert exit_.value.code == 2
        assert said in capsys.readouterr().err


def test_operator_up_passes_the_answer_wait_to_the_world() -> None:
    args = operator_cli.build_parser().parse_args(["up", "--agents", "2", "--answer-wait", "0"])
    world_args, _, _ = up._process_args(args)
    assert "--answer-wait=0.0" in world_args
    args = operator_cli.build_parser().parse_args(["up", "--agents", "2"])
    assert not any(a.startswith("--answer-wait") for a in up._process_args(args)[0])


def test_the_real_time_loop_waits_for_a_late_answer_at_real_time(monkeypatch: pytest.MonkeyPatch) -> None:
    """At real time too (a world of 3, far from short of CPU), a period is flown only once
    the answers to the measurement before are in: vehicles 1 and 2 answer each
    measurement as it goes out, 3 answers the first three and then falls silent; the
    world waits for 3 once (before the period after the fifth), for the bound, and not
    again. On the loop's real clock: the outcome does not depend on its speed."""
    world = World(WorldConfig(agents=3))
    node = WorldNode(cast(Any, None), KEYS, world, WorldNodeOptions(answer_wait=0.05))
    queue = ControlQueue()
    node._control_queue = cast(Any, queue)
    stop = threading.Event()
    published: list[float] = []

    def publish_period(tick: int | None, now: float) -> None:
        published.append(world.t)
        for vid in (1, 2, 3) if len(published) <= 3 else (1, 2):
            queue.add(control(vid, world.t))
        if len(published) == 12:
            stop.set()

    monkeypatch.setattr(node, "publish_period", publish_period)
    monkeypatch.setattr(node, "publish_truth", lambda: None)
    monkeypatch.setattr(node, "diagnostics", lambda now: None)
    worker = threading.Thread(target=run_realtime, args=(node, stop), daemon=True)
    worker.start()
    worker.join(timeout=10.0)
    assert not worker.is_alive(), "the real-time loop did not stop"
    assert len(published) >= 12
    stats = node.answers.window()
    assert (stats.waits, stats.gave_up) == (1, 1)  # 3, at the fifth measurement
    assert stats.waited >= 0.05
