"""The real-time agent's control time (common/clock.py SourcePacedClock)."""

from __future__ import annotations

import itertools

import pytest

from uavswarm.common.clock import SourcePacedClock

P = 0.01


def run(clock: SourcePacedClock, ticks: int, source: list[float], rate: float = 1.0) -> list[float]:
    """``ticks`` wall periods; the source's time advances ``rate`` periods per tick."""
    out = []
    for _ in range(ticks):
        source[0] += rate * P
        out.append(clock.tick(P, source[0]))
    return out


def test_a_source_that_keeps_real_time_gives_the_wall_clock() -> None:
    clock = SourcePacedClock(lead=2 * P, start=100.0)
    src = [5.0]
    times = run(clock, 300, src)
    assert times[-1] == pytest.approx(103.0)
    steps = [b - a for a, b in itertools.pairwise(times)]
    assert min(steps) == pytest.approx(P) and max(steps) == pytest.approx(P)


def test_a_world_at_half_real_time_holds_the_controller_to_its_pace() -> None:
    clock = SourcePacedClock(lead=2 * P, start=0.0)
    src = [0.0]
    times = run(clock, 1000, src, rate=0.5)  # 10 s of wall, 5 s of the world's time
    assert times[-1] == pytest.approx(5.0, abs=3 * P)
    assert times[-1] - times[-201] == pytest.approx(1.0, abs=1e-9)  # its pace, not the wall's


def test_a_stalled_world_stops_the_clock_within_the_lead_then_it_goes_on_from_there() -> None:
    clock = SourcePacedClock(lead=2 * P, start=0.0)
    src = [0.0]
    run(clock, 100, src)
    before = clock.now
    for _ in range(30):  # 0.3 s of wall without a new measurement (still fresh)
        clock.tick(P, src[0])
    assert clock.now == pytest.approx(before + 2 * P)
    after = run(clock, 10, src)
    # No jump for the 0.3 s stall: the world's 0.1 s since, and the lead it ran into.
    assert after[-1] - before == pytest.approx(12 * P)


def test_a_world_catching_up_pulls_the_clock_along() -> None:
    clock = SourcePacedClock(lead=2 * P, start=0.0)
    src = [0.0]
    run(clock, 100, src)
    src[0] += 0.1  # the world steps 100 ms at once, from 1.0 s to 1.1 s
    times = [clock.tick(P, src[0]) for _ in range(12)]
    # Two wall periods a tick (the controller's dt) up to the lead behind it, then the
    # wall's pace up to the lead past it.
    assert times[:5] == pytest.approx([1.02, 1.04, 1.06, 1.08, 1.09])
    assert times[-1] == pytest.approx(1.12)


def test_without_measurements_it_follows_the_wall_and_re_anchors_after() -> None:
    clock = SourcePacedClock(lead=2 * P, start=0.0)
    for _ in range(50):
        clock.tick(P, None)
    assert clock.now == pytest.approx(0.5)
    src = [3.0]  # a world that resumes (or a new one) at its own time
    times = run(clock, 10, src)
    assert times[0] == pytest.approx(0.51) and times[-1] == pytest.approx(0.6)


def test_a_restarted_world_re_anchors_instead_of_holding_the_clock() -> None:
    clock = SourcePacedClock(lead=2 * P, start=0.0)
    src = [40.0]
    run(clock, 100, src)
    before = clock.now
    src[0] = 0.0  # a new world starts at t = 0
    times = run(clock, 10, src)
    assert times[-1] - before == pytest.approx(10 * P)


def test_a_frozen_process_sees_the_whole_gap() -> None:
    """A SIGSTOP of the agent: the wall and the world both went on; the gap shows, as
    AgentController needs to rejoin (FROZEN_GAP)."""
    clock = SourcePacedClock(lead=2 * P, start=0.0)
    src = [0.0]
    run(clock, 100, src)
    before = clock.now
    src[0] += 3.0
    assert clock.tick(3.0, src[0]) - before == pytest.approx(3.0)


def test_it_never_goes_back_and_refuses_a_bad_lead() -> None:
    clock = SourcePacedClock(lead=2 * P, start=0.0)
    src = [0.0]
    run(clock, 100, src)
    before = clock.now
    assert clock.tick(-1.0, src[0]) >= before
    with pytest.raises(ValueError, match="lead must be positive"):
        SourcePacedClock(lead=0.0)


def test_it_says_when_the_source_runs_behind_real_time() -> None:
    """A source at real time is not behind, nor one late now and then (its next
    measurement makes up the time); at half real time (a period of its time every
    other wall period) it is, at the pace 0.5; caught up, no longer; gone, reset."""
    clock = SourcePacedClock(lead=2 * P)
    src = [0.0]
    run(clock, 100, src)
    assert not clock.behind and clock.pace == pytest.approx(1.0, abs=1e-3)
    for k in range(200):
        if k % 10 != 3:  # one tick in ten finds no new measurement, the next finds two
            src[0] += P if k % 10 != 4 else 2 * P
        clock.tick(P, src[0])
    assert not clock.behind and clock.pace == pytest.approx(1.0, abs=1e-3)
    for k in range(100):
        if k % 2:
            src[0] += P
        clock.tick(P, src[0])
    assert clock.behind and clock.pace == pytest.approx(0.5, abs=0.01)
    run(clock, 100, src)
    assert not clock.behind
    clock.tick(P, None)
    assert not clock.behind and clock.pace == 1.0
