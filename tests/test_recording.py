"""The rerun recording written after a run: its plots' series sent in one call each
(``Recorder(batch_scalars=True)``) hold the same points as one ``rr.log`` per row."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

rr = pytest.importorskip("rerun")
pa = pytest.importorskip("pyarrow")

from uavswarm.core.formation import Formation, Shape  # noqa: E402
from uavswarm.record.flightlog import FlightLog, PhaseRow, StateRow, TruthRow  # noqa: E402
from uavswarm.record.rerun import Recorder, log_flight  # noqa: E402


def flight() -> FlightLog:
    circle = Formation(shape=Shape.CIRCLE, radius=0.8)
    log = FlightLog(scenario="synthetic")
    log.phases = [PhaseRow(0.0, 2.0, "circle", circle, 1)]
    log.events = [(0.0, "circle")]
    for k in range(100):
        t = 0.02 * k
        vehicles = tuple(
            (i, 0.8 * math.cos(i + 0.1 * t), 0.8 * math.sin(i + 0.1 * t), 0.8, "flying") for i in (1, 2, 3)
        )
        log.truth.append(TruthRow(t=t, vehicles=vehicles, links=((1, 2), (2, 3))))
        log.states += [
            StateRow(t, i, 0.1 * i + t, "in_formation", vehicles[i - 1][1:4], (0, 0, 0.8), 1)
            for i in (1, 2, 3)
        ]
    return log


def series(path: Path) -> dict[str, list[tuple[float, float]]]:
    """Per plots/ entity, its (sim_time [s], scalar) points."""
    out: dict[str, list[tuple[float, float]]] = {}
    for chunk in rr.chunk.RrdReader(str(path)).store().stream().to_chunks():
        if not chunk.entity_path.startswith("/plots/") or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "sim_time" not in names:
            continue
        times = batch.column(names.index("sim_time")).cast(pa.int64()).to_pylist()  # ns
        values = batch.column(next(i for i, n in enumerate(names) if n.endswith("scalars"))).to_pylist()
        points = out.setdefault(chunk.entity_path, [])
        for t, v in zip(times, values, strict=True):
            points.append((t * 1e-9, v[0]))
    return {k: sorted(v) for k, v in out.items()}


def record(path: Path, batch: bool) -> None:
    rec = rr.RecordingStream("uavswarm-test", recording_id=path.stem)
    rec.save(path)
    recorder = Recorder(rec, batch_scalars=batch)
    log_flight(recorder, flight())
    recorder.flush()
    rec.flush()
    rec.disconnect()


def test_series_sent_at_once_equal_the_logged_ones(tmp_path: Path) -> None:
    record(tmp_path / "logged.rrd", batch=False)
    record(tmp_path / "columns.rrd", batch=True)
    logged, columns = series(tmp_path / "logged.rrd"), series(tmp_path / "columns.rrd")
    assert {"/plots/pairwise/1-2", "/plots/pairwise/2-3", "/plots/phase/3", "/plots/tracking/1"} <= set(
        logged
    )
    assert columns.keys() == logged.keys()
    for entity, points in logged.items():
        assert len(points) >= 100, entity
        assert [t for t, _ in columns[entity]] == pytest.approx([t for t, _ in points]), entity
        assert [v for _, v in columns[entity]] == [v for _, v in points], entity


def test_report_refuses_a_vehicle_the_run_did_not_fly(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from uavswarm.operator import cli as operator_cli

    flight().save(tmp_path / "flight.json.gz")
    assert operator_cli.main(["report", str(tmp_path), "--id", "9", "--out", str(tmp_path / "figs")]) == 2
    assert "no vehicle 9 in this run (ids [1, 2, 3])" in capsys.readouterr().err
    assert not (tmp_path / "figs").exists()
