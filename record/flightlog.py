"""The compact record of a run: ground truth, agent states and events, as gzipped JSON.

``operator up --out DIR`` and ``operator scenario --out DIR`` write DIR/flight.json.gz;
``operator report`` and the rerun recorder read it.  Pure: no zenoh.

Layout (version 1): ``truth`` is a list of [t, [[id, x, y, z, status], ...], [[i, j], ...]]
(the world's ground truth at its rate, links as id pairs); ``states`` a list of
[t, id, phase, mode, x, y, z, ref_x, ref_y, ref_z, epoch] (agent states, thinned);
``phases`` a list of {start, end, label, shape, radius, alpha, target, altitude,
epoch}; ``events`` a list of [t, text].  Times are seconds on the run's clock.
"""

from __future__ import annotations

import gzip
import json
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from uavswarm.core.formation import Formation, Shape
from uavswarm.core.types import AgentMode, AgentState, Truth
from uavswarm.operator.verdict import Phase

VERSION = 1
FILENAME = "flight.json.gz"
MAX_ID = 2**31 - 1
"""The largest vehicle id a flight log holds: the exports' fields are 32-bit (record/ros2.py)."""


class FlightLogError(ValueError):
    """The file is not a flight log this version can read."""


def _vehicle_id(value: float | str) -> int:
    """A vehicle id, 1 .. MAX_ID: a larger one overflows an export's 32-bit field, and one
    below 1 names no vehicle (an export would give it a topic /uav-3)."""
    vid = int(value)
    if not 1 <= vid <= MAX_ID:
        raise ValueError(f"vehicle id {vid} outside 1..{MAX_ID}")
    return vid


def find(run: Path) -> Path:
    """The flight log of ``run``: a run directory's flight.json.gz, or the file itself."""
    path = run / FILENAME if run.is_dir() else run
    if not path.exists():
        raise FlightLogError(f"{path} not found (give a run directory or its {FILENAME})")
    return path


@dataclass(frozen=True, slots=True)
class TruthRow:
    t: float
    vehicles: tuple[tuple[int, float, float, float, str], ...]
    """(id, x, y, z, status)."""
    links: tuple[tuple[int, int], ...]


@dataclass(frozen=True, slots=True)
class StateRow:
    t: float
    id: int
    phase: float
    mode: str
    pos: tuple[float, float, float]
    ref: tuple[float, float, float]
    epoch: int


@dataclass(frozen=True, slots=True)
class PhaseRow:
    start: float
    end: float
    label: str
    formation: Formation
    epoch: int


def _r3(v: tuple[float, float, float]) -> tuple[float, float, float]:
    return round(v[0], 4), round(v[1], 4), round(v[2], 4)


def truth_row(t: float, truth: Truth) -> TruthRow:
    """A world truth message as a row (positions to 0.1 mm), received at ``t`` [s]."""
    return TruthRow(
        t=round(t, 4),
        vehicles=tuple((v.id, *_r3(v.pos), v.status.value) for v in truth.vehicles),
        links=truth.links,
    )


def state_row(t: float, s: AgentState) -> StateRow:
    """An agent state as a row, received at ``t`` [s]."""
    return StateRow(
        t=round(t, 4),
        id=s.id,
        phase=round(s.phase, 5),
        mode=s.mode.value,
        pos=_r3(s.pos),
        ref=_r3(s.ref),
        epoch=s.epoch,
    )


@dataclass
class FlightLog:
    scenario: str
    truth: list[TruthRow] = field(default_factory=list)
    states: list[StateRow] = field(default_factory=list)
    phases: list[PhaseRow] = field(default_factory=list)
    events: list[tuple[float, str]] = field(default_factory=list)

    @classmethod
    def from_run(
        cls,
        scenario: str,
        phases: Sequence[Phase],
        truths: Sequence[tuple[float, Truth]],
        states: Sequence[tuple[float, AgentState]],
        events: Sequence[tuple[float, str]] = (),
    ) -> FlightLog:
        log = cls(scenario=scenario)
        log.truth = [truth_row(t, tr) for t, tr in truths]
        log.states = [state_row(t, s) for t, s in states]
        for ph in phases:
            log.phases.append(
                PhaseRow(
                    ph.start,
                    ph.end,
                    ph.label or ph.command.formation.shape.value,
                    ph.command.formation,
                    ph.command.epoch,
                )
            )
        log.events = list(events) or [(ph.start, ph.label) for ph in log.phases]
        return log

    # Files -----------------------------------------------------------------

    def save(self, path: Path) -> None:
        data = {
            "version": VERSION,
            "scenario": self.scenario,
            "truth": [[r.t, [list(v) for v in r.vehicles], [list(p) for p in r.links]] for r in self.truth],
            "states": [[s.t, s.id, s.phase, s.mode, *s.pos, *s.ref, s.epoch] for s in self.states],
            "phases": [
                {
                    "start": p.start,
                    "end": p.end,
                    "label": p.label,
                    "shape": p.formation.shape.value,
                    "radius": p.formation.radius,
                    "alpha": p.formation.alpha,
                    "target": list(p.formation.target),
                    "altitude": p.formation.altitude,
                    "epoch": p.epoch,
                }
                for p in self.phases
            ],
            "events": [[t, text] for t, text in self.events],
        }
        with gzip.open(path, "wt", encoding="utf-8") as f:
            json.dump(data, f, separators=(",", ":"))

    @classmethod
    def load(cls, path: Path) -> FlightLog:
        try:
            with gzip.open(path, "rt", encoding="utf-8") as f:
                data = json.load(f)
        except (
            OSError,
            EOFError,
            zlib.error,
            json.JSONDecodeError,
            UnicodeDecodeError,
            RecursionError,
        ) as exc:
            raise FlightLogError(f"{path}: not a gzipped JSON flight log ({exc})") from None
        if not isinstance(data, dict) or data.get("version") != VERSION:
            raise FlightLogError(f"{path}: not a version {VERSION} flight log")
        try:
            log = cls(scenario=str(data["scenario"]))
            for t, vehicles, links in data["truth"]:
                log.truth.append(
                    TruthRow(
                        float(t),
                        tuple(
                            (_vehicle_id(v[0]), float(v[1]), float(v[2]), float(v[3]), str(v[4]))
                            for v in vehicles
                        ),
                        tuple((_vehicle_id(a), _vehicle_id(b)) for a, b in links),
                    )
                )
            for row in data["states"]:
                t, vid, phase, mode, x, y, z, rx, ry, rz, epoch = row
                AgentMode(mode)  # refuse unknown modes
                pos = (float(x), float(y), float(z))
                ref = (float(rx), float(ry), float(rz))
                log.states.append(
                    StateRow(float(t), _vehicle_id(vid), float(phase), mode, pos, ref, int(epoch))
                )
            for p in data["phases"]:
                formation = Formation(
                    Shape(p["shape"]),
                    float(p["radius"]),
                    float(p["alpha"]),
                    (float(p["target"][0]), float(p["target"][1])),
                    float(p["altitude"]),
                )
                log.phases.append(
                    PhaseRow(float(p["start"]), float(p["end"]), str(p["label"]), formation, int(p["epoch"]))
                )
            log.events = [(float(t), str(text)) for t, text in data["events"]]
        except (KeyError, TypeError, ValueError, IndexError, OverflowError) as exc:
            raise FlightLogError(f"{path}: malformed flight log ({type(exc).__name__}: {exc})") from None
        return log

    # Views -----------------------------------------------------------------

    @property
    def ids(self) -> list[int]:
        return sorted({v[0] for r in self.truth for v in r.vehicles})

    def duration(self) -> float:
        last = [r.t for r in self.truth[-1:]] + [s.t for s in self.states[-1:]]
        return max(last, default=0.0)

    def phase_at(self, t: float) -> PhaseRow | None:
        for p in self.phases:
            if p.start <= t < p.end:
                return p
        return None
