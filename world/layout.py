"""Where the vehicles stand at the start: the layouts of take-off positions.

Apart from the world's simulation (world/sim.py) so that the command lines that offer
``--layout`` import no more than this (no compiled physics).
"""

from __future__ import annotations

import math
import random
from enum import Enum

import numpy as np


class Layout(Enum):
    PAPER = "paper"
    GRID = "grid"
    RANDOM = "random"


def initial_positions(layout: Layout, n: int, seed: int = 0) -> np.ndarray:
    """Take-off positions (n, 2) [m, world frame]."""
    if n < 1:
        raise ValueError(f"need at least one vehicle, got {n}")
    if layout is Layout.PAPER:
        # A deliberately disadvantageous start: a tight two-row block (0.45 m pitch)
        # beside the target, so that vehicles stand radially behind one another and
        # the first circle makes them pass each other.
        cols = math.ceil(n / 2)
        pitch = 0.45
        block = [(0.3 + pitch * (k // 2 - (cols - 1) / 2), 0.1 + pitch * (k % 2)) for k in range(n)]
        return np.array(block, dtype=float)
    if layout is Layout.GRID:
        side = math.ceil(math.sqrt(n))
        pitch = 1.0
        off = pitch * (side - 1) / 2
        return np.array(
            [(pitch * (k % side) - off, pitch * (k // side) - off) for k in range(n)], dtype=float
        )
    return np.array(_random_positions(n, random.Random(seed)), dtype=float)


RANDOM_SEPARATION = 0.4
"""The least distance between two take-off positions of the random layout [m]."""


def _random_positions(n: int, rng: random.Random) -> list[tuple[float, float]]:
    """n points drawn uniformly in a square of side max(3, sqrt(n)) m, each kept if it is
    at least ``RANDOM_SEPARATION`` from every point kept before it.

    The points kept are filed in square cells a little wider than the separation: a point
    closer than that to the new one is less than a cell away along each axis, so it lies
    in one of the 3 x 3 cells around the new one's.  Only those are checked, which keeps
    the same points as checking all (N = 1,024: about 0.01 s instead of 0.1 s)."""
    half = max(1.5, 0.5 * math.sqrt(n))
    cell = 1.25 * RANDOM_SEPARATION
    cells: dict[tuple[int, int], list[tuple[float, float]]] = {}
    pts: list[tuple[float, float]] = []
    while len(pts) < n:
        p = (rng.uniform(-half, half), rng.uniform(-half, half))
        cx, cy = math.floor(p[0] / cell), math.floor(p[1] / cell)
        near = (q for dx in (-1, 0, 1) for dy in (-1, 0, 1) for q in cells.get((cx + dx, cy + dy), ()))
        if all(math.dist(p, q) >= RANDOM_SEPARATION for q in near):
            pts.append(p)
            cells.setdefault((cx, cy), []).append(p)
    return pts
