"""The per-phase report of a scenario run: spacing against lambda, settling time,
minimum pairwise distance against rho_c, tracking error, and a pass/fail per
objective of Section II-C.  Pure: it reads recorded samples, nothing else.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

from uavswarm.core.constants import RHO_C
from uavswarm.core.metrics import min_pairwise_distance, settling_time, spacing
from uavswarm.core.types import AgentState, FormationCommand, Truth, VehicleStatus

SPACING_TOLERANCE = 0.05
"""Objective 2 holds when every adjacent distance is within 5 % of lambda."""
SETTLE_LIMIT = 15.0
"""... within this long after the command [s]."""
TRACKING_LIMIT = 0.10
"""Objective 1 holds when every vehicle is this close to its reference at the end of a phase [m]."""
AIRBORNE_Z = 0.05
"""Vehicles above this height count for the minimum distance [m]."""


@dataclass(frozen=True, slots=True)
class Phase:
    start: float
    """Time of the command [s, scenario clock]."""
    end: float
    command: FormationCommand
    label: str = ""
    """What started the phase ("circle", "fail 1", ...); the shape when empty."""


@dataclass(frozen=True, slots=True)
class PhaseReport:
    label: str
    shape: str
    start: float
    end: float
    agents: int
    expected_spacing: float
    adjacent_distances: list[float]
    max_spacing_error: float
    settle_time: float | None
    min_distance: float
    tracking_error: float | None
    altitude_error: float | None
    """Largest |z - the formation's altitude| of the flying vehicles over the phase's
    final second [m]; None: none flying."""
    objective_1: bool
    objective_2: bool
    objective_3: bool

    @property
    def passed(self) -> bool:
        return self.objective_1 and self.objective_2 and self.objective_3


@dataclass(frozen=True, slots=True)
class RunReport:
    scenario: str
    phases: list[PhaseReport]
    min_distance: float
    rho_c: float = RHO_C
    real_time_factor: float | None = None
    """Simulated seconds per wall-clock second over the timeline, when it ran on the
    world's time (below 1: the world fell behind real time; it does not judge the run)."""
    interrupted: bool = False
    """The timeline was stopped before its end (a signal, or ``stalled``): the phases are
    those flown, the last cut short; such a run does not pass, whatever they show."""
    stalled: str | None = None
    """Why the timeline was given up before its end: the world's time stopped (the world
    stalled, frozen or gone), or the swarm could take no new command; None otherwise."""

    @property
    def passed(self) -> bool:
        return not self.interrupted and all(p.passed for p in self.phases) and self.min_distance > self.rho_c

    def verdict(self) -> str:
        """PASS, FAIL, or INTERRUPTED (STALLED: the world's time stopped) with what was flown."""
        if not self.interrupted:
            return "PASS" if self.passed else "FAIL"
        how = "INTERRUPTED" if self.stalled is None else "STALLED"
        if not self.phases:
            return f"{how} before the first command"
        flown = ", ".join(p.label for p in self.phases)
        return f"{how} at t = {self.phases[-1].end:.1f} s (phases flown: {flown}; the last cut short)"

    def to_json(self) -> dict[str, Any]:
        out = asdict(self)
        out["passed"] = self.passed
        for p, d in zip(self.phases, out["phases"], strict=True):
            d["passed"] = p.passed
        return out

    def render(self) -> str:
        lines = [
            f"scenario {self.scenario}: {self.verdict()}"
            f"  (min pairwise distance {self.min_distance:.3f} m, rho_c {self.rho_c} m"
            + ("" if self.real_time_factor is None else f"; {self.real_time_factor:.2f}x real time")
            + ")",
            f"{'phase':<10}{'N':>3}{'lambda':>9}  {'adjacent distances (m)':<34}{'max err':>8}"
            f"{'alt err':>8}{'settle':>9}{'min dist':>10}{'track':>8}  O1 O2 O3",
        ]
        for p in self.phases:
            dists = " ".join(f"{d:.3f}" for d in p.adjacent_distances)
            settle = "never" if p.settle_time is None else f"{p.settle_time:.1f} s"
            track = "-" if p.tracking_error is None else f"{p.tracking_error:.3f}"
            alt = "-" if p.altitude_error is None else f"{p.altitude_error:.3f}"
            flags = "  ".join("ok" if ok else "NO" for ok in (p.objective_1, p.objective_2, p.objective_3))
            lines.append(
                f"{p.label:<10}{p.agents:>3}{p.expected_spacing:>9.3f}  {dists:<34}"
                f"{100 * p.max_spacing_error:>7.1f}%{alt:>8}{settle:>9}{p.min_distance:>10.3f}"
                f"{track:>8}  {flags}"
            )
        return "\n".join(lines)


def _flying(truth: Truth) -> list[tuple[float, float, float]]:
    return [v.pos for v in truth.vehicles if v.status is VehicleStatus.FLYING]


def _airborne(truth: Truth) -> list[tuple[float, float, float]]:
    return [v.pos for v in truth.vehicles if v.pos[2] > AIRBORNE_Z]


def evaluate(
    scenario: str,
    phases: Sequence[Phase],
    truths: Sequence[tuple[float, Truth]],
    states: Sequence[tuple[float, AgentState]],
) -> RunReport:
    """The report from samples timed on the scenario clock [s]."""
    reports = []
    overall = math.inf
    for ph in phases:
        f = ph.command.formation
        window = [(t, tr) for t, tr in truths if ph.start <= t < ph.end]
        times: list[float] = []
        errors: list[float] = []
        min_d = math.inf
        last = None
        last_n = 0
        for t, tr in window:
            air = _airborne(tr)
            if len(air) >= 2:
                min_d = min(min_d, min_pairwise_distance(air))
            flying = _flying(tr)
            if len(flying) >= 2:
                sp = spacing(f, [(p[0], p[1]) for p in flying])
                times.append(t)
                errors.append(sp.max_error)
                last, last_n = sp, len(flying)
        overall = min(overall, min_d)
        settle = settling_time(times, errors, SPACING_TOLERANCE, ph.start, ph.end) if times else None
        tracking = _tracking_error(states, ph)
        final = [tr for t, tr in window if t >= ph.end - 1.0]
        heights = [abs(p[2] - f.altitude) for tr in final for p in _flying(tr)]
        reports.append(
            PhaseReport(
                label=ph.label or f.shape.value,
                shape=f.shape.value,
                start=ph.start,
                end=ph.end,
                agents=last_n,
                expected_spacing=last.expected if last else math.nan,
                adjacent_distances=[round(d, 4) for d in last.distances] if last else [],
                max_spacing_error=last.max_error if last else math.inf,
                settle_time=settle,
                min_distance=min_d,
                tracking_error=tracking,
                altitude_error=max(heights) if heights else None,
                objective_1=tracking is not None and tracking <= TRACKING_LIMIT,
                objective_2=settle is not None and settle <= SETTLE_LIMIT,
                objective_3=min_d > RHO_C,
            )
        )
    before = [tr for t, tr in truths if phases and t < phases[0].start]
    for tr in before:
        air = _airborne(tr)
        if len(air) >= 2:
            overall = min(overall, min_pairwise_distance(air))
    return RunReport(scenario=scenario, phases=reports, min_distance=overall)


def _tracking_error(states: Sequence[tuple[float, AgentState]], ph: Phase) -> float | None:
    """Largest |xi - xi_ref| over the agents, from each one's last state in the phase's
    final second as observed: the second up to the newest state heard in the phase. An
    observer that heard nothing in the phase's last second of simulated time (a fraction
    of a second of wall in lockstep, and a loaded machine) still judges the agents it
    heard last; an agent silent since before that second (failed) is left out."""
    heard = [(t, s) for t, s in states if ph.start <= t < ph.end and s.epoch == ph.command.epoch]
    if not heard:
        return None
    newest = max(t for t, _ in heard)
    last = {s.id: s for t, s in heard if t >= newest - 1.0}
    return max(math.dist(s.pos, s.ref) for s in last.values())
