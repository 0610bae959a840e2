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


def link_matrix(
    positions_xy: NDArray[np.float64], up: NDArray[np.bool_], rho_comm: float
) -> NDArray[np.bool_]:
    """links[i, j]: radios i and j are both up and within rho_comm (2-D), i != j."""
    diff = positions_xy[:, None, :] - positions_xy[None, :, :]
    dist2 = np.einsum("ijk,ijk->ij", diff, diff)
    links = (dist2 < rho_comm * rho_comm) & up[:, None] & up[None, :]
    np.fill_diagonal(links, False)
    return np.asarray(links, dtype=np.bool_)


def delivered(params: RadioParams, rng: random.Random) -> bool:
    """Whether one delivery survives the loss probability."""
    return params.loss == 0.0 or rng.random() >= params.loss
