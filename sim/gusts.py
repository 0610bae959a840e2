"""Wind gusts on the simulated fleet (sim/batchsim.py): each vehicle is struck by gusts
at random, a Poisson process, each a 1 - cos pulse of acceleration in a random
horizontal direction. Pure code, the random generator passed in.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from uavswarm.sim.batchsim import Disturbance

Array = NDArray[np.float64]


class Gusts:
    """The gusts of ``disturbance`` on ``count`` vehicles, one physics step of ``h`` [s] per call."""

    def __init__(self, disturbance: Disturbance, count: int, h: float, rng: np.random.Generator) -> None:
        self._dist = disturbance
        self._count = count
        self._h = h
        self._rng = rng
        self._gust = np.zeros((count, 3))
        self._left = np.zeros(count)
        """Time left of each vehicle's gust [s]; <= 0: none."""
        self._len = np.ones(count)
        """Length of each vehicle's gust [s]."""
        self._dir = np.zeros((count, 3))

    def __call__(self) -> Array:
        """This physics step's gust accelerations (count, 3) [m/s^2]."""
        dist, rng, h = self._dist, self._rng, self._h
        gust_left, gust_len, gust_dir = self._left, self._len, self._dir
        start = (gust_left <= 0.0) & (rng.random(self._count) < dist.gust_rate * h)
        if start.any():
            c = int(start.sum())
            gust_len[start] = rng.uniform(*dist.gust_duration, size=c)
            gust_left[start] = gust_len[start]
            ang = rng.uniform(0.0, 2.0 * math.pi, size=c)
            gust_dir[start] = np.stack([np.cos(ang), np.sin(ang), np.zeros(c)], axis=-1)
        active = gust_left > 0.0
        frac = np.where(active, 1.0 - gust_left / gust_len, 0.0)
        amp = np.where(active, 0.5 * dist.gust_accel * (1.0 - np.cos(2.0 * math.pi * frac)), 0.0)
        np.multiply(gust_dir, amp[:, None], out=self._gust)
        np.subtract(gust_left, h, out=gust_left)
        return self._gust

    def over(self, steps: int) -> Array:
        """The gust accelerations of the next ``steps`` physics steps (steps, count, 3) [m/s^2]."""
        return np.stack([self().copy() for _ in range(steps)])
