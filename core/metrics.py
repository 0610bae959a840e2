"""How far a set of positions is from the evenly spaced formation (Objectives 2 and 3).

Pure code.  Adjacent robots are found geometrically from the positions: by angle
about the target for the circle (N pairs, cyclic), by the coordinate along the
line for the line (N - 1 pairs), and by angle about the target measured from the
sector's axis for the sector (N - 1 pairs).  Distances are 2-D [m].
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

from uavswarm.core.formation import Formation, Shape, expected_spacing, wrap

XY = tuple[float, float]


def formation_order(formation: Formation, positions: Sequence[XY]) -> list[int]:
    """Indices of ``positions`` in formation order."""
    tx, ty = formation.target
    if formation.shape is Shape.LINE:
        ux, uy = math.cos(formation.alpha), math.sin(formation.alpha)
        key = [(p[0] - tx) * ux + (p[1] - ty) * uy for p in positions]
    else:
        # The sector of eq. (17) is centred on the x-axis direction about the target.
        key = [wrap(math.atan2(p[1] - ty, p[0] - tx)) for p in positions]
    return sorted(range(len(positions)), key=lambda i: key[i])


def adjacent_distances(formation: Formation, positions: Sequence[XY]) -> list[float]:
    """Distances between adjacent robots, in formation order [m]."""
    n = len(positions)
    if n < 2:
        return []
    order = formation_order(formation, positions)
    pairs = list(itertools.pairwise(order))
    if formation.shape is Shape.CIRCLE and n > 2:
        pairs.append((order[-1], order[0]))
    return [math.dist(positions[i], positions[j]) for i, j in pairs]


@dataclass(frozen=True, slots=True)
class Spacing:
    expected: float
    """lambda [m]."""
    distances: tuple[float, ...]
    """Adjacent distances in formation order [m]."""

    @property
    def max_error(self) -> float:
        """max |d - lambda| / lambda [-]."""
        return max(abs(d - self.expected) for d in self.distances) / self.expected

    @property
    def spread(self) -> float:
        """(max d - min d) / lambda [-]."""
        return (max(self.distances) - min(self.distances)) / self.expected


def spacing(formation: Formation, positions: Sequence[XY]) -> Spacing:
    n = len(positions)
    return Spacing(
        expected=expected_spacing(formation, n), distances=tuple(adjacent_distances(formation, positions))
    )


def min_pairwise_distance(positions: Sequence[tuple[float, ...]]) -> float:
    """Smallest distance between any two positions (3-D if given 3-D) [m]."""
    best = math.inf
    for i in range(len(positions)):
        for j in range(i + 1, len(positions)):
            best = min(best, math.dist(positions[i], positions[j]))
    return best


SETTLE_WINDOW = 2.0
"""How long an error must have held within its band at the end of a phase for the phase
to count as settled [s] (``settling_time``)."""
TIME_SLACK = 1e-9
"""Rounding of sample times, multiples of a control period [s]: an error that has held
within its band for exactly the window counts as settled."""


def settling_time(
    times: Sequence[float],
    errors: Sequence[float],
    tolerance: float,
    start: float,
    end: float | None = None,
    hold: float = SETTLE_WINDOW,
) -> float | None:
    """Time after ``start`` [s] of the first sample from which ``errors`` stays <= ``tolerance``
    to the end, or None; None too unless that sample is ``hold`` seconds or more before
    ``end`` (the phase's end; the last sample's time when None): an error that came
    within its band later, at the last samples or back after a late excursion, has not
    been seen to settle.  Samples before ``start`` are not looked at."""
    settled: float | None = None
    for t, e in zip(times, errors, strict=True):
        if t < start:
            continue
        if e <= tolerance:
            if settled is None:
                settled = t
        else:
            settled = None
    if settled is None:
        return None
    last = end if end is not None else max(times)
    return settled - start if last - settled >= hold - TIME_SLACK else None
