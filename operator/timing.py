"""How a swarm keeps time, from the diagnostics its processes publish once a second
(``diag/<role>/<id>``, docs/protocol.md): the agents' control ticks, the radio's latency,
the world's pace and the controls it flew its vehicles on.

One formula each, for ``operator status`` and ``operator up`` (the latest window of each
process) and for ``operator bench`` (the windows of a statistics window). Pure: it takes
diagnostics, never a session.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Mapping, Sequence
from typing import Any

from uavswarm.common.diagnostics import Diagnostics

REAL_TIME = 0.99
"""The world's pace at or above which it keeps real time (``held``): an agent's ticks
come on time by its own clock even when the world has fallen behind real time and the
agents follow its time, as they do (docs/faults.md)."""
LATE_HELD = 0.01
"""The share of late ticks in any agent at or below which it keeps its rate (``held``)."""


def ms(x: float) -> float:
    """Seconds in milliseconds, to the microsecond."""
    return round(1e3 * x, 3)


def _median(xs: list[float]) -> float:
    return statistics.median(xs) if xs else math.nan


def agent_tick_summary(windows: Mapping[int, Sequence[Diagnostics]]) -> dict[str, Any]:
    """Per agent: the median over windows of its per-window median and p99; then over agents.
    Late: ticks more than 1.5 periods after the one before, of all and in the worst agent."""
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
        "period_p50_ms": ms(_median(p50s)),
        "period_p99_ms_median_agent": ms(_median(p99s)),
        "period_p99_ms_worst_agent": ms(max(p99s, default=math.nan)),
        "period_max_ms": ms(max(worst, default=math.nan)),
        "work_p50_ms": ms(_median(work50)),
        "work_p99_ms": ms(_median(work99)),
        "ticks": ticks,
        "late_ticks": late,
        "late_fraction": round(late / ticks, 5) if ticks else math.nan,
        "late_fraction_worst_agent": round(max(late_fractions), 5) if late_fractions else math.nan,
    }


def radio_summary(windows: Mapping[int, Sequence[Diagnostics]]) -> dict[str, Any]:
    """The neighbours' states' latency from their sending to an agent's receipt: the median
    over the agents' windows of each window's p50 and p99, and the worst window's p99."""
    stats = [d.radio_latency for ws in windows.values() for d in ws if d.radio_latency is not None]
    count = sum(s.count for s in stats)
    return {
        "deliveries": count,
        "p50_ms": ms(_median([s.p50 for s in stats])),
        "p99_ms": ms(_median([s.p99 for s in stats])),
        "p99_ms_worst_second": ms(max((s.p99 for s in stats), default=math.nan)),
    }


def world_pace(diags: Sequence[Diagnostics]) -> float:
    """The world's simulated seconds per wall second over its successive diagnostics
    windows: its simulation time from the first to the last, over the lengths of the
    windows that end at the others (the world's own wall clock). NaN with fewer than two,
    or when the time went back (a world started again)."""
    timed = [d for d in diags if d.sim_time is not None and d.ticks is not None]
    if len(timed) < 2:
        return math.nan
    first, last = timed[0].sim_time, timed[-1].sim_time
    wall = sum(d.ticks.window for d in timed[1:] if d.ticks is not None)
    if first is None or last is None or last < first or wall <= 0.0:
        return math.nan
    return (last - first) / wall


def world_summary(diags: Sequence[Diagnostics]) -> dict[str, Any]:
    """The world's work per measurement period, its late periods and its pace (``world_pace``)."""
    stats = [d.ticks for d in diags if d.ticks is not None and d.ticks.count > 0]
    return {
        "work_p50_ms": ms(_median([s.work_p50 for s in stats])),
        "work_p99_ms": ms(_median([s.work_p99 for s in stats])),
        "period_p99_ms": ms(_median([s.period_p99 for s in stats])),
        "late_fraction": round(sum(s.late for s in stats) / max(1, sum(s.count for s in stats)), 5),
        "real_time_factor": round(world_pace(diags), 3),
    }


def controls_summary(diags: Sequence[Diagnostics]) -> dict[str, Any] | None:
    """The world's ``answers`` (real time, world/answers.py): the shares of vehicle-periods
    flown on a control that answered the period's first measurement (fresh), only the
    one before (late) or an older one (stale), the world's waits for the answers, and
    the answers' round trips (the median of the windows' p50 and p99, the longest and
    its vehicle); None without any."""
    stats = [d.answers for d in diags if d.answers is not None]
    if not stats:
        return None
    trips = [(s.round_trip, s.slowest) for s in stats if s.round_trip is not None]
    longest = max(trips, key=lambda ts: ts[0].max, default=None)
    fresh, late, stale = (sum(getattr(s, part) for s in stats) for part in ("fresh", "late", "stale"))
    periods = max(1, fresh + late + stale)
    return {
        "fresh_fraction": round(fresh / periods, 4),
        "late_fraction": round(late / periods, 4),
        "stale_fraction": round(stale / periods, 4),
        "waits": sum(s.waits for s in stats),
        "waited_s": round(sum(s.waited for s in stats), 2),
        "gave_up": sum(s.gave_up for s in stats),
        "round_trip_p50_ms": ms(_median([t.p50 for t, _ in trips])),
        "round_trip_p99_ms": ms(_median([t.p99 for t, _ in trips])),
        "round_trip_max_ms": ms(longest[0].max) if longest is not None else math.nan,
        "slowest": longest[1] if longest is not None else None,
    }


def swarm_timing(agents: Mapping[int, Diagnostics], world: Sequence[Diagnostics]) -> dict[str, Any]:
    """The latest window of each agent and the world's latest two (``world_pace`` needs
    two): the figures of the summaries above, the world's clock (a world in real time
    counts its controls' answers, one in lockstep does not; None: no world heard) and
    whether the swarm keeps real time."""
    windows = {i: [d] for i, d in agents.items()}
    controls = controls_summary(world[-1:])
    timing: dict[str, Any] = {
        "clock": None if not world else "realtime" if controls is not None else "lockstep",
        "agents": agent_tick_summary(windows),
        "radio": radio_summary(windows),
        "world": world_summary(world[-2:]) if world else None,
        "controls": controls,
    }
    known: dict[str, Any] = _known(timing)
    known["held"] = held(known)
    return known


def _known(x: Any) -> Any:
    """``x`` with None for each figure not known (NaN), as JSON has it."""
    if isinstance(x, dict):
        return {k: _known(v) for k, v in x.items()}
    return None if isinstance(x, float) and math.isnan(x) else x


def held(timing: Mapping[str, Any]) -> bool | None:
    """In real time, whether the world keeps real time (``REAL_TIME``) and every agent its
    control rate (``LATE_HELD``); None in lockstep, or while the world's pace or the
    agents' ticks are not known."""
    world, late = timing["world"], timing["agents"]["late_fraction_worst_agent"]
    pace = None if world is None else world["real_time_factor"]
    if timing["clock"] != "realtime" or pace is None or late is None:
        return None
    return bool(pace >= REAL_TIME and late <= LATE_HELD)


def render(timing: Mapping[str, Any]) -> str:
    """One line of ``swarm_timing``'s figures, those known."""
    parts = []
    world = timing["world"]
    if world is not None and world["real_time_factor"] is not None:
        parts.append(f"world {world['real_time_factor']:.2f}x real time")
    a = timing["agents"]
    if a["agents_reporting"]:
        parts.append(
            f"ticks p50 {a['period_p50_ms']:.2f} ms, late {100 * a['late_fraction']:.2f} % "
            f"({100 * a['late_fraction_worst_agent']:.2f} % in the worst agent)"
        )
    r = timing["radio"]
    if r["deliveries"]:
        parts.append(f"radio p50 / p99 {r['p50_ms']:.1f} / {r['p99_ms']:.1f} ms")
    c = timing["controls"]
    if c is not None:
        parts.append(
            f"vehicle-periods on the answer to their measurement {100 * c['fresh_fraction']:.1f} %, "
            f"to the one before {100 * c['late_fraction']:.1f} %, older {100 * c['stale_fraction']:.1f} %"
        )
        if c["round_trip_p99_ms"] is not None:
            parts.append(
                f"answers' round trip p50 / p99 {c['round_trip_p50_ms']:.1f} / "
                f"{c['round_trip_p99_ms']:.1f} ms, the slowest {c['round_trip_max_ms']:.1f} ms"
                f" (vehicle {c['slowest']})"
            )
    verdict = held(timing)
    said = str(timing["clock"] or "timing") if verdict is None else _said(verdict)
    return f"{said}: " + ("; ".join(parts) if parts else "no diagnostics yet")


def _said(verdict: bool) -> str:
    """``held``'s verdict in words."""
    return "real time held" if verdict else "real time not held"


def brief(timing: Mapping[str, Any]) -> str:
    """The world's pace and the worst agent's late ticks, and in real time whether they
    hold it: "" while the world's pace is not known."""
    world = timing["world"]
    pace = None if world is None else world["real_time_factor"]
    if pace is None:
        return ""
    late = timing["agents"]["late_fraction_worst_agent"]
    figures = f"world {pace:.2f}x real time" + (
        "" if late is None else f", {100 * late:.2f} % late ticks in the worst agent"
    )
    verdict = held(timing)
    return figures if verdict is None else f"{_said(verdict)} ({figures})"


HINT_AFTER = 3
"""``Hint``: the readings of real time not held in a row before the hint."""


class Hint:
    """Says once, after ``HINT_AFTER`` readings in a row of real time not held (every 2 s in
    ``operator up``), what that means and what to do."""

    def __init__(self) -> None:
        self._not_held = 0
        self._given = False

    def after(self, timing: Mapping[str, Any], agents: int) -> str | None:
        """The hint, the first time ``timing`` completes the run of readings; else None."""
        self._not_held = self._not_held + 1 if held(timing) is False else 0
        if self._given or self._not_held < HINT_AFTER:
            return None
        self._given = True
        c = timing["controls"]
        trips = (
            ""
            if c is None or c["round_trip_p99_ms"] is None
            else f"; the answers' round trips reach {c['round_trip_p99_ms']:.0f} ms (p99, vehicle"
            f" {c['slowest']} the slowest), where real time needs them within two periods"
        )
        return (
            f"this machine does not keep {agents} agents in real time: the world runs slower than"
            " real time and the agents follow its time (the flight is the same, slower; see"
            f" docs/scaling.md){trips}; --clock lockstep flies on simulated time at the machine's pace"
        )
