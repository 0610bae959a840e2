"""The grace ``operator up`` gives its processes to stop (operator/launcher.py ``Grace``):
of the wall clock, or of the world's simulated time while that clock moves."""

from __future__ import annotations

from uavswarm.operator.launcher import Grace


class Clocks:
    """A wall clock and a world's clock the test moves by hand."""

    def __init__(self) -> None:
        self.wall = 100.0
        self.sim = 7.0


def test_a_wall_grace_ends_after_its_seconds() -> None:
    c = Clocks()
    grace = Grace(20.0, wall=lambda: c.wall)
    c.wall += 19.9
    assert not grace.over()
    c.wall += 0.1
    assert grace.over()


def test_a_grace_on_the_worlds_clock_lasts_while_it_moves() -> None:
    """A world at 1/16 of real time: 20 s of its time take 320 s of wall clock."""
    c = Clocks()
    grace = Grace(20.0, clock=lambda: c.sim, wall=lambda: c.wall)
    for _ in range(319):
        c.wall += 1.0
        c.sim += 0.0625
        assert not grace.over()
    c.wall += 1.0
    c.sim += 0.0625
    assert grace.over()  # 20 s of the world's time


def test_a_stopped_world_clock_ends_the_grace_after_its_seconds_of_wall() -> None:
    c = Clocks()
    grace = Grace(20.0, clock=lambda: c.sim, wall=lambda: c.wall)
    c.wall += 5.0
    c.sim += 1.0
    assert not grace.over()
    c.wall += 19.9  # the world's clock has stopped (the world is gone or stuck)
    assert not grace.over()
    c.wall += 0.1
    assert grace.over()
    assert "20 s of the world's time" in grace.describe()
