"""operator bench's arithmetic: what it collects and the statistics it takes, on synthetic
diagnostics (no processes)."""

from __future__ import annotations

import math
from typing import Any, cast

import pytest

from uavswarm.common import messages as msg
from uavswarm.common.diagnostics import Diagnostics
from uavswarm.common.keys import Keys
from uavswarm.lab import bench, benchcollect, benchdoc, benchfloor, benchruns
from uavswarm.operator import timing

from .benchsamples import agent_windows, realtime_result, ticks


def test_agent_and_radio_summaries() -> None:
    a = timing.agent_tick_summary(agent_windows())
    assert a["agents_reporting"] == 2
    assert a["period_p50_ms"] == pytest.approx(10.0)
    assert a["period_p99_ms_worst_agent"] == pytest.approx(13.0)
    assert (a["ticks"], a["late_ticks"]) == (800, 4)
    assert a["late_fraction"] == pytest.approx(0.005)
    assert a["late_fraction_worst_agent"] == pytest.approx(0.005)
    # One agent late in all of its 4 windows (3 % each), the other in none: 1.5 % of all
    # the ticks, but 3 % of the worst agent's, which does not hold real time.
    windows = agent_windows()
    for i, late in ((1, 3), (2, 0)):
        windows[i] = [Diagnostics("agent", i, (), ticks=ticks(0.010, 0.012, late=late)) for _ in range(4)]
    a = timing.agent_tick_summary(windows)
    assert a["late_fraction"] == pytest.approx(0.015)
    assert a["late_fraction_worst_agent"] == pytest.approx(0.03)
    assert not benchdoc.held(realtime_result(32, 0.005, True) | {"agent_ticks": a})
    r = timing.radio_summary(agent_windows())
    assert r["deliveries"] == 2400 and r["p50_ms"] == pytest.approx(0.5) and r["p99_ms"] == pytest.approx(2.0)


def test_traffic_kinds() -> None:
    k = Keys("s")
    assert benchcollect._kind(k, k.vehicle_measured(3)) == "measured"
    assert benchcollect._kind(k, k.vehicle_control(3)) == "control"
    assert benchcollect._kind(k, k.agent_state(3)) == "state"
    assert benchcollect._kind(k, k.radio_delivery(1)) == "radio"
    assert benchcollect._kind(k, k.truth) == "truth"
    assert benchcollect._kind(k, k.diagnostics("agent", 2)) == "diag"


def test_traffic_counts_the_states_inside_radio_deliveries() -> None:
    k = Keys("s")
    col = benchcollect.Collector(k)

    class Payload:
        def __init__(self, data: bytes) -> None:
            self.data = data

        def to_bytes(self) -> bytes:
            return self.data

    class Sample:
        def __init__(self, key: str, data: bytes) -> None:
            self.key_expr = key
            self.payload = Payload(data)

    col.on_any(cast(Any, Sample(k.radio_delivery(1), msg.encode_radio_delivery([(2, b"a"), (3, b"b")]))))
    col.on_any(cast(Any, Sample(k.radio_delivery(2), b"not a delivery")))
    col.on_any(cast(Any, Sample(k.agent_state(2), msg.encode_radio_delivery([(2, b"a")]))))
    assert col.traffic["radio"] == 2
    assert col.radio_states == 2
    per_s = benchcollect.traffic_summary(col, 2.0, 3)
    assert (per_s["messages"], per_s["by_kind"]["radio"]["messages"], per_s["radio_states"]) == (2, 1, 1)
    # Each agent's states as heard: agent 2 once in 2 s, agents 1 and 3 never.
    assert per_s["state_hz_per_agent"] == {"min": 0.0, "median": 0.0}
    for _ in range(3):
        col.on_any(cast(Any, Sample(k.agent_state(1), b"s")))
        col.on_any(cast(Any, Sample(k.agent_state(3), b"s")))
    assert benchcollect.traffic_summary(col, 2.0, 3)["state_hz_per_agent"] == {"min": 0.5, "median": 1.5}


def test_an_outside_peer_counts_the_states_of_the_window_only() -> None:
    """What the peer outside the swarm hears is counted while the window is open, by
    agent; an agent it never heard is the slowest, at 0 Hz."""
    k = Keys("s")
    heard = benchcollect.HeardStates()

    class Sample:
        def __init__(self, key: str) -> None:
            self.key_expr = key

    def hear(i: int, times: int) -> None:
        for _ in range(times):
            heard.on_state(cast(Any, Sample(k.agent_state(i))))

    hear(1, 5)  # before the window: not counted
    heard.counting = True
    hear(1, 20)
    hear(2, 19)
    hear(3, 10)
    heard.counting = False
    hear(3, 50)
    assert benchcollect.heard_rates(heard.by_agent, 0.2, 3) == {"min": 50.0, "median": 95.0}
    assert benchcollect.heard_rates(heard.by_agent, 0.2, 4) == {"min": 0.0, "median": 95.0}


def test_options_refused() -> None:
    with pytest.raises(ValueError, match="sizes"):
        bench.BenchOptions(sizes=(1,))
    with pytest.raises(ValueError, match="--paced-sizes, --course-sizes and --hand-sizes must be in"):
        bench.BenchOptions(paced_sizes=(300,))
    with pytest.raises(ValueError, match="--course-sizes and --hand-sizes must be in"):
        bench.BenchOptions(course_sizes=(1,))
    with pytest.raises(ValueError, match="--hand-sizes must be in"):
        bench.BenchOptions(hand_sizes=(1,))
    with pytest.raises(ValueError, match="lockstep"):
        bench.BenchOptions(lockstep_agents=1)
    with pytest.raises(ValueError, match="recorder"):
        bench.BenchOptions(recorder_agents=1)
    with pytest.raises(ValueError, match="sizes"):
        bench.BenchOptions(scale_sizes=(512,))
    with pytest.raises(ValueError, match="flights"):
        bench.BenchOptions(sim_stacked=((4, 0),))
    with pytest.raises(ValueError, match="sizes"):
        bench.BenchOptions(sim_stacked=((300, 2),))
    assert benchruns.circle(4).radius == pytest.approx(benchdoc.SPACING / math.sqrt(2))


def test_a_processes_cpu_over_the_last_seconds_of_its_samples() -> None:
    # (wall, CPU seconds): 10 % of a core while the relay waits for its agents, then 40 %.
    samples = [(t, 0.1 * t) for t in (0.0, 1.0, 2.0)] + [(2.0 + t, 0.2 + 0.4 * t) for t in (1.0, 2.0, 3.0)]
    assert benchfloor._cpu_percent(samples, 3.0) == pytest.approx(40.0)
    assert benchfloor._cpu_percent(samples, 10.0) == pytest.approx(100 * 1.4 / 5.0)
    assert benchfloor._cpu_percent([], 3.0) is None
    assert benchfloor._cpu_percent([(1.0, 0.5)], 3.0) is None
