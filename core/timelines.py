"""The paper's timelines, pure: used by ``operator scenario``/``up`` and the simulator.

paper-1 (Section VI-B): take-off; t = 15 s circle R = 0.8 m at 0.9 m; t = 30 s
UAV 1 fails; t = 50 s it recovers; end at 70 s.
paper-2 (Section VI-C): take-off; t = 15 s circle R = 0.8 m at 0.8 m; t = 30 s
line alpha_F = pi/4; t = 50 s sector alpha_S = 3 pi/2; end at 70 s.

``ScenarioParams.start`` and ``hold`` move those times (the first event, and the time
from one event to the next and from the last to the end) for a shorter run; the
paper's are 15 s and 20 s (its scenario 1 holds the circle 15 s before the failure).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from uavswarm.core.formation import Formation, Shape
from uavswarm.core.types import FaultAction


@dataclass(frozen=True, slots=True)
class Fault:
    action: FaultAction
    id: int


@dataclass(frozen=True, slots=True)
class ScenarioParams:
    radius: float = 0.8
    altitude: float | None = None
    """Hover altitude [m]; None: the paper's (0.9 m in scenario 1, 0.8 m in scenario 2)."""
    target: tuple[float, float] = (0.0, 0.0)
    line_alpha: float = math.pi / 4
    sector_alpha: float = 3 * math.pi / 2
    fail_id: int = 1
    """The UAV that leaves in scenario 1."""
    start: float = 15.0
    """When the first formation is commanded [s after the start]; the vehicles take off
    and hover before it."""
    hold: float | None = None
    """The time between two events and from the last to the end [s]; None: the paper's
    (15 s from the circle to the failure and 20 s after it in scenario 1, 20 s in 2)."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start) and self.start >= 3.0):
            raise ValueError(
                f"start must be >= 3 s (the vehicles take off and hover first), got {self.start}"
            )
        if self.hold is not None and not (math.isfinite(self.hold) and self.hold >= 5.0):
            raise ValueError(f"hold must be >= 5 s (each formation held that long), got {self.hold}")


@dataclass(frozen=True, slots=True)
class Scenario:
    name: str
    events: tuple[tuple[float, Formation | Fault], ...]
    """(time after the start [s], formation or fault) in time order."""
    end: float
    """Duration [s]."""


def paper_1(p: ScenarioParams = ScenarioParams()) -> Scenario:
    altitude = 0.9 if p.altitude is None else p.altitude
    circle = Formation(shape=Shape.CIRCLE, radius=p.radius, target=p.target, altitude=altitude)
    t0 = p.start
    fail = t0 + (15.0 if p.hold is None else p.hold)
    recover = fail + (20.0 if p.hold is None else p.hold)
    return Scenario(
        name="paper-1",
        events=(
            (t0, circle),
            (fail, Fault(FaultAction.FAIL, p.fail_id)),
            (recover, Fault(FaultAction.RECOVER, p.fail_id)),
        ),
        end=recover + (20.0 if p.hold is None else p.hold),
    )


def paper_2(p: ScenarioParams = ScenarioParams()) -> Scenario:
    altitude = 0.8 if p.altitude is None else p.altitude

    def f(shape: Shape, alpha: float = 0.0) -> Formation:
        return Formation(shape=shape, radius=p.radius, alpha=alpha, target=p.target, altitude=altitude)

    t0 = p.start
    line = t0 + (15.0 if p.hold is None else p.hold)
    hold = 20.0 if p.hold is None else p.hold
    return Scenario(
        name="paper-2",
        events=(
            (t0, f(Shape.CIRCLE)),
            (line, f(Shape.LINE, p.line_alpha)),
            (line + hold, f(Shape.SECTOR, p.sector_alpha)),
        ),
        end=line + 2 * hold,
    )


SCENARIOS = {"paper-1": paper_1, "paper-2": paper_2}
