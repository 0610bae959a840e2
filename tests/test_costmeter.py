"""The processes' cost meter (common/costmeter.py): each part's CPU per tick, timed on the
clock of the thread doing it, whichever thread that is."""

from __future__ import annotations

import threading

import pytest

from uavswarm.common.costmeter import CostMeter, metered


def test_cost_meter_means_per_tick_from_any_thread() -> None:
    # Each thread's own clock, which its callback moves on by the cost it simulates.
    local = threading.local()
    meter = CostMeter(clock=lambda: getattr(local, "t", 0.0))

    class Node:
        cost = meter

        @metered("receive")
        def on_sample(self, seconds: float) -> None:
            local.t = getattr(local, "t", 0.0) + seconds

    threads = [threading.Thread(target=Node().on_sample, args=(0.002,)) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    meter.add("control", 0.003)
    meter.add("control", 0.001)
    parts = dict(meter.window(2))
    assert parts["control"] == pytest.approx(0.002)
    # Four callbacks of 2 ms each, on four threads, over two ticks.
    assert parts["receive"] == pytest.approx(0.004)
    assert meter.window(2) == ()  # a new window
    meter.add("put", 1.0)
    assert meter.window(0) == ()


def test_cost_meter_times_a_block_and_counts_one_that_raises() -> None:
    clock = iter([10.0, 10.25, 20.0, 20.5])
    meter = CostMeter(clock=lambda: next(clock))
    with meter.timed("physics"):
        pass
    with pytest.raises(ZeroDivisionError), meter.timed("physics"):
        _ = 1 / 0
    assert dict(meter.window(3)) == {"physics": pytest.approx(0.75 / 3)}
