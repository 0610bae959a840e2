"""A few cells of the formation-law study (docs/formation-laws.md), pinned so that regressions show.

Small N and few seeds; the full sweep is `operator study`.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import pytest

from uavswarm.agent.config import AgentConfig
from uavswarm.core.constants import RHO_C
from uavswarm.core.laws import PhaseLaw
from uavswarm.lab import study
from uavswarm.lab.study import Cell, cell_spec, run_cell
from uavswarm.lab.studyresults import merge
from uavswarm.sim.batchsim import simulate_batch


@pytest.mark.parametrize("n", [3, 4, 5])
def test_default_law_transitions_end_even_and_apart(n: int) -> None:
    rows = run_cell(Cell("ring-unrolled", n, "R=0.8", "transitions", False), seeds=4)
    assert [r["shape"] for r in rows] == ["circle", "line", "sector"]
    for r in rows:
        assert r["spread_max"] <= 0.02, r
        assert r["converged_2"] == 4, r
        assert r["min_distance"] > RHO_C, r


def test_default_law_random_line_keeps_order() -> None:
    """From scattered hover positions the line forms without anyone crossing it (start phase)."""
    rows = run_cell(Cell("ring-unrolled", 4, "R=0.8", "random-line", False), seeds=8)
    assert rows[0]["spread_max"] <= 0.02
    assert rows[0]["min_distance"] > 1.5 * RHO_C


def test_default_law_random_line_under_latency_locks_unless_predicted() -> None:
    """Disturbed (20 % loss, 50 ms latency, gusts) random lines of N = 8: with the heard
    phases used as heard (--no-predict-phases), some flights end with two references
    locked together (spread 130-420 %); read at the present (the default), all end
    within 5 %, the gusts rejected by the position loop's disturbance observer.  (With the
    further pairs the lock is rarer, 8 seeds do not show it; 50 do: 207 %.  So the
    nearest pair alone here.)"""
    cell = Cell("ring-unrolled", 8, "R=0.8", "random-line", True)
    as_heard = dataclasses.replace(PhaseLaw(), predicts=False, hops=1)
    assert run_cell(cell, seeds=8, law=as_heard)[0]["spread_max"] > 0.5
    rows = run_cell(cell, seeds=8)
    assert rows[0]["spread_max"] <= 0.05, rows[0]
    assert rows[0]["min_distance"] > RHO_C, rows[0]


def test_gust_observer_holds_disturbed_sectors_within_5_percent() -> None:
    """Disturbed random sectors of N = 8 (lambda = 0.41 m; 5 % is 2 cm): with eq. (9)
    alone the gusts leave the vehicles beyond 5 %; with the observer's feedforward
    (the default) within 3 %."""
    cell = Cell("ring-unrolled", 8, "R=0.8", "random-sector", True)
    spec = dataclasses.replace(cell_spec(cell, 4, seed=8007), controller=AgentConfig(id=1, observer=None))
    assert simulate_batch(spec).phases[0].spread_mean.max() > 0.05
    rows = run_cell(cell, seeds=4)
    assert rows[0]["spread_max"] <= 0.03, rows[0]
    assert rows[0]["min_distance"] > RHO_C, rows[0]


def test_tight_sector_forms_once_the_repulsion_floor_yields() -> None:
    """N = 16 in a sector of R = 0.8 m: lambda = 0.22 m, below the repulsion's floor of
    0.25 m; with the floor lowered to 0.8 lambda the sector forms (a fixed 0.25 m floor holds the
    evenly spaced neighbours apart, docs/parameters.md)."""
    rows = run_cell(Cell("ring-unrolled", 16, "R=0.8", "transitions", False), seeds=2)
    assert rows[2]["shape"] == "sector"
    assert rows[2]["spread_max"] <= 0.02, rows[2]


def test_n16_random_sector_forms_fast_with_further_pairs_and_apart_with_transit_repulsion() -> None:
    """N = 16 from random starts into a sector of R = 0.8 m (lambda = 0.22 m, 6 cm above
    rho_c).  At k = 3 the nearest pairs alone leave the gaps' slow mode (t2 56 s over
    4 seeds) and the further pairs form it in 23 s, as k = 6 does with them (the nearest
    pairs alone at k = 6: 29 s), and the default k = 12.  Repulsion only within
    0.8 lambda let arriving robots pass within rho_c of their settled neighbours (9 of
    10 flights); with the influence grown by the tracking error and the speed none
    does."""
    cell = Cell("ring-unrolled", 16, "R=0.8", "random-sector", False)
    rows = run_cell(cell, seeds=4)[0]
    assert rows["spread_max"] <= 0.02, rows
    assert rows["converged_2"] == 4 and rows["converge_2_max"] <= 40.0, rows
    assert rows["min_distance"] > RHO_C, rows
    slow = dataclasses.replace(PhaseLaw(), gain=3.0)
    nearest = run_cell(cell, seeds=4, law=dataclasses.replace(slow, hops=1))[0]
    assert nearest["converged_2"] < 4 or nearest["converge_2_max"] > 45.0, nearest
    further = run_cell(cell, seeds=4, law=slow)[0]
    assert further["converged_2"] == 4 and further["converge_2_max"] <= 40.0, further
    config = AgentConfig(id=1)
    plain = dataclasses.replace(config.repulsion, transit_gain=0.0, braking_time=0.0)
    spec = dataclasses.replace(
        cell_spec(cell, 4, seed=16000), controller=dataclasses.replace(config, repulsion=plain)
    )
    assert simulate_batch(spec).phases[0].min_distance.min() < RHO_C


def test_paper_law_as_printed_leaves_even_n_circles_uneven() -> None:
    """With floor(|N_i|/2) harmonics, N = 4 and 6 keep non-even equilibria."""
    for n in (4, 6):
        rows = run_cell(Cell("paper", n, "R=0.8", "random-circle", False), seeds=8)
        assert rows[0]["spread_max"] > 0.5, rows[0]
        assert rows[0]["converged_5"] < 8


def test_paper_law_counting_the_agent_evens_the_circle() -> None:
    rows = run_cell(Cell("paper-self", 4, "R=0.8", "random-circle", False), seeds=8)
    assert rows[0]["spread_max"] <= 0.02


def test_paper_law_line_under_range_limit_stays_uneven() -> None:
    """Under rho_comm = 2 m the N = 4 line of R = 0.8 is not evenly spaced."""
    rows = run_cell(Cell("paper-self", 4, "R=0.8", "transitions", False), seeds=8)
    line = rows[1]
    assert line["shape"] == "line"
    assert line["spread_max"] > 0.1, line


def test_operator_sim_json() -> None:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "uavswarm.operator.cli",
            "sim",
            "--agents",
            "4",
            "--shape",
            "circle",
            "--duration",
            "15",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    r = json.loads(out.stdout)
    assert r["lambda"] == pytest.approx(1.131371, abs=1e-5)
    assert len(r["adjacent_distances"]) == 4
    assert all(abs(d - r["lambda"]) / r["lambda"] < 0.02 for d in r["adjacent_distances"])
    assert r["spread"] < 0.02
    assert r["converge_s"]["5%"] is not None and r["converge_s"]["5%"] < 15
    assert r["min_distance"] > RHO_C
    assert r["rho_c_violations"] == 0


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--agents", "1"], "--agents must be in [2, 1024]"),
        (["--agents", "4", "--radius", "0"], "--radius must be positive"),
        (["--agents", "4", "--loss", "1.5"], "--loss must be in [0, 1)"),
        (["--agents", "4", "--shape", "sector", "--alpha", "7"], "sector alpha_S must be in (0, 2 pi]"),
        (["--agents", "4", "--ring-hops", "0"], "--ring-hops must be in [1, 16]"),
    ],
)
def test_operator_sim_refuses_nonsense(argv: list[str], needle: str) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "uavswarm.operator.cli", "sim", *argv],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert out.returncode == 2
    assert needle in out.stderr


def _row(law: str, n: int, wall: float) -> dict[str, object]:
    return {"law": law, "n": n, "sizing": "R=0.8", "start": "transitions", "disturbed": False, "wall_s": wall}


def test_merge_counts_a_cell_flown_again_once() -> None:
    """--merge: the new rows replace the old ones of their cells, and the page's wall time
    is the new run's plus the earlier run's share for the rows it keeps."""
    old_meta = {"wall_s": 100.0, "command": "operator study --laws ring"}
    old = [_row("ring", 2, 30.0), _row("ring", 3, 10.0), _row("paper", 2, 10.0)]
    new = [_row("ring", 2, 4.0), _row("ring", 3, 4.0)]
    meta, rows = merge(old_meta, old, {"wall_s": 8.0, "command": "operator study --laws ring --merge"}, new)
    assert [(r["law"], r["n"], r["wall_s"]) for r in rows] == [
        ("paper", 2, 10.0),
        ("ring", 2, 4.0),
        ("ring", 3, 4.0),
    ]
    assert meta["wall_s"] == 8.0 + 100.0 * 10.0 / 50.0
    assert meta["commands"] == ["operator study --laws ring", "operator study --laws ring --merge"]
    # New cells only: the earlier run's wall counts whole.
    meta, rows = merge(
        old_meta, old, {"wall_s": 5.0, "command": "operator study --n 4 --merge"}, [_row("ring", 4, 5.0)]
    )
    assert meta["wall_s"] == 105.0 and len(rows) == 4


def test_merge_of_a_sweep_flown_again_whole_keeps_only_its_command() -> None:
    old = [_row("ring", 2, 30.0), _row("ring", 3, 10.0)]
    again = [_row("ring", 2, 4.0), _row("ring", 3, 4.0)]
    meta, rows = merge({"wall_s": 100.0, "commands": ["a", "b"]}, old, {"wall_s": 8.0, "command": "c"}, again)
    assert meta["wall_s"] == 8.0 and meta["commands"] == ["c"] and rows == again


def test_merge_shares_an_old_wall_by_the_rows_kept_when_rows_carry_none() -> None:
    old = [{k: v for k, v in _row("ring", n, 0.0).items() if k != "wall_s"} for n in (2, 3, 4, 5)]
    new = [_row("ring", 2, 8.0)]
    meta, _ = merge({"wall_s": 100.0, "command": "a"}, old, {"wall_s": 8.0, "command": "b"}, new)
    assert meta["wall_s"] == 8.0 + 75.0 and meta["commands"] == ["a", "b"]


def test_one_job_flies_the_cells_in_this_process_and_two_the_same_rows(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    flown: list[int] = []

    def recorded(cell: Cell, seeds: int) -> list[dict[str, object]]:
        flown.append(os.getpid())
        return run_cell(cell, seeds)

    todo = study.cells(["ring-unrolled"], [2], disturbances=[False], sizings=["R=0.8"])[1:3]
    with monkeypatch.context() as patched:
        patched.setattr(study, "run_cell", recorded)
        alone = study.sweep(todo, seeds=1, jobs=1, log=False)
    assert flown == [os.getpid()] * len(todo)
    pooled = study.sweep(todo, seeds=1, jobs=2, log=False)
    assert len(alone) == len(todo)
    assert [{**r, "wall_s": 0} for r in alone] == [{**r, "wall_s": 0} for r in pooled]
