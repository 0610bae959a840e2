"""How the swarm keeps time, from its processes' diagnostics (operator/timing.py): the
figures ``operator status``, ``operator up`` and ``operator bench`` give, on synthetic
diagnostics (no processes)."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from uavswarm.common.diagnostics import AnswerStats, Diagnostics, LatencyStats
from uavswarm.operator import timing

from .benchsamples import ticks


def world(sim_time: float, window: float = 1.0, answers: AnswerStats | None = None) -> Diagnostics:
    return Diagnostics(
        "world", 0, (), ticks=ticks(0.01, 0.012, 0, window=window), sim_time=sim_time, answers=answers
    )


def agent(i: int, late: int, count: int = 100) -> Diagnostics:
    return Diagnostics(
        "agent",
        i,
        (),
        ticks=ticks(0.010, 0.013, late=late, count=count),
        radio_latency=LatencyStats(count=500, p50=0.012, p99=0.026 + 0.001 * i, max=0.05),
    )


def test_world_pace_is_simulated_time_over_the_worlds_own_windows() -> None:
    # Simulated 1 s -> 3 s over the two windows after the first, 2 s of wall each.
    assert timing.world_pace([world(1.0), world(2.0, 2.0), world(3.0, 2.0)]) == pytest.approx(0.5)
    assert timing.world_summary([world(1.0), world(1.93)])["real_time_factor"] == pytest.approx(0.93)
    # Not known from one window, nor across a world started again (its time went back).
    assert math.isnan(timing.world_pace([world(5.0)]))
    assert math.isnan(timing.world_pace([world(30.0), world(0.8)]))
    # A window without the world's ticks (its loop not yet started) does not count.
    untimed = Diagnostics("world", 0, (), sim_time=2.0)
    assert math.isnan(timing.world_pace([untimed, world(2.5)]))


def test_a_world_behind_real_time_does_not_hold_it() -> None:
    answers = AnswerStats(fresh=46, late=50, stale=4, waits=7, waited=0.07, gave_up=0)
    t = timing.swarm_timing(
        {1: agent(1, 0), 2: agent(2, 1), 3: agent(3, 0)},
        [world(10.0), world(10.93, answers=answers)],
    )
    assert t["clock"] == "realtime"
    assert t["world"]["real_time_factor"] == pytest.approx(0.93)
    assert t["agents"]["agents_reporting"] == 3
    assert t["agents"]["late_fraction_worst_agent"] == pytest.approx(0.01)
    assert t["controls"]["stale_fraction"] == pytest.approx(0.04)
    assert t["held"] is False
    line = timing.render(t)
    assert line.startswith("real time not held: world 0.93x real time; ticks p50 10.00 ms")
    assert "late 0.33 % (1.00 % in the worst agent)" in line
    assert "radio p50 / p99 12.0 / 28.0 ms" in line
    assert "on the answer to their measurement 46.0 %, to the one before 50.0 %, older 4.0 %" in line
    assert "round trip" not in line  # a world that timed none
    json.dumps(t, allow_nan=False)  # what status --json prints: no NaN


def test_the_answers_round_trips_name_the_slowest_vehicle() -> None:
    def answers(p50: float, p99: float, most: float, slowest: int) -> AnswerStats:
        trips = LatencyStats(count=3000, p50=p50, p99=p99, max=most)
        return AnswerStats(46, 50, 0, 700, 8.0, 0, round_trip=trips, slowest=slowest)

    windows = [
        answers(0.012, 0.021, 0.024, 9),
        answers(0.014, 0.023, 0.031, 17),
        answers(0.013, 0.022, 0.025, 3),
    ]
    c = timing.controls_summary([Diagnostics("world", 0, (), answers=a) for a in windows])
    assert c is not None
    assert (c["round_trip_p50_ms"], c["round_trip_p99_ms"]) == (13.0, 22.0)  # medians over windows
    assert (c["round_trip_max_ms"], c["slowest"]) == (31.0, 17)  # the longest, and whose
    t = timing.swarm_timing({1: agent(1, 0)}, [world(10.0), world(10.85, answers=windows[1])])
    line = timing.render(t)
    assert "answers' round trip p50 / p99 14.0 / 23.0 ms, the slowest 31.0 ms (vehicle 17)" in line


def test_real_time_held_needs_the_pace_and_every_agents_ticks() -> None:
    answers = AnswerStats(fresh=100, late=0, stale=0, waits=0, waited=0.0, gave_up=0)
    worlds = [world(10.0), world(11.0, answers=answers)]
    assert timing.swarm_timing({1: agent(1, 0), 2: agent(2, 1)}, worlds)["held"] is True
    # One agent with 2 % of its ticks late: not held, with the world at real time.
    t = timing.swarm_timing({1: agent(1, 0), 2: agent(2, 2)}, worlds)
    assert t["held"] is False
    assert timing.render(t).startswith("real time not held: world 1.00x real time")


def test_lockstep_and_a_swarm_not_yet_heard() -> None:
    # A world in lockstep counts no answers: its pace is x real time, real time is not the question.
    t = timing.swarm_timing({1: agent(1, 0)}, [world(0.0), world(10.6)])
    assert (t["clock"], t["held"], t["controls"]) == ("lockstep", None, None)
    assert timing.render(t).startswith("lockstep: world 10.60x real time; ticks p50")
    # The world's first window only: its pace is not known yet, and nothing is judged.
    answers = AnswerStats(fresh=1, late=0, stale=0, waits=0, waited=0.0, gave_up=0)
    t = timing.swarm_timing({1: agent(1, 0)}, [world(3.0, answers=answers)])
    assert t["world"]["real_time_factor"] is None and t["held"] is None
    assert timing.render(t).startswith("realtime: ticks p50")
    # Nothing heard: no world, no agent's diagnostics.
    t = timing.swarm_timing({}, [])
    assert (t["clock"], t["world"], t["held"]) == (None, None, None)
    assert t["agents"]["late_fraction_worst_agent"] is None
    assert timing.render(t) == "timing: no diagnostics yet"
    json.dumps(t, allow_nan=False)


def test_brief_says_whether_real_time_holds_once_the_pace_is_known() -> None:
    answers = AnswerStats(fresh=46, late=50, stale=4, waits=7, waited=0.07, gave_up=0)
    behind = timing.swarm_timing({1: agent(1, 2)}, [world(10.0), world(10.44, answers=answers)])
    assert (
        timing.brief(behind)
        == "real time not held (world 0.44x real time, 2.00 % late ticks in the worst agent)"
    )
    lockstep = timing.swarm_timing({1: agent(1, 0)}, [world(0.0), world(10.6)])
    assert timing.brief(lockstep) == "world 10.60x real time, 0.00 % late ticks in the worst agent"
    assert timing.brief(timing.swarm_timing({1: agent(1, 0)}, [world(3.0)])) == ""


def test_the_hint_comes_once_after_three_readings_of_real_time_not_held() -> None:
    answers = AnswerStats(fresh=46, late=50, stale=4, waits=7, waited=0.07, gave_up=0)
    behind = timing.swarm_timing({1: agent(1, 0)}, [world(10.0), world(10.8, answers=answers)])
    on_time = timing.swarm_timing({1: agent(1, 0)}, [world(10.0), world(11.0, answers=answers)])
    hint = timing.Hint()
    # Two behind, one on time: the run starts again.
    assert [hint.after(t, 32) for t in (behind, behind, on_time, behind, behind)] == [None] * 5
    said = hint.after(behind, 32)
    assert said is not None and said.startswith("this machine does not keep 32 agents in real time")
    assert "--clock lockstep" in said
    assert "round trip" not in said  # a world that timed none
    assert [hint.after(behind, 32) for _ in range(4)] == [None] * 4  # once
    trips = LatencyStats(count=3000, p50=0.015, p99=0.0298, max=0.039)
    timed = dataclasses.replace(answers, round_trip=trips, slowest=13)
    slow = timing.swarm_timing({1: agent(1, 0)}, [world(10.0), world(10.8, answers=timed)])
    hint = timing.Hint()
    said = [hint.after(slow, 32) for _ in range(3)][-1]
    assert said is not None
    assert (
        "round trips reach 30 ms (p99, vehicle 13 the slowest), where real time needs them within two periods"
        in said
    )
