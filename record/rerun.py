"""The swarm in the rerun viewer: live (``operator watch``) or from a flight log (run.rrd).

Needs rerun-sdk (``pip install -e '.[viz]'``); nothing in the agents or the world
imports it.  Entities:

- ``world/vehicles`` points with labels, ``world/trails`` their last 10 s,
  ``world/references`` the references the agents track, ``world/links`` the radio
  links, ``world/target`` and ``world/formation`` the commanded formation's centre
  and outline, ``world/repulsion`` the repulsion influence circle of each vehicle
  that has a neighbour inside it;
- ``plots/adjacent/*`` adjacent distances in formation order with ``lambda``,
  ``plots/pairwise/*`` every pairwise distance with ``rho_c``, ``plots/phase/*``
  each virtual phase phi_vi, ``plots/tracking/*`` each |xi - xi_ref|;
- ``events``: formation commands and faults.

Timeline ``sim_time``: seconds on the run's clock.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from uavswarm.core.constants import RHO_C
from uavswarm.core.formation import expected_spacing
from uavswarm.core.metrics import adjacent_distances
from uavswarm.core.repulsion import RepulsionParams
from uavswarm.record.drawing import colour, outline
from uavswarm.record.flightlog import FlightLog, PhaseRow, StateRow, TruthRow

TIMELINE = "sim_time"
TRAIL_SECONDS = 10.0
TRAIL_STEP = 0.1
"""A trail keeps a point every this long [s] (ground truth comes at 50 Hz)."""


def blueprint() -> rrb.Blueprint:
    """The 3-D view beside the time series, laid out without the user arranging panels."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="world", name="swarm"),
                rrb.TextLogView(origin="events", name="events"),
                row_shares=[4, 1],
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="plots/adjacent", name="adjacent distances vs lambda [m]"),
                rrb.TimeSeriesView(origin="plots/pairwise", name="pairwise distances vs rho_c [m]"),
                rrb.TimeSeriesView(origin="plots/phase", name="virtual phases [rad]"),
                rrb.TimeSeriesView(origin="plots/tracking", name="tracking error [m]"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


class Recorder:
    """Logs truth, states and events of one run to a rerun recording stream."""

    def __init__(
        self,
        stream: rr.RecordingStream,
        repulsion: RepulsionParams | None = None,
        batch_scalars: bool = False,
    ) -> None:
        """``batch_scalars``: keep the plots' series and send each in one call on ``flush``
        (a recording written after the run: one ``rr.log`` per scalar per row took ~9 min
        for a 16-agent flight of 100 s, its 120 pairwise distances at 50 Hz)."""
        self.rec = stream
        self.repulsion = repulsion or RepulsionParams()
        self.phase: PhaseRow | None = None
        self._trails: dict[int, deque[tuple[float, tuple[float, float, float]]]] = {}
        self._batch = batch_scalars
        self._series: dict[str, tuple[list[float], list[float]]] = {}
        self._t = 0.0
        self._last_trail = -math.inf
        rr.log(
            "plots/pairwise/rho_c",
            rr.SeriesLines(colors=[(220, 0, 0)], names=["rho_c"]),
            static=True,
            recording=stream,
        )
        rr.log(
            "plots/adjacent/lambda",
            rr.SeriesLines(colors=[(0, 0, 0)], names=["lambda"]),
            static=True,
            recording=stream,
        )

    def _time(self, t: float) -> None:
        self._t = t
        rr.set_time(TIMELINE, duration=t, recording=self.rec)

    def _scalar(self, path: str, value: float) -> None:
        if not self._batch:
            rr.log(path, rr.Scalars(value), recording=self.rec)
            return
        times, values = self._series.setdefault(path, ([], []))
        times.append(self._t)
        values.append(value)

    def flush(self) -> None:
        """Send the series gathered (``batch_scalars``), one call per series."""
        for path, (times, values) in self._series.items():
            rr.send_columns(
                path,
                indexes=[rr.TimeColumn(TIMELINE, duration=times)],
                columns=rr.Scalars.columns(scalars=values),
                recording=self.rec,
            )
        self._series.clear()

    def formation(self, p: PhaseRow) -> None:
        self.phase = p
        self._time(p.start)
        f = p.formation
        rr.log(
            "world/target",
            rr.Points3D([(f.target[0], f.target[1], 0.0)], radii=[0.03], colors=[(0, 0, 0)]),
            recording=self.rec,
        )
        rr.log(
            "world/formation",
            rr.LineStrips3D([outline(f)], colors=[(120, 120, 120)], radii=[0.005]),
            recording=self.rec,
        )

    def event(self, t: float, text: str) -> None:
        self._time(t)
        rr.log("events", rr.TextLog(text, level=rr.TextLogLevel.INFO), recording=self.rec)

    def truth(self, row: TruthRow) -> None:
        self._time(row.t)
        ids = [v[0] for v in row.vehicles]
        pos = {v[0]: (v[1], v[2], v[3]) for v in row.vehicles}
        rr.log(
            "world/vehicles",
            rr.Points3D(
                [pos[i] for i in ids],
                radii=[0.04] * len(ids),
                colors=[colour(i) for i in ids],
                labels=[f"UAV {i} ({v[4]})" for i, v in zip(ids, row.vehicles, strict=True)],
            ),
            recording=self.rec,
        )
        rr.log(
            "world/links",
            rr.LineStrips3D(
                [np.array((pos[a], pos[b])) for a, b in row.links if a in pos and b in pos],
                colors=[(60, 160, 255)],
                radii=[0.003],
            ),
            recording=self.rec,
        )
        for i in ids:
            trail = self._trails.setdefault(i, deque())
            if not trail or row.t - trail[-1][0] >= TRAIL_STEP:
                trail.append((row.t, pos[i]))
            while trail and trail[0][0] < row.t - TRAIL_SECONDS:
                trail.popleft()
        if row.t - self._last_trail >= 0.2:
            self._last_trail = row.t
            rr.log(
                "world/trails",
                rr.LineStrips3D(
                    [np.array([p for _, p in self._trails[i]]) for i in ids],
                    colors=[colour(i) for i in ids],
                    radii=[0.004],
                ),
                recording=self.rec,
            )
        self._distances(row, ids, pos)

    def _distances(self, row: TruthRow, ids: list[int], pos: dict[int, tuple[float, float, float]]) -> None:
        flying = [i for i, v in zip(ids, row.vehicles, strict=True) if v[4] == "flying"]
        self._scalar("plots/pairwise/rho_c", RHO_C)
        for k, a in enumerate(ids):
            for b in ids[k + 1 :]:
                self._scalar(f"plots/pairwise/{a}-{b}", math.dist(pos[a], pos[b]))
        f = self.phase.formation if self.phase is not None else None
        if f is None or len(flying) < 2:
            return
        lam = expected_spacing(f, len(flying))
        self._scalar("plots/adjacent/lambda", lam)
        for k, d in enumerate(adjacent_distances(f, [(pos[i][0], pos[i][1]) for i in flying])):
            self._scalar(f"plots/adjacent/d{k + 1}", d)
        radius = self.repulsion.influence(lam, lam)
        near = [i for i in flying if any(j != i and math.dist(pos[i], pos[j]) < radius for j in flying)]
        circles = [
            [
                (
                    pos[i][0] + radius * math.cos(a * math.pi / 16),
                    pos[i][1] + radius * math.sin(a * math.pi / 16),
                    pos[i][2],
                )
                for a in range(33)
            ]
            for i in near
        ]
        rr.log(
            "world/repulsion",
            rr.LineStrips3D([np.array(c) for c in circles], colors=[(255, 80, 80)], radii=[0.002]),
            recording=self.rec,
        )

    def states(self, rows: Iterable[StateRow]) -> None:
        refs: dict[int, tuple[float, float, float]] = {}
        t_last = None
        for s in rows:
            self._time(s.t)
            t_last = s.t
            refs[s.id] = s.ref
            self._scalar(f"plots/phase/{s.id}", s.phase)
            self._scalar(f"plots/tracking/{s.id}", math.dist(s.pos, s.ref))
        if refs and t_last is not None:
            ids = sorted(refs)
            rr.log(
                "world/references",
                rr.Points3D(
                    [refs[i] for i in ids], radii=[0.015] * len(ids), colors=[colour(i) for i in ids]
                ),
                recording=self.rec,
            )


def write_rrd(flight: FlightLog, path: Path) -> None:
    """The flight log as a rerun recording (with its blueprint), in time order."""
    rec = rr.RecordingStream("uavswarm", recording_id=f"{flight.scenario}-{path.parent.name}")
    rec.save(path, default_blueprint=blueprint())
    recorder = Recorder(rec, batch_scalars=True)
    log_flight(recorder, flight)
    recorder.flush()
    rec.flush()
    rec.disconnect()


def log_flight(r: Recorder, flight: FlightLog) -> None:
    """Every row of the flight log, merged in time order."""
    merged: list[tuple[float, int, PhaseRow | str | TruthRow | StateRow]] = []
    merged += [(p.start, 0, p) for p in flight.phases]
    merged += [(t, 1, text) for t, text in flight.events]
    merged += [(row.t, 2, row) for row in flight.truth]
    merged += [(s.t, 3, s) for s in flight.states]
    merged.sort(key=lambda e: (e[0], e[1]))
    for t, _, item in merged:
        if isinstance(item, PhaseRow):
            r.formation(item)
        elif isinstance(item, str):
            r.event(t, item)
        elif isinstance(item, TruthRow):
            r.truth(item)
        else:
            r.states([item])
