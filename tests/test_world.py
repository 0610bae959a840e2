"""The world's pure simulation: failsafe, ground, radio links and failures."""

from __future__ import annotations

import logging
import math
import random

import numpy as np
import pytest

from uavswarm.common import messages as msg
from uavswarm.core.autopilot import autopilot_steps
from uavswarm.core.jit import interpreted
from uavswarm.core.radio import RadioParams, link_matrix
from uavswarm.core.types import VehicleStatus
from uavswarm.core.vehicles import MAMBO
from uavswarm.world.layout import RANDOM_SEPARATION, Layout, initial_positions
from uavswarm.world.sim import World, WorldConfig

HOVER = (0.0, 0.0, 0.0, MAMBO.hover_thrust)
CLIMB = (0.0, 0.0, 0.0, 1.3 * MAMBO.hover_thrust)


def fly(world: World, vid: int, seconds: float, u: tuple[float, float, float, float]) -> None:
    for _ in range(round(seconds / world.dt)):
        world.apply_control(vid, u)
        world.step()


def test_takes_off_on_thrust_and_lands_itself_without_commands() -> None:
    w = World(WorldConfig(agents=1))
    assert w.status == [VehicleStatus.LANDED]
    fly(w, 1, 0.6, CLIMB)
    fly(w, 1, 1.0, HOVER)
    assert w.status[0] is VehicleStatus.FLYING and w.fleet.pos[0, 2] > 0.3
    # Commands stop: after the 0.5 s failsafe timeout the autopilot lands it.
    t_stop = w.t
    while w.status[0] is VehicleStatus.FLYING:
        w.step()
    assert w.t - t_stop == pytest.approx(0.5, abs=2 * w.dt)
    assert w.status[0] is VehicleStatus.LANDING
    for _ in range(round(10.0 / w.dt)):
        w.step()
    assert w.status[0] is VehicleStatus.LANDED and w.fleet.pos[0, 2] == 0.0


def test_radio_links_are_2d_range_limited() -> None:
    xy = np.array([[0.0, 0.0], [1.9, 0.0], [2.1, 0.0], [0.0, 1.0]])
    links = link_matrix(xy, np.ones(4, dtype=bool), 2.0)
    assert links[0, 1] and not links[0, 2] and links[1, 2] and links[0, 3]
    assert not links.diagonal().any() and (links == links.T).all()
    down = link_matrix(xy, np.array([True, False, True, True]), 2.0)
    assert not down[0, 1] and not down[1].any()


def test_the_worlds_receivers_and_truth_links_follow_the_range_rule() -> None:
    w = World(WorldConfig(agents=12, layout=Layout.RANDOM, seed=5, radio=RadioParams(rho_comm=1.5)))
    w.fail(4)
    xy = w.fleet.pos[:, :2]
    expected = {
        i: tuple(j for j in w.ids if j not in (i, 4) and i != 4 and math.dist(xy[i - 1], xy[j - 1]) < 1.5)
        for i in w.ids
    }
    assert w.receivers() == expected
    assert set(w.truth().links) == {(i, j) for i, js in expected.items() for j in js if i < j}
    assert w.receivers(alive={1, 2, 3})[1] == tuple(j for j in expected[1] if j in (2, 3))


def test_failed_vehicle_has_no_links_and_ignores_commands() -> None:
    w = World(WorldConfig(agents=3, layout=Layout.GRID))
    assert w.links().sum() > 0
    w.fail(2)
    links = w.links()
    assert not links[1].any() and not links[:, 1].any()
    w.apply_control(2, CLIMB)
    w.step()
    assert w.status[1] is VehicleStatus.FAILED and w.fleet.pos[1, 2] == 0.0
    truth = w.truth()
    assert all(2 not in pair for pair in truth.links)
    assert truth.vehicles[1].status is VehicleStatus.FAILED


def test_links_only_between_live_agents() -> None:
    w = World(WorldConfig(agents=3, layout=Layout.GRID))
    links = w.links(alive={1, 3})
    assert not links[1].any()


def test_receivers_and_measurements_agree_with_links_and_measurement() -> None:
    w = World(WorldConfig(agents=9, layout=Layout.RANDOM, seed=3))
    fly(w, 4, 0.3, CLIMB)
    w.fail(6)
    alive = {1, 2, 3, 4, 5, 6, 8, 9}
    links = w.links(alive)
    expected = {i + 1: tuple(int(j) + 1 for j in np.nonzero(links[i])[0]) for i in range(9)}
    assert w.receivers(alive) == expected
    assert sum(len(r) for r in expected.values()) > 0 and expected[7] == () and expected[6] == ()
    assert w.measurements(tick=5) == [w.measurement(vid, 5) for vid in w.ids if vid != 6]
    assert [m.id for m in w.measurements(only={2, 6, 9})] == [2, 9]
    assert w.measurements()[3].pos[2] > 0.0


@pytest.mark.parametrize("layout", list(Layout))
@pytest.mark.parametrize("n", [1, 3, 4, 6, 16])
def test_layouts_are_separated(layout: Layout, n: int) -> None:
    pts = initial_positions(layout, n, seed=3)
    assert pts.shape == (n, 2)
    if n > 1:
        d = np.linalg.norm(pts[:, None] - pts[None], axis=-1) + np.eye(n) * 10
        assert d.min() >= 0.4


@pytest.mark.parametrize("n", [2, 50, 300])
def test_random_layout_keeps_the_points_of_checking_every_pair(n: int) -> None:
    """The cells only skip points too far to matter: the same draws keep the same points as a
    check against every point kept before."""
    for seed in range(3):
        rng = random.Random(seed)
        half = max(1.5, 0.5 * math.sqrt(n))
        kept: list[tuple[float, float]] = []
        while len(kept) < n:
            p = (rng.uniform(-half, half), rng.uniform(-half, half))
            if all(math.dist(p, q) >= RANDOM_SEPARATION for q in kept):
                kept.append(p)
        assert np.array_equal(initial_positions(Layout.RANDOM, n, seed), np.array(kept))


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="--physics-rate"):
        WorldConfig(agents=2, physics_rate=100.0)
    with pytest.raises(ValueError, match="loss"):
        RadioParams(loss=1.0)
    with pytest.raises(ValueError, match="no vehicle 5"):
        World(WorldConfig(agents=2)).apply_control(5, HOVER)


def test_periodic_clock_keeps_its_rate_and_counts_late_ticks() -> None:
    from uavswarm.common.clock import PeriodicClock

    t = [0.0]
    slept: list[float] = []

    def sleep(d: float) -> None:
        slept.append(d)
        t[0] += d

    clock = PeriodicClock(0.01, now=lambda: t[0], sleep=sleep)
    for _ in range(5):
        t[0] += 0.003  # work of 3 ms per tick: sleeps 7 ms, no drift
        clock.wait()
    assert t[0] == pytest.approx(0.05) and clock.late == 0
    t[0] += 0.05  # a stall of five periods: skip ahead, count it late
    clock.wait()
    assert clock.late == 1
    clock.wait()
    assert t[0] == pytest.approx(round(t[0] / 0.01) * 0.01, abs=1e-9)
    t[0] += 0.0537  # the loop waited on something else: restarted, not late
    clock.restart()
    restarted = t[0]
    clock.wait()
    assert t[0] == restarted and clock.late == 1  # the next tick at once
    clock.wait()
    assert t[0] == pytest.approx(restarted + 0.01)


def _flown(chunk: int) -> tuple[np.ndarray, list[VehicleStatus], float]:
    """Four vehicles: three take off, one of them fails, then all are left to their
    autopilots; the physics advanced ``chunk`` steps at a time."""
    w = World(WorldConfig(agents=4, layout=Layout.GRID))
    for period in range(300):
        if period < 150:
            for vid in (1, 2, 3):
                w.apply_control(vid, CLIMB if period < 40 else (0.02 * vid, -0.01, 0.1, MAMBO.hover_thrust))
        if period == 60:
            w.fail(2)
        for _ in range(5 // chunk):
            w.advance(chunk)
    return np.hstack([w.fleet.pos, w.fleet.vel, w.fleet.euler, w.fleet.rates]), w.status, w.t


def test_advancing_k_steps_at_once_is_k_single_steps(monkeypatch: pytest.MonkeyPatch) -> None:
    one, status_one, t_one = _flown(1)
    five, status_five, t_five = _flown(5)
    assert np.array_equal(one, five) and status_one == status_five and t_one == t_five
    # Commands stopped at period 150: the flown vehicles are in their failsafe landing.
    assert status_five == [
        VehicleStatus.LANDING,
        VehicleStatus.FAILED,
        VehicleStatus.LANDING,
        VehicleStatus.LANDED,
    ]
    # The same kernel interpreted flies the same fleet.
    monkeypatch.setattr("uavswarm.world.sim.autopilot_steps", interpreted(autopilot_steps))
    slow, status_slow, _ = _flown(5)
    assert np.allclose(slow, five, rtol=0.0, atol=1e-12) and status_slow == status_five


def test_a_vehicle_that_leaves_the_arena_is_lost_and_every_message_stays_decodable(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """Full thrust for good (an agent's bug): past 100 m/s the vehicle is failed, at rest
    where it left, and the truth of the whole fleet still decodes."""
    w = World(WorldConfig(agents=2))
    with caplog.at_level(logging.WARNING, logger="uav-world"):
        while w.t < 15.0 and not w.is_failed(1):
            w.apply_control(1, (0.0, 0.0, 0.0, 100.0))  # clamped to the Mambo's 2 m g
            w.advance(250)
    assert w.is_failed(1) and not w.is_failed(2)
    assert 10.0 < w.t < 12.0  # a = g at twice the weight: 100 m/s after about 10.2 s
    assert "vehicle 1 left the arena" in caplog.text
    assert msg.decode_truth(msg.encode_truth(w.truth())).vehicles[0].status is VehicleStatus.FAILED
    assert [m.id for m in w.measurements()] == [2]
    w.fleet.pos[1, 0] = math.nan  # a model gone wrong
    w.advance(1)
    assert w.is_failed(2) and np.isfinite(w.fleet.pos).all()
    msg.decode_truth(msg.encode_truth(w.truth()))
