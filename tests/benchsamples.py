"""Synthetic diagnostics and real-time results for the tests of operator bench."""

from __future__ import annotations

from typing import Any

from uavswarm.common.diagnostics import Diagnostics, LatencyStats, TickStats
from uavswarm.operator import timing


def ticks(p50: float, p99: float, late: int, count: int = 100, window: float = 1.0) -> TickStats:
    return TickStats(
        window=window,
        count=count,
        late=late,
        period_p50=p50,
        period_p99=p99,
        period_max=2 * p99,
        work_p50=0.0002,
        work_p99=0.001,
    )


def agent_windows() -> dict[int, list[Diagnostics]]:
    return {
        i: [
            Diagnostics(
                "agent",
                i,
                (),
                ticks=ticks(0.010, 0.011 + 0.001 * i, late=k % 2),
                radio_latency=LatencyStats(count=300, p50=0.0005, p99=0.002, max=0.004),
            )
            for k in range(4)
        ]
        for i in (1, 2)
    }


def realtime_result(n: int, late: float, converged: bool, pace: float = 1.0) -> dict[str, Any]:
    lat = {"deliveries": 10, "p50_ms": 0.5, "p99_ms": 2.0, "p99_ms_worst_second": 3.0}
    return {
        "agents": n,
        "agent_ticks": timing.agent_tick_summary(agent_windows())
        | {"late_fraction": late, "late_fraction_worst_agent": late},
        "world": timing.world_summary([]) | {"cpu_percent": 20.0, "rss_mb": 50.0, "real_time_factor": pace},
        "agent_cpu_percent": {"mean": 8.0, "max": 9.0},
        "agent_rss_mb": {"mean": 52.0, "max": 53.0},
        "agent_pss_mb": {"mean": 21.0, "max": 22.0},
        "swarm_pss_mb": 21.0 * n + 120.0,
        "radio_latency": lat,
        "raw_zenoh_latency": {"deliveries": 10, "p50_ms": 0.2, "p99_ms": 0.4},
        "radio_over_raw": {"p50": 2.5, "p99": 5.0},
        "traffic_per_s": {
            "messages": 2400,
            "bytes": 560000,
            "by_kind": {"state": {"messages": 400, "bytes": 1}, "radio": {"messages": 500, "bytes": 1}},
            "radio_states": 1000,
        },
        "converged": converged,
        "converge_s": 12.0 if converged else None,
        "converge_timed": True,
    }
