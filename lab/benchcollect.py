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
from uavswarm.operator.timing import controls_summary, ms, world_summary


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
        return world_summary(diags) | {"controls": controls_summary(diags)}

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


def raw_summary(latencies: list[float]) -> dict[str, Any]:
    """The raw-zenoh probe's publish -> receive latencies [s]."""
    return {
        "deliveries": len(latencies),
        "p50_ms": ms(_quantile(latencies, 0.5)),
        "p99_ms": ms(_quantile(latencies, 0.99)),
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
