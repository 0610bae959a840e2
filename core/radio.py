"""The radio medium model: who hears whom, with loss and latency.

Pure code.  A link exists between two up radios whose vehicles are closer than
rho_comm, measured in the X-Y plane as in the paper (Section VI-A); each
delivery may be lost with probability ``loss`` and is delayed by ``latency``.
The random generator is passed in, so runs are reproducible.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from uavswarm.core.constants import RHO_COMM
from uavswarm.core.jit import compiled


@dataclass(frozen=True, slots=True)
class RadioParams:
    rho_comm: float = RHO_COMM
    """Communication range, 2-D distance [m]."""
    loss: float = 0.0
    """Probability that one delivery is lost [-]."""
    latency: float = 0.0
    """Delay added to every delivery [s]."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rho_comm) and self.rho_comm > 0.0):
            raise ValueError(f"rho_comm must be positive, got {self.rho_comm}")
        if not 0.0 <= self.loss < 1.0:
            raise ValueError(f"radio loss must be in [0, 1), got {self.loss}")
        if not (math.isfinite(self.latency) and 0.0 <= self.latency <= 10.0):
            raise ValueError(f"radio latency must be in [0, 10] s, got {self.latency}")


@compiled
def in_range(ax: float, ay: float, bx: float, by: float, rho_comm2: float) -> bool:
    """The range rule: radios at (ax, ay) and (bx, by) [m] are within rho_comm of each
    other in the X-Y plane (``rho_comm2``: rho_comm squared [m^2])."""
    dx, dy = ax - bx, ay - by
    return dx * dx + dy * dy < rho_comm2


@compiled
def link_lists(
    pos: NDArray[np.float64], up: NDArray[np.bool_], rho_comm2: float, linked: NDArray[np.int64]
) -> None:
    """Who hears whom in a fleet: ``linked[i, 0]`` the number of radios that radio i
    hears, ``linked[i, 1:1 + count]`` their indices in ascending order; for radios both
    up and ``in_range``, i != j.  ``pos`` (n, >= 2) [m], ``up`` (n,), ``linked`` (n, n + 1)."""
    n = pos.shape[0]
    for i in range(n):
        linked[i, 0] = 0
    for i in range(n):
        if not up[i]:
            continue
        for j in range(i + 1, n):
            if up[j] and in_range(pos[i, 0], pos[i, 1], pos[j, 0], pos[j, 1], rho_comm2):
                linked[i, 0] += 1
                linked[i, linked[i, 0]] = j
                linked[j, 0] += 1
                linked[j, linked[j, 0]] = i


def link_matrix(
    positions_xy: NDArray[np.float64], up: NDArray[np.bool_], rho_comm: float
) -> NDArray[np.bool_]:
    """links[i, j]: radios i and j are both up and within rho_comm (2-D), i != j."""
    n = positions_xy.shape[0]
    linked = np.empty((n, n + 1), dtype=np.int64)
    link_lists(np.ascontiguousarray(positions_xy, dtype=np.float64), np.asarray(up, dtype=np.bool_),
               rho_comm * rho_comm, linked)  # fmt: skip
    links = np.zeros((n, n), dtype=np.bool_)
    for i in range(n):
        links[i, linked[i, 1 : 1 + linked[i, 0]]] = True
    return links


def delivered(params: RadioParams, rng: random.Random) -> bool:
    """Whether one delivery survives the loss probability."""
    return params.loss == 0.0 or rng.random() >= params.loss
