"""Reading a flight log (record/flightlog.py): what it refuses."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import pytest

from uavswarm.core.formation import Formation, Shape
from uavswarm.record.flightlog import FlightLog, FlightLogError, PhaseRow, StateRow, TruthRow


def flight() -> FlightLog:
    log = FlightLog(scenario="synthetic")
    log.phases = [PhaseRow(0.0, 1.0, "circle", Formation(shape=Shape.CIRCLE, radius=0.8), 1)]
    log.events = [(0.0, "circle")]
    vehicles = ((1, 0.8, 0.0, 0.8, "flying"), (2, -0.8, 0.0, 0.8, "flying"))
    log.truth = [TruthRow(t=0.0, vehicles=vehicles, links=((1, 2),))]
    log.states = [StateRow(0.0, 1, 0.0, "in_formation", (0.8, 0.0, 0.8), (0.8, 0.0, 0.8), 1)]
    return log


def test_a_flight_log_reads_back_as_written(tmp_path: Path) -> None:
    path = tmp_path / "flight.json.gz"
    flight().save(path)
    assert FlightLog.load(path).ids == [1, 2]


@pytest.mark.parametrize("bad", [10**30, 2**31, 0, -3])
@pytest.mark.parametrize("where", ["truth", "link", "state"])
def test_a_flight_log_with_a_vehicle_id_out_of_range_is_refused(tmp_path: Path, bad: int, where: str) -> None:
    """Ids outside 1 .. 2^31 - 1 would overflow an export's int32 or name a topic /uav-3."""
    path = tmp_path / "flight.json.gz"
    flight().save(path)
    with gzip.open(path, "rt", encoding="utf-8") as f:
        data = json.load(f)
    if where == "truth":
        data["truth"][0][1][0][0] = bad
    elif where == "link":
        data["truth"][0][2] = [[1, bad]]
    else:
        data["states"][0][1] = bad
    with gzip.open(path, "wt", encoding="utf-8") as f:
        json.dump(data, f)
    with pytest.raises(FlightLogError, match=f"vehicle id {bad} outside 1..2147483647"):
        FlightLog.load(path)
