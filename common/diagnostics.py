"""What a process reports about its own health, once a second on diag/<role>/<id>.

Plain values, produced by common/runtime.py's loop statistics and the processes'
reject counters, and mapped to and from the wire by common/messages.py.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Role = Literal["agent", "world"]
"""The kind of process that reports."""

MAX_DIAG_KEYS = 64
"""Keys per diagnostics message (the busiest ones)."""
MAX_COST_PARTS = 16
"""Parts of a process's work per diagnostics message (``Diagnostics.cost``)."""


@dataclass(frozen=True, slots=True)
class TickStats:
    """A loop's timing over one diagnostics window (wall clock, monotonic) [s].

    An agent's tick is one control period; the world's is one measurement period
    (its physics steps, measurements, radio update and truth for that period).
    """

    window: float
    """Length of the window [s]."""
    count: int
    """Ticks in the window."""
    late: int
    """Ticks that started more than 1.5 nominal periods after the previous one."""
    period_p50: float
    period_p99: float
    period_max: float
    """Intervals between the starts of successive ticks [s]."""
    work_p50: float
    work_p99: float
    """Time spent computing and publishing in one tick [s]."""


@dataclass(frozen=True, slots=True)
class LatencyStats:
    """Publish -> receive latencies over one window [s]."""

    count: int
    p50: float
    p99: float
    max: float


@dataclass(frozen=True, slots=True)
class AnswerStats:
    """The controls over one diagnostics window."""

    fresh: int
    """Vehicle-periods flown on a control that answered the period's first measurement."""
    late: int
    """Vehicle-periods flown only on a control that answered the measurement before it."""
    stale: int
    """Vehicle-periods flown only on controls older than that."""
    waits: int
    """Periods the world waited for answers before flying them."""
    waited: float
    """Time spent waiting [s, wall]."""
    gave_up: int
    """Waits that ended at the bound with answers still missing."""
    round_trip: LatencyStats | None = None
    """From a measurement's put to the world's taking of the control that answers it [s,
    wall], over the answers of the window: behind real time the world's period is half
    the slowest (world/answers.py); None without any."""
    slowest: int | None = None
    """The vehicle whose answer took ``round_trip.max``."""


@dataclass(frozen=True, slots=True)
class Diagnostics:
    """What a process has dropped, and how its loop keeps time."""

    role: Role
    id: int
    """The agent's id; 0 for the world."""
    rejected: tuple[tuple[str, int], ...]
    """(key expression, messages dropped there) since the process started."""
    late_ticks: int = 0
    ticks: TickStats | None = None
    """The process's loop over the last diagnostics window; None: not measured."""
    radio_latency: LatencyStats | None = None
    """Agents: latency of the neighbours' states heard in the last window; None: none heard."""
    sim_time: float | None = None
    """The world: its simulation time [s]."""
    vehicle: str | None = None
    """Agents: the name of the vehicle profile it flies for (core/vehicles.py)."""
    fault: str | None = None
    """Agents: why the vehicle does not fly as that profile says; None: no fault seen."""
    cost: tuple[tuple[str, float], ...] = ()
    """(part of the work, mean seconds per tick over the window) (common/costmeter.py)."""
    answers: AnswerStats | None = None
    """The world, in real time: how fresh the controls it flew were (world/answers.py)."""
