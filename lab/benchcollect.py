"""What ``operator bench`` hears during a run, and the statistics it takes from it.

The ``Collector`` keeps the diagnostics windows the processes publish, the raw-zenoh
probe's latencies and the count of every message on the swarm's keys, as they arrive
on zenoh's threads; the summaries reduce them to the figures of docs/performance.md.
Pure but for the zenoh samples the collector is handed.
"""

from __future__ import annotations

import contextlib
import math
import statistics
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import zenoh

from uavswarm.common import messages as msg
from uavswarm.common.diagnostics import Diagnostics
from uavswarm.common.keys import Keys


def _ms(x: float) -> float:
    return round(1e3 * x, 3)


def _median(xs: list[float]) -> float:
    return statistics.median(xs) if xs else math.nan


def _quantile(xs: list[float], q: float) -> float:
    if not xs:
        return math.nan
    s = sorted(xs)
    return s[min(len(s) - 1, int(q * len(s)))]


@dataclass
class Collector:
    """Diagnostics windows and raw-probe latencies as they arrive (zenoh threads)."""

    keys: Keys
    diags: list[tuple[float, Diagnostics]] = field(default_factory=list)
    raw: list[float] = field(default_factory=list)
    traffic: Counter[str] = field(default_factory=Counter)
    traffic_bytes: Counter[str] = field(default_factory=Counter)
    radio_states: int = 0
    """States inside the radio deliveries counted in ``traffic``."""
    states_by_agent: Counter[str] = field(default_factory=Counter)
    """The states counted in ``traffic``, by their key (one agent each)."""
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def on_diag(self, sample: zenoh.Sample) -> None:
        try:
            d = msg.decode_diagnostics(sample.payload.to_bytes())
        except msg.MessageError:
            return
        with self._lock:
            self.diags.append((time.monotonic(), d))

    def on_raw(self, sample: zenoh.Sample) -> None:
        now = time.monotonic()
        try:
            state = msg.decode_agent_state(sample.payload.to_bytes())
        except msg.MessageError:
            return
        if state.sent is not None:
            with self._lock:
                self.raw.append(now - state.sent)

    def on_any(self, sample: zenoh.Sample) -> None:
        kind = _kind(self.keys, str(sample.key_expr))
        payload = sample.payload.to_bytes()
        states = 0
        if kind == "radio":
            with contextlib.suppress(msg.MessageError):
                states = len(msg.decode_radio_delivery(payload))
        with self._lock:
            self.traffic[kind] += 1
            self.traffic_bytes[kind] += len(payload)
            self.radio_states += states
            if kind == "state":
                self.states_by_agent[str(sample.key_expr)] += 1

    def world_figures(self, t0: float, t1: float) -> dict[str, Any]:
        """The world's work and pace from its diagnostics heard in t0 < t <= t1, and the
        controls it flew (``world_summary``, ``controls_summary``)."""
        with self._lock:
            heard = [(t, d) for t, d in self.diags if d.role == "world" and t0 < t <= t1]
        diags = [d for _, d in heard]
        first, last = (heard[0][0], heard[-1][0]) if heard else (0.0, 0.0)
        return world_summary(diags, first, last) | {"controls": controls_summary(diags)}

    def windows(self, role: str, t0: float, t1: float) -> dict[int, list[Diagnostics]]:
        out: dict[int, list[Diagnostics]] = {}
        with self._lock:
            for t, d in self.diags:
                if d.role == role and t0 < t <= t1:
                    out.setdefault(d.id, []).append(d)
        return out


def _kind(keys: Keys, key: str) -> str:
    parts = key[len(keys.root) + 1 :].split("/")
    if parts[0] == "vehicle" and len(parts) == 3:
        return parts[2]  # measured, control
    if parts[0] == "agent":
        return "state"
    if parts[0] in ("radio", "diag"):
        return parts[0]
    if parts[0] == "world":
        return "truth"
    return parts[0]


def agent_tick_summary(windows: dict[int, list[Diagnostics]]) -> dict[str, Any]:
    """Per agent: the median over windows of its per-window median and p99; then over agents."""
    p50s, p99s, work50, work99, worst = [], [], [], [], []
    ticks = late = 0
    late_fractions: list[float] = []
    for ws in windows.values():
        stats = [d.ticks for d in ws if d.ticks is not None and d.ticks.count > 0]
        if not stats:
            continue
        p50s.append(_median([s.period_p50 for s in stats]))
        p99s.append(_median([s.period_p99 for s in stats]))
        worst.append(max(s.period_max for s in stats))
        work50.append(_median([s.work_p50 for s in stats]))
        work99.append(_median([s.work_p99 for s in stats]))
        count, late_here = sum(s.count for s in stats), sum(s.late for s in stats)
        ticks += count
        late += late_here
        late_fractions.append(late_here / count)
    return {
        "agents_reporting": len(p50s),
        "period_p50_ms": _ms(_median(p50s)),
        "period_p99_ms_median_agent": _ms(_median(p99s)),
        "period_p99_ms_worst_agent": _ms(max(p99s, default=math.nan)),
        "period_max_ms": _ms(max(worst, default=math.nan)),
        "work_p50_ms": _ms(_median(work50)),
        "work_p99_ms": _ms(_median(work99)),
        "ticks": ticks,
        "late_ticks": late,
        "late_fraction": round(late / ticks, 5) if ticks else math.nan,
        "late_fraction_worst_agent": round(max(late_fractions), 5) if late_fractions else math.nan,
    }


def radio_summary(windows: dict[int, list[Diagnostics]]) -> dict[str, Any]:
    stats = [d.radio_latency for ws in windows.values() for d in ws if d.radio_latency is not None]
    count = sum(s.count for s in stats)
    return {
        "deliveries": count,
        "p50_ms": _ms(_median([s.p50 for s in stats])),
        "p99_ms": _ms(_median([s.p99 for s in stats])),
        "p99_ms_worst_second": _ms(max((s.p99 for s in stats), default=math.nan)),
    }


def raw_summary(latencies: list[float]) -> dict[str, Any]:
    """The raw-zenoh probe's publish -> receive latencies [s]."""
    return {
        "deliveries": len(latencies),
        "p50_ms": _ms(_quantile(latencies, 0.5)),
        "p99_ms": _ms(_quantile(latencies, 0.99)),
    }


def world_summary(diags: list[Diagnostics], t_first: float, t_last: float) -> dict[str, Any]:
    stats = [d.ticks for d in diags if d.ticks is not None and d.ticks.count > 0]
    sims = [d.sim_time for d in diags if d.sim_time is not None]
    rtf = (sims[-1] - sims[0]) / (t_last - t_first) if len(sims) >= 2 and t_last > t_first else math.nan
    return {
        "work_p50_ms": _ms(_median([s.work_p50 for s in stats])),
        "work_p99_ms": _ms(_median([s.work_p99 for s in stats])),
        "period_p99_ms": _ms(_median([s.period_p99 for s in stats])),
        "late_fraction": round(sum(s.late for s in stats) / max(1, sum(s.count for s in stats)), 5),
        "real_time_factor": round(rtf, 3),
    }


def controls_summary(diags: list[Diagnostics]) -> dict[str, Any] | None:
    """The world's ``answers`` (real time, world/answers.py): the shares of vehicle-periods
    flown on a control that answered the period's first measurement (fresh), only the
    one before (late) or an older one (stale), and the world's waits for the answers;
    None without any."""
    stats = [d.answers for d in diags if d.answers is not None]
    if not stats:
        return None
    fresh, late, stale = (sum(getattr(s, part) for s in stats) for part in ("fresh", "late", "stale"))
    periods = max(1, fresh + late + stale)
    return {
        "fresh_fraction": round(fresh / periods, 4),
        "late_fraction": round(late / periods, 4),
        "stale_fraction": round(stale / periods, 4),
        "waits": sum(s.waits for s in stats),
        "waited_s": round(sum(s.waited for s in stats), 2),
        "gave_up": sum(s.gave_up for s in stats),
    }


def heard_rates(by_agent: Counter[str], seconds: float, agents: int) -> dict[str, float]:
    """The slowest and the median rate [Hz] at which each of ``agents`` agents' states were
    heard over ``seconds`` [s], from their counts by key (an agent not heard counts as 0)."""
    heard = sorted([*by_agent.values(), *[0] * max(0, agents - len(by_agent))])
    return {
        "min": round(heard[0] / seconds, 1) if heard else 0.0,
        "median": round(heard[len(heard) // 2] / seconds, 1) if heard else 0.0,
    }


@dataclass
class HeardStates:
    """Each agent's states as a peer outside the swarm hears them: its subscriber's
    callback (zenoh's thread) counts them by key while ``counting``."""

    by_agent: Counter[str] = field(default_factory=Counter)
    counting: bool = False

    def on_state(self, sample: zenoh.Sample) -> None:
        if self.counting:
            self.by_agent[str(sample.key_expr)] += 1


def traffic_summary(col: Collector, seconds: float, agents: int) -> dict[str, Any]:
    """Messages and bytes per second on the swarm's keys, by kind, over ``seconds`` [s] of
    counting; and the rate at which the observer heard each of the ``agents`` agents'
    states (``heard_rates``)."""
    return {
        "state_hz_per_agent": heard_rates(col.states_by_agent, seconds, agents),
        "messages": round(sum(col.traffic.values()) / seconds),
        "bytes": round(sum(col.traffic_bytes.values()) / seconds),
        "by_kind": {
            k: {
                "messages": round(col.traffic[k] / seconds),
                "bytes": round(col.traffic_bytes[k] / seconds),
            }
            for k in sorted(col.traffic)
        },
        "radio_states": round(col.radio_states / seconds),
    }


def cost_summary(windows: dict[int, list[Diagnostics]]) -> dict[str, float]:
    """The ``cost`` parts of the processes' windows: per part, the median over processes
    of each one's median over its windows, [us per tick]; parts in the order first seen."""
    per_part: dict[str, list[float]] = {}
    for ds in windows.values():
        parts: dict[str, list[float]] = {}
        for d in ds:
            for part, seconds in d.cost:
                parts.setdefault(part, []).append(seconds)
        for part, xs in parts.items():
            per_part.setdefault(part, []).append(statistics.median(xs))
    return {part: round(1e6 * statistics.median(xs), 1) for part, xs in per_part.items()}
