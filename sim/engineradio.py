"""The radio and the wind inside the compiled engine (sim/engine.py): delivery of the
states sent a latency ago over the links of the moment (range in the X-Y plane, loss
per delivery, core/radio.py's link model), the neighbour table each robot's pair terms
run over (a Verlet list, as sim/neighbours.py describes it), and the gusts: each
vehicle is struck at random, a Poisson process, each gust a 1 - cos pulse of
acceleration in a random horizontal direction.  Plain functions over arrays, compiled
into the engine's loops.

The random draws are made in a fixed order from one ``numpy.random.Generator`` (numba
draws from its bit generator), so that the serial and the parallel loop, and the loops
compiled and interpreted, fly alike: per delivery one
uniform for every ordered pair of every run, all pairs whether in range or not, so
that a flight does not depend on the table; per physics step one per vehicle, then the
new gusts' lengths and directions.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from uavswarm.core.radio import in_range
from uavswarm.sim.kernels import jitable

Array = NDArray[np.float64]
Ints = NDArray[np.int64]

# The columns of the gusts' state ``gust`` (runs * N, GUST).
G_LEFT, G_LEN, G_DIR_X, G_DIR_Y = 0, 1, 2, 3
"""Time left of the vehicle's gust [s] (<= 0: none), its length [s], its direction."""
GUST = 4


@jitable
def deliver_run(
    r: int,
    lo: int,
    hi: int,
    now: float,
    slot: int,
    xy: Array,
    heard: Ints,
    heard_t: Array,
    cols: Ints,
    counts: Ints,
    rho_comm2: float,
    loss: float,
    draws: Array,
) -> None:
    """The states in the ring's ``slot`` heard at ``now`` [s] by robots lo <= i < hi of run
    ``r`` over the links of the X-Y positions ``xy`` (runs * N, 2) [m]: pairs of its table
    within rho_comm (squared: ``rho_comm2`` [m^2]) whose draw, when ``loss`` > 0, is not
    below it.  A receiver keeps the slot (``heard``), not a copy: the ring is deep enough
    that a state is overwritten only once it is too old to be used.  Each receiver
    writes only its own rows of ``heard`` and ``heard_t``, and its draws were made
    before, in order, so blocks of receivers can be served at once."""
    n = heard.shape[1]
    for i in range(lo, hi):
        q = r * n + i
        for s in range(counts[r, i]):
            j = cols[r, i, s]
            p = r * n + j
            heard_now = loss <= 0.0 or draws[q * n + j] >= loss
            if heard_now and in_range(xy[q, 0], xy[q, 1], xy[p, 0], xy[p, 1], rho_comm2):
                heard[r, i, s] = slot
                heard_t[r, i, s] = now


@jitable
def all_pairs(r: int, cols: Ints, counts: Ints) -> None:
    """Run ``r``'s table holding every other robot, in id order (small swarms)."""
    n = cols.shape[1]
    for i in range(n):
        c = 0
        for j in range(n):
            if j != i:
                cols[r, i, c] = j
                c += 1
        counts[r, i] = c


@jitable
def build_table(
    r: int,
    now: float,
    pos: Array,
    heard: Ints,
    heard_t: Array,
    cols: Ints,
    counts: Ints,
    built_xy: Array,
    reach2: float,
    timeout: float,
    spare_k: Ints,
    spare_t: Array,
) -> None:
    """Run ``r``'s table from its X-Y positions: each robot's robots within the reach
    (squared ``reach2`` [m^2]: rho_comm plus the skin) or heard within ``timeout`` [s], in
    id order, so that sums over the slots add in the order of the sums over all robots.

    What each robot heard is kept per slot (``heard``, ``heard_t`` [r, i, slot]: read in
    order, in a few cache lines), so it moves with the slots; ``spare_k``, ``spare_t``
    (runs, N) are scratch, ``spare_t`` -inf throughout between calls.  A robot outside
    the old table cannot have been heard, so what it heard of the others is all in its
    old slots."""
    n = cols.shape[1]
    for i in range(n):
        q = r * n + i
        built_xy[r, i, 0], built_xy[r, i, 1] = pos[q, 0], pos[q, 1]
    for i in range(n):
        q = r * n + i
        for s in range(counts[r, i]):
            spare_k[r, cols[r, i, s]] = heard[r, i, s]
            spare_t[r, cols[r, i, s]] = heard_t[r, i, s]
        c = 0
        for j in range(n):
            if j == i:
                continue
            p = r * n + j
            dx, dy = pos[q, 0] - pos[p, 0], pos[q, 1] - pos[p, 1]
            if dx * dx + dy * dy < reach2 or now - spare_t[r, j] <= timeout:
                cols[r, i, c] = j
                heard[r, i, c] = spare_k[r, j]
                heard_t[r, i, c] = spare_t[r, j]
                c += 1
            spare_t[r, j] = -math.inf
        counts[r, i] = c


@jitable
def table_stale(r: int, pos: Array, built_xy: Array, moved2: float) -> bool:
    """Whether some vehicle of run ``r`` moved more than sqrt(``moved2``) [m] in X-Y since
    its table was built."""
    n = built_xy.shape[1]
    for i in range(n):
        q = r * n + i
        dx, dy = pos[q, 0] - built_xy[r, i, 0], pos[q, 1] - built_xy[r, i, 1]
        if dx * dx + dy * dy > moved2:
            return True
    return False


@jitable
def draw_losses(rng: np.random.Generator, draws: Array) -> None:
    """One uniform draw per ordered pair of every run, in (run, receiver, sender) order."""
    for q in range(draws.shape[0]):
        draws[q] = rng.random()


@jitable
def gust_steps(
    rng: np.random.Generator,
    gust: Array,
    winds: Array,
    rate: float,
    accel: float,
    shortest: float,
    longest: float,
    h: float,
) -> None:
    """The gust accelerations [m/s^2] of the next ``winds.shape[0]`` physics steps of h [s],
    into ``winds`` (steps, vehicles, 3): each vehicle is struck at ``rate`` gusts per second
    (Poisson), each a 1 - cos pulse of peak ``accel`` in a random horizontal direction
    lasting a uniform time in [``shortest``, ``longest``] [s]."""
    count = gust.shape[0]
    starts = np.empty(count, dtype=np.bool_)
    for k in range(winds.shape[0]):
        for v in range(count):
            starts[v] = rng.random() < rate * h and gust[v, G_LEFT] <= 0.0
        for v in range(count):
            if starts[v]:
                gust[v, G_LEN] = rng.uniform(shortest, longest)
                gust[v, G_LEFT] = gust[v, G_LEN]
        for v in range(count):
            if starts[v]:
                ang = rng.uniform(0.0, 2.0 * math.pi)
                gust[v, G_DIR_X], gust[v, G_DIR_Y] = math.cos(ang), math.sin(ang)
        for v in range(count):
            amp = 0.0
            if gust[v, G_LEFT] > 0.0:
                frac = 1.0 - gust[v, G_LEFT] / gust[v, G_LEN]
                amp = 0.5 * accel * (1.0 - math.cos(2.0 * math.pi * frac))
            winds[k, v, 0] = gust[v, G_DIR_X] * amp
            winds[k, v, 1] = gust[v, G_DIR_Y] * amp
            winds[k, v, 2] = 0.0
            gust[v, G_LEFT] -= h
