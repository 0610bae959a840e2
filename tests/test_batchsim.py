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
from uavswarm.sim.engineradio import all_pairs, build_table, table_stale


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
def test_compiled_table_gives_what_all_pairs_give(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Each run's table of its own (sim/engineradio.py) against all pairs."""
    spec = SPECS[name]
    monkeypatch.setattr(neighbours, "SPARSE_FROM", 10**9)
    dense = _arrays(simulate_batch(spec, engine=Engine.COMPILED))
    monkeypatch.setattr(neighbours, "SPARSE_FROM", 2)
    sparse = _arrays(simulate_batch(spec, engine=Engine.COMPILED))
    for key, value in dense.items():
        np.testing.assert_array_equal(sparse[key], value, err_msg=key)


def test_table_holds_every_pair_in_range_and_every_pair_heard() -> None:
    rng = np.random.default_rng(3)
    runs, n, skin = 2, 40, 0.5
    pos = np.zeros((runs * n, 3))
    pos[:, :2] = rng.uniform(-6.0, 6.0, (runs * n, 2))
    pos[17, :2] = pos[3, :2] + (7.0, 0.0)
    heard, heard_t = np.zeros((runs, n, n), dtype=np.int64), np.full((runs, n, n), -np.inf)
    cols, counts = np.zeros((runs, n, n), dtype=np.int64), np.zeros((runs, n), dtype=np.int64)
    # Robot 3 of run 0 heard robot 17, from far away, 0.05 s ago: in its old slots (all pairs).
    for r in range(runs):
        all_pairs(r, cols, counts)
    heard_t[0, 3, list(cols[0, 3, : counts[0, 3]]).index(17)] = 0.95
    built_xy = np.zeros((runs, n, 2))
    spare_k, spare_t = np.zeros((runs, n), dtype=np.int64), np.full((runs, n), -np.inf)
    for r in range(runs):
        build_table(
            r, 1.0, pos, heard, heard_t, cols, counts, built_xy, (2.0 + skin) ** 2, 0.3, spare_k, spare_t
        )
    xy = pos[:, :2].reshape(runs, n, 2)
    d = np.sqrt(((xy[:, :, None, :] - xy[:, None, :, :]) ** 2).sum(axis=-1))
    for r in range(runs):
        for i in range(n):
            kept = list(cols[r, i, : counts[r, i]])
            near = {j for j in range(n) if j != i and d[r, i, j] < 2.0 + skin}
            assert set(kept) == near | ({17} if (r, i) == (0, 3) else set())
            assert kept == sorted(kept)
    moved2 = (0.499 * skin) ** 2
    assert not table_stale(0, pos + 0.17, built_xy, moved2)
    assert table_stale(0, pos + np.array([0.0, 0.25, 0.0]), built_xy, moved2)
