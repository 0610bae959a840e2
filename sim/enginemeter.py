"""What the compiled engine (sim/engine.py) measures after each physics step, for one run:
the closest approach and the pairs within rho_c (over the neighbour table where it
holds every pair within rho_comm), the positions averaged over the end of each
formation, and at each sample the adjacent distances and their error
(core/metrics.py's adjacent distances, per run).  Plain functions
over arrays, compiled into the engine's loops.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from uavswarm.core.formation import CIRCLE_CODE, LINE_CODE
from uavswarm.sim.kernels import jitable

Array = NDArray[np.float64]
Ints = NDArray[np.int64]
Mask = NDArray[np.bool_]


@jitable
def closest_run(r: int, pos: Array, cols: Ints, counts: Ints, sparse: bool, rho_comm: float) -> float:
    """Run ``r``'s smallest 3-D distance between two vehicles [m]: over its table, and over
    all pairs when the table's closest is beyond rho_comm (the table cannot tell then)."""
    n = cols.shape[1]
    best = math.inf
    for i in range(n):
        q = r * n + i
        for s in range(counts[r, i]):
            p = r * n + cols[r, i, s]
            dx, dy, dz = pos[q, 0] - pos[p, 0], pos[q, 1] - pos[p, 1], pos[q, 2] - pos[p, 2]
            best = min(best, dx * dx + dy * dy + dz * dz)
    if sparse and math.sqrt(best) >= rho_comm:
        for i in range(n):
            q = r * n + i
            for j in range(n):
                if j != i:
                    p = r * n + j
                    dx, dy, dz = pos[q, 0] - pos[p, 0], pos[q, 1] - pos[p, 1], pos[q, 2] - pos[p, 2]
                    best = min(best, dx * dx + dy * dy + dz * dz)
    return math.sqrt(best)


@jitable
def mark_violations(r: int, pos: Array, cols: Ints, counts: Ints, rho_c2: float, violated: Mask) -> None:
    """Mark in ``violated[r]`` [i, j], i < j, the pairs closer than rho_c (squared ``rho_c2``)."""
    n = cols.shape[1]
    for i in range(n):
        q = r * n + i
        for s in range(counts[r, i]):
            j = cols[r, i, s]
            if j > i:
                p = r * n + j
                dx, dy, dz = pos[q, 0] - pos[p, 0], pos[q, 1] - pos[p, 1], pos[q, 2] - pos[p, 2]
                if dx * dx + dy * dy + dz * dz < rho_c2:
                    violated[r, i, j] = True


@jitable
def adjacent_run(xy: Array, shape: int, alpha: float, tx: float, ty: float, out: Array) -> None:
    """The distances [m] between the robots adjacent in formation order (along the line, or
    by bearing from the target, closing the circle) of the positions ``xy`` (N, 2) [m],
    into ``out`` (core.metrics.adjacent_distances)."""
    n = xy.shape[0]
    key = np.empty(n)
    for i in range(n):
        rx, ry = xy[i, 0] - tx, xy[i, 1] - ty
        key[i] = rx * math.cos(alpha) + ry * math.sin(alpha) if shape == LINE_CODE else math.atan2(ry, rx)
    order = np.argsort(key, kind="mergesort")
    pairs = n if shape == CIRCLE_CODE and n > 2 else n - 1
    for k in range(pairs):
        a, b = order[k], order[(k + 1) % n]
        dx, dy = xy[b, 0] - xy[a, 0], xy[b, 1] - xy[a, 1]
        out[k] = math.sqrt(dx * dx + dy * dy)


@jitable
def sample_error(adjacent: Array, lam: float) -> float:
    """max |d - lambda| / lambda over the adjacent distances [-]; inf when one is no number
    (a flight gone to nan never counts as formed: max would pass over it)."""
    worst = 0.0
    for k in range(adjacent.shape[0]):
        e = abs(adjacent[k] - lam)
        if math.isnan(e):
            return math.inf
        worst = max(worst, e)
    return worst / lam
