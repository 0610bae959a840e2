"""The simulator's neighbour table (sim/neighbours.py) changes nothing but the speed:
over the table and over all pairs the same flights give the same numbers, exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavswarm.core.formation import Formation, Shape
from uavswarm.sim import neighbours
from uavswarm.sim.batchresult import BatchResult
from uavswarm.sim.batchsim import BatchSpec, Disturbance, Engine, simulate_batch
from uavswarm.sim.neighbours import NeighbourTable


def _arrays(r: BatchResult) -> dict[str, np.ndarray]:
    out = {
        "min_distance": r.min_distance,
        "rho_c_violations": r.rho_c_violations,
        "final_positions": r.final_positions,
        "positions": r.positions,
        "phases_trace": r.phases_trace,
    }
    for c, ph in enumerate(r.phases):
        out |= {f"{c}.adjacent": ph.adjacent, f"{c}.errors": ph.errors, f"{c}.min": ph.min_distance}
    return out


SPECS = {
    # Bunched (a dense table) spreading to a circle of lambda = 1 m (a sparse one).
    "circle": BatchSpec(
        agents=12,
        timeline=((0.0, Formation(Shape.CIRCLE, 1.0 / (2.0 * math.sin(math.pi / 12)))),),
        duration=4.0,
        runs=2,
        record=True,
    ),
    # Loss, latency and gusts; a line that brings robots within rho_c of each other.
    "disturbed": BatchSpec(
        agents=10,
        timeline=((0.0, Formation(Shape.LINE, 0.8, 0.5)),),
        duration=3.0,
        runs=2,
        seed=5,
        rho_comm=1.2,
        disturbance=Disturbance(loss=0.2, latency=0.03, gust_accel=0.5, gust_rate=0.5),
        record=True,
    ),
}


@pytest.mark.parametrize("name", sorted(SPECS))
def test_table_gives_what_all_pairs_give(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """On the numpy engine, whose table is shared by the runs and may fall back to all pairs."""
    spec = SPECS[name]
    monkeypatch.setattr(neighbours, "SPARSE_FROM", 10**9)
    dense = _arrays(simulate_batch(spec, engine=Engine.NUMPY))
    built: list[bool] = []
    build = NeighbourTable.build

    def spy(self: NeighbourTable, xy: np.ndarray, heard_t: np.ndarray, now: float) -> None:
        build(self, xy, heard_t, now)
        built.append(self.dense)

    monkeypatch.setattr(NeighbourTable, "build", spy)
    monkeypatch.setattr(neighbours, "SPARSE_FROM", 2)
    monkeypatch.setattr(neighbours, "DENSE_FRACTION", 0.95)
    sparse = _arrays(simulate_batch(spec, engine=Engine.NUMPY))
    assert False in built, "the table was never used"
    for key, value in dense.items():
        np.testing.assert_array_equal(sparse[key], value, err_msg=key)


@pytest.mark.parametrize("name", sorted(SPECS))
def test_compiled_table_gives_what_all_pairs_give(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """On the compiled engine, each run's table of its own (sim/engineradio.py)."""
    spec = SPECS[name]
    monkeypatch.setattr(neighbours, "SPARSE_FROM", 10**9)
    dense = _arrays(simulate_batch(spec, engine=Engine.COMPILED))
    monkeypatch.setattr(neighbours, "SPARSE_FROM", 2)
    sparse = _arrays(simulate_batch(spec, engine=Engine.COMPILED))
    for key, value in dense.items():
        np.testing.assert_array_equal(sparse[key], value, err_msg=key)


def test_table_holds_every_pair_in_range_and_every_pair_heard() -> None:
    rng = np.random.default_rng(3)
    xy = rng.uniform(-6.0, 6.0, (2, 40, 2))
    heard_t = np.full((2, 40, 40), -np.inf)
    heard_t[0, 3, 17] = 0.95  # heard 0.05 s ago, from far away
    xy[0, 17] = xy[0, 3] + (7.0, 0.0)
    table = NeighbourTable(2, 40, 2.0, 0.3, skin=0.5)
    table.build(xy, heard_t, 1.0)
    assert not table.dense
    d = np.sqrt(((xy[:, :, None, :] - xy[:, None, :, :]) ** 2).sum(axis=-1))
    for r in range(2):
        for i in range(40):
            kept = set(table.cols[r, i][~table.pad[r, i]].tolist())
            near = {j for j in range(40) if j != i and d[r, i, j] < 2.5}
            assert kept == near | ({17} if (r, i) == (0, 3) else set())
            assert list(table.cols[r, i][~table.pad[r, i]]) == sorted(kept)
    assert not table.stale(xy + 0.17)
    assert table.stale(xy + np.array([0.0, 0.25]))
