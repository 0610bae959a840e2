"""The formation-law study: a sweep of the fast simulator, and the document it writes.

``operator study`` flies every cell of the sweep (law x N x sizing x start x
disturbance, ``seeds`` flights each) with sim/batchsim.py, keeps the
per-cell summary as JSON (lab/studyresults.py: the file's rows, read, checked and
merged), and renders docs/formation-laws.md with its tables and plots from that JSON.
Cells run in parallel over ``jobs`` processes, or on a Dask cluster with
``--scheduler`` (docs/cluster.md).
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import numpy as np

from uavswarm.agent.config import AgentConfig
from uavswarm.agent.lawspec import load_law, parse_parameters
from uavswarm.core.constants import PAPER_RADIUS, RHO_C, RHO_COMM
from uavswarm.core.formation import Formation, Shape, expected_spacing
from uavswarm.core.lawapi import FormationLaw
from uavswarm.core.laws import DEFAULT_LAW, LawName
from uavswarm.sim.batchsim import DISTURBED, NO_DISTURBANCE, BatchSpec, simulate_batch

if TYPE_CHECKING:
    from distributed import Client

LINE_ALPHA = math.pi / 4
SECTOR_ALPHA = 3 * math.pi / 2
ALTITUDE = 0.8
SHAPES = (Shape.CIRCLE, Shape.LINE, Shape.SECTOR)
ALL_N = (2, 3, 4, 5, 6, 8, 12, 16)
STARTS = ("transitions", "random-circle", "random-line", "random-sector")
SIZINGS = ("R=0.8", "lambda=1")


@dataclass(frozen=True, slots=True)
class Cell:
    law: str
    """The law's --law spec: a built-in name, a registered name or package.module:Name."""
    n: int
    sizing: str
    """"R=0.8" (the paper's radius) or "lambda=1" (R chosen so that lambda = 1 m)."""
    start: str
    """"transitions": circle, line, sector in turn, phases carried over (Section VI-C);
    "random-<shape>": that shape straight from random hover positions."""
    disturbed: bool
    params: tuple[str, ...] = ()
    """The law's parameters set, as ``--law-param`` takes them (NAME=VALUE)."""

    @property
    def law_label(self) -> str:
        """The law as the study's rows and page name it: its spec, and its parameters set."""
        return " ".join((self.law, *self.params))

    @property
    def row_key(self) -> tuple[object, ...]:
        """What names the cell's rows: their ``row_key`` (lab/studyresults.py)."""
        return (self.law_label, self.n, self.sizing, self.start, self.disturbed)


LARGE_N = (32, 64)
"""The large swarms the study flies with the default law, at lambda = 1 m only (at
R = 0.8 m their lambda would be below rho_c)."""


def phase_seconds(n: int) -> float:
    """How long each formation is given [s]: the ring laws slow down as N grows."""
    return 30.0 if n <= 6 else 45.0 if n <= 8 else 60.0 if n <= 16 else 240.0 if n <= 32 else 600.0


def formation(shape: Shape, n: int, sizing: str) -> Formation:
    alpha = LINE_ALPHA if shape is Shape.LINE else SECTOR_ALPHA if shape is Shape.SECTOR else 0.0
    radius = PAPER_RADIUS
    if sizing == "lambda=1":
        # expected_spacing is linear in R: scale the unit-radius spacing to 1 m.
        unit = expected_spacing(Formation(shape, 1.0, alpha), n)
        radius = 1.0 / unit
    return Formation(shape, radius, alpha, altitude=ALTITUDE)


def cell_spec(cell: Cell, seeds: int, seed: int = 0, law: FormationLaw | None = None) -> BatchSpec:
    """The batch of a cell; ``law`` overrides the cell's named law (its options, e.g. predicts)."""
    length = phase_seconds(cell.n)
    if cell.start == "transitions":
        timeline = tuple((k * length, formation(s, cell.n, cell.sizing)) for k, s in enumerate(SHAPES))
    else:
        shape = Shape(cell.start.removeprefix("random-"))
        timeline = ((0.0, formation(shape, cell.n, cell.sizing)),)
    return BatchSpec(
        agents=cell.n,
        timeline=timeline,
        duration=len(timeline) * length,
        runs=seeds,
        seed=seed,
        controller=AgentConfig(id=1, law=law or parse_parameters(load_law(cell.law), cell.params)),
        disturbance=DISTURBED if cell.disturbed else NO_DISTURBANCE,
    )


def _finite(values: np.ndarray) -> list[float]:
    return [float(v) for v in values if math.isfinite(float(v))]


def run_cell(
    cell: Cell, seeds: int, law: FormationLaw | None = None, *, parallel: bool = False
) -> list[dict[str, object]]:
    """One row per formation of the cell's timeline; ``parallel``: its seeds spread over the
    cores (the sweep spreads the cells instead)."""
    spec = cell_spec(cell, seeds, seed=1000 * cell.n + (7 if cell.disturbed else 0), law=law)
    t0 = time.perf_counter()
    result = simulate_batch(spec, parallel=parallel)
    wall = time.perf_counter() - t0
    rows: list[dict[str, object]] = []
    for ph in result.phases:
        c2, c5 = ph.converge_s(0.02), ph.converge_s(0.05)
        rows.append(
            {
                **asdict(cell),
                "law": cell.law_label,
                "shape": ph.formation.shape.value,
                "radius": ph.formation.radius,
                "lambda": ph.lam,
                "seeds": seeds,
                "spread_max": float(ph.spread_mean.max()),
                "spread_median": float(np.median(ph.spread_mean)),
                "spread_instant_max": float(ph.spread.max()),
                "error_max": float(ph.final_error.max()),
                "converged_2": int(np.isfinite(c2).sum()),
                "converged_5": int(np.isfinite(c5).sum()),
                "converge_2_median": float(np.median(_finite(c2))) if np.isfinite(c2).any() else None,
                "converge_2_max": max(_finite(c2)) if np.isfinite(c2).any() else None,
                "converge_5_median": float(np.median(_finite(c5))) if np.isfinite(c5).any() else None,
                "converge_5_max": max(_finite(c5)) if np.isfinite(c5).any() else None,
                "min_distance": float(ph.min_distance.min()),
                "min_distance_p5": float(np.percentile(ph.min_distance, 5)),
                "runs_below_rho_c": int((ph.min_distance < RHO_C).sum()),
                "wall_s": wall / len(result.phases),
                "sim_s": result.sim_seconds * seeds / len(result.phases),
            }
        )
    return rows


def cells(
    laws: Iterable[str],
    ns: Iterable[int],
    disturbances: Iterable[bool] = (False, True),
    sizings: Iterable[str] = SIZINGS,
    params: Iterable[str] = (),
) -> list[Cell]:
    """Every cell of ``laws`` x ``ns`` x ``sizings`` x the starts x ``disturbances``, the
    laws with ``params`` set (NAME=VALUE, as ``--law-param`` takes them); a value given
    twice counts once (the first), or its cells would be flown and counted twice."""
    laws, ns = list(dict.fromkeys(laws)), list(dict.fromkeys(ns))
    sizings = list(dict.fromkeys(sizings))
    disturbances = list(dict.fromkeys(disturbances))
    given = tuple(params)
    return [
        Cell(law, n, sizing, start, disturbed, given)
        for law in laws
        for n in ns
        for sizing in sizings
        for start in STARTS
        for disturbed in disturbances
    ]


def label(cell: Cell) -> str:
    return f"{cell.law_label} N={cell.n} {cell.sizing} {cell.start}{' disturbed' if cell.disturbed else ''}"


def _progress(k: int, total: int, cell: Cell, out: list[dict[str, object]]) -> None:
    worst = max(float(r["spread_max"]) for r in out)  # type: ignore[arg-type]
    closest = min(float(r["min_distance"]) for r in out)  # type: ignore[arg-type]
    print(f"[{k}/{total}] {label(cell)}: spread <= {worst:.3f}, min {closest:.3f} m", flush=True)


def _worker_signals() -> None:
    """A pool worker's signals: the process that started it stops it (``_stop_pool``). A
    forked worker inherits that process's handlers (``interrupt_on_signals``), which would
    turn the SIGTERM that stops it into an exception in the cell it flies, reported to the
    pool, and the worker would carry on; and Ctrl-C, sent to the terminal's whole process
    group, is for that process to act on, not for each worker."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)


STOP_GRACE = 5.0
"""How long a pool worker is given to end on SIGTERM before it is killed [s]."""


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """The cells not yet begun cancelled, the workers flying the others ended and reaped:
    on an exception (a signal's ``Interrupted``) the sweep stops now, and leaves no process
    behind it.  The executor has no public way to end a worker before Python 3.14."""
    workers = list((pool._processes or {}).values())
    manager: threading.Thread | None = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False, cancel_futures=True)
    for worker in workers:
        worker.terminate()
    for worker in workers:
        worker.join(STOP_GRACE)
        if worker.is_alive():
            worker.kill()
            worker.join()
    if manager is not None:
        # The pool's thread ends once it sees its workers gone. Waited for here: at exit,
        # Python 3.11 wakes it through a pipe that thread may be closing at that moment
        # (OSError: Bad file descriptor, printed on the way out).
        manager.join(STOP_GRACE)


def sweep(
    todo: Sequence[Cell], seeds: int, jobs: int, log: bool = True, client: Client | None = None
) -> list[dict[str, object]]:
    """Run the cells, the largest first so that the pool ends evenly: over ``jobs``
    processes here (one: in this process, as a profiler sees it), or on the Dask
    cluster of ``client`` (sim/cluster.py), one task per cell.  The rows come in the
    same order either way, and are the same numbers: each cell's seeds are its own
    (``run_cell``), whoever flies it.  The scheduler lost: SchedulerLostError, its ``done``
    the rows of each cell that came back, by cell."""
    order = sorted(todo, key=lambda c: -c.n * c.n * phase_seconds(c.n))
    if client is not None:
        from uavswarm.sim.cluster import SchedulerLostError, run_all

        done = [0]

        def arrived(k: int, out: list[dict[str, object]]) -> None:
            done[0] += 1
            if log:
                _progress(done[0], len(order), order[k], out)

        items = [(f"cell {label(c)}", (c, seeds)) for c in order]
        try:
            flown = run_all(client, run_cell, items, arrived)
        except SchedulerLostError as lost:  # its results by cell, in the sweep's order
            lost.done = {order[k]: lost.done[k] for k in sorted(lost.done)}
            raise
        return [row for out in flown for row in out]
    rows: list[dict[str, object]] = []
    with contextlib.ExitStack() as stack:
        if jobs == 1:
            outs: Iterable[list[dict[str, object]]] = map(run_cell, order, [seeds] * len(order))
        else:
            pool = stack.enter_context(ProcessPoolExecutor(max_workers=jobs, initializer=_worker_signals))
            # Runs before the pool's own exit, which would wait for the cells in flight.
            stack.push(lambda kind, _exc, _tb: _stop_pool(pool) if kind is not None else None)
            outs = pool.map(run_cell, order, [seeds] * len(order))
        for k, out in enumerate(outs):
            rows.extend(out)
            if log:
                _progress(k + 1, len(order), order[k], out)
    return rows


def law_names() -> list[str]:
    return [law.value for law in LawName]


DEFAULT = DEFAULT_LAW.value
__all__ = ["RHO_COMM", "Cell", "cells", "run_cell", "sweep"]
