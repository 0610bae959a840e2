"""The compiled engine's loops (sim/engine.py): the flight of every run over the ticks of
one formation, and the start phases.  Three loops fly the same ticks (sim/enginetick.py):

- ``fly``, serial: each run in turn, on one core;
- ``fly_parallel``, the runs spread over the cores: each run in its own thread, for
  batches of many runs;
- ``fly_robots``, each run's robots spread over the cores: each tick the robots' part
  runs over blocks of the run's robots at once, one block per thread, each with a
  scratch row of its own; the world's part (the table, the meter) after it, serially.
  For one large flight, or a few.

In all three the random draws, shared by the runs, are made before the ticks that use
them, in tick order, so that the three fly alike, bit for bit.

The loops are made per law kernel (``loops``): a law from outside offers its rate as a
kernel (core/lawapi.py ``LawKernel``), which the loops call, so that numba compiles
the kernel into them; the built-in laws' loops take ``no_rate``.  Each law's loops are
cached on disk under a name of their own (``compiled_loops``).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any, NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from uavswarm.core.formation import wrap
from uavswarm.core.jit import compiled
from uavswarm.core.lawapi import RateKernel
from uavswarm.core.lawkernels import initial_phase_xy, separated_start_of
from uavswarm.core.radio import in_range
from uavswarm.sim.enginecontrol import PHASE
from uavswarm.sim.engineradio import all_pairs, build_table
from uavswarm.sim.enginetick import draws, robots_tick, run_chunk, world_tick

Array = NDArray[np.float64]

Loop = Callable[[int, int, int, int, int, NDArray[np.int64], int, Any], None]
"""``fly``'s signature: k0, k1, s0, s1, window_ticks, samples, chunk, the world."""


class Loops(NamedTuple):
    """The three loops that fly one law (see the module's docstring)."""

    serial: Loop
    runs: Loop
    robots: Loop


def robot_blocks(n: int) -> int:
    """How many blocks ``fly_robots`` splits a run of N = ``n`` robots into: one per thread."""
    return max(1, min(n, numba.get_num_threads()))


def loops(rate_fn: RateKernel) -> Loops:
    """The serial, the run-parallel and the robot-parallel loop (plain Python) that call
    ``rate_fn``, a law's kernel.

    numba hands a parallel loop's variables to its threads one by one and cannot hand
    them a tuple of arrays or of tuples: the parallel loops take ``w`` apart and put it
    together again inside the loop.
    """

    def _fly(
        k0: int, k1: int, s0: int, s1: int, window_ticks: int, samples: NDArray[np.int64], chunk: int, w: Any
    ) -> None:
        """Ticks s0 <= k < s1 of the formation of ticks k0 <= k < k1, of every run, serially:
        ``chunk`` ticks at a time, their draws first (``w``'s buffers hold ``chunk`` ticks).
        A formation is flown in slices of its ticks, a call each (sim/enginelaw.py
        ``fly_phase``): the draws are made tick by tick, so the same however sliced."""
        runs = w[7].shape[0]
        for c0 in range(s0, s1, chunk):
            c1 = min(s1, c0 + chunk)
            draws(c0, c1, w)
            for r in range(runs):
                run_chunk(r, c0, c1, k0, k1, window_ticks, samples, w, rate_fn)

    def _fly_parallel(
        k0: int, k1: int, s0: int, s1: int, window_ticks: int, samples: NDArray[np.int64], chunk: int, w: Any
    ) -> None:
        """``fly`` with the runs spread over the cores, each flying the chunk's ticks in its thread."""
        (tick, substeps, h, sparse, moved2, reach2, fleet, ctl, u, radio, table, scratch, wind, law, form,
         ctl_p, rep, gains, meter) = w  # fmt: skip
        pos, vel, euler, rates, params = fleet
        heard, heard_t, pub, delay, rho_comm2, loss, timeout, link_xy = radio
        cols, counts, built_xy, spare_k, spare_t = table
        sc0, sc1, sc2, sc3, sc4, sc5, sc6 = scratch
        winds, losses = wind[3], wind[4]
        law_of, law_params = law
        (lam, rho_c, rho_comm, run_min, phase_min, violated, pos_sum, errors, final, mean, record, rec_pos,
         rec_ref, rec_phase, shape, alpha, tx, ty) = meter  # fmt: skip
        runs = ctl.shape[0]
        for c0 in range(s0, s1, chunk):
            c1 = min(s1, c0 + chunk)
            draws(c0, c1, w)
            for r in numba.prange(runs):
                world = (
                    tick, substeps, h, sparse, moved2, reach2, (pos, vel, euler, rates, params), ctl, u,
                    (heard, heard_t, pub, delay, rho_comm2, loss, timeout, link_xy),
                    (cols, counts, built_xy, spare_k, spare_t),
                    (sc0, sc1, sc2, sc3, sc4, sc5, sc6), (0, False, winds, winds, losses),
                    (law_of, law_params), form, ctl_p, rep, gains,
                    (lam, rho_c, rho_comm, run_min, phase_min, violated, pos_sum, errors, final, mean, record,
                     rec_pos, rec_ref, rec_phase, shape, alpha, tx, ty),
                )  # fmt: skip
                run_chunk(r, c0, c1, k0, k1, window_ticks, samples, world, rate_fn)

    def _fly_robots(
        k0: int, k1: int, s0: int, s1: int, window_ticks: int, samples: NDArray[np.int64], chunk: int, w: Any
    ) -> None:
        """``fly`` with each run's robots spread over the cores: per tick, the robots' part
        over the blocks at once, then the world's part.  The blocks are as many as ``w``'s
        scratch rows, block b using row b; block b holds the robots b N / blocks <= i <
        (b + 1) N / blocks."""
        (tick, substeps, h, sparse, moved2, reach2, fleet, ctl, u, radio, table, scratch, wind, law, form,
         ctl_p, rep, gains, meter) = w  # fmt: skip
        pos, vel, euler, rates, params = fleet
        heard, heard_t, pub, delay, rho_comm2, loss, timeout, link_xy = radio
        cols, counts, built_xy, spare_k, spare_t = table
        sc0, sc1, sc2, sc3, sc4, sc5, sc6 = scratch
        winds, losses = wind[3], wind[4]
        law_of, law_params = law
        (lam, rho_c, rho_comm, run_min, phase_min, violated, pos_sum, errors, final, mean, record, rec_pos,
         rec_ref, rec_phase, shape, alpha, tx, ty) = meter  # fmt: skip
        runs, n, blocks = ctl.shape[0], ctl.shape[1], sc0.shape[0]
        for c0 in range(s0, s1, chunk):
            c1 = min(s1, c0 + chunk)
            draws(c0, c1, w)
            for r in range(runs):
                for k in range(c0, c1):
                    for b in numba.prange(blocks):
                        world = (
                            tick, substeps, h, sparse, moved2, reach2, (pos, vel, euler, rates, params),
                            ctl, u,
                            (heard, heard_t, pub, delay, rho_comm2, loss, timeout, link_xy),
                            (cols, counts, built_xy, spare_k, spare_t),
                            (sc0, sc1, sc2, sc3, sc4, sc5, sc6), (0, False, winds, winds, losses),
                            (law_of, law_params), form, ctl_p, rep, gains,
                            (lam, rho_c, rho_comm, run_min, phase_min, violated, pos_sum, errors, final, mean,
                             record, rec_pos, rec_ref, rec_phase, shape, alpha, tx, ty),
                        )  # fmt: skip
                        lo, hi = b * n // blocks, (b + 1) * n // blocks
                        robots_tick(r, lo, hi, b, k, k0, k1, window_ticks, samples, world, c0, rate_fn)
                    world_tick(r, k, k0, k1, window_ticks, samples, w, c0, rate_fn)

    return Loops(_fly, _fly_parallel, _fly_robots)


_COMPILED: dict[str, Loops] = {}


def compiled_loops(rate_fn: RateKernel, name: str) -> Loops:
    """``loops(rate_fn)`` compiled, once per process; numba caches them on disk under ``name``
    (letters, digits and _ kept), which must change when ``rate_fn``'s source does."""
    if name not in _COMPILED:
        made = loops(rate_fn)
        tag = re.sub(r"[^A-Za-z0-9_]", "_", name)
        made.serial.__qualname__ = f"fly_{tag}"
        made.runs.__qualname__ = f"fly_parallel_{tag}"
        made.robots.__qualname__ = f"fly_robots_{tag}"
        _COMPILED[name] = Loops(
            compiled(made.serial), compiled(made.runs, parallel=True), compiled(made.robots, parallel=True)
        )
    return _COMPILED[name]


def _setup(
    pos: Array,
    sparse: bool,
    heard: NDArray[np.int64],
    heard_t: Array,
    table: tuple[NDArray[np.int64], NDArray[np.int64], Array, NDArray[np.int64], Array],
    reach2: float,
    timeout: float,
) -> None:
    """Every run's table at the start: every pair for small swarms, else built."""
    cols, counts, built_xy, spare_k, spare_t = table
    for r in range(cols.shape[0]):
        if sparse:
            build_table(
                r, 0.0, pos, heard, heard_t, cols, counts, built_xy, reach2, timeout, spare_k, spare_t
            )
        else:
            all_pairs(r, cols, counts)


setup_tables = compiled(_setup)


def _start_phases(
    pos: Array,
    ctl: Array,
    rho_comm2: float,
    unrolled: bool,
    shape: int,
    radius: float,
    alpha: float,
    tx: float,
    ty: float,
    fixed: float,
    has_fixed: bool,
) -> None:
    """Each robot's phase when the first formation starts, all hovering (``PhaseLaw.start_phase``
    among the robots in range, as AgentController picks it), into ``ctl[..., PHASE]``."""
    runs, n = ctl.shape[0], ctl.shape[1]
    own = np.empty(n)
    ids = np.empty(n)
    peers = np.empty(n)
    for r in range(runs):
        for i in range(n):
            q = r * n + i
            own[i] = initial_phase_xy(unrolled, shape, radius, alpha, tx, ty, pos[q, 0], pos[q, 1], fixed)
        for i in range(n):
            q = r * n + i
            c = 0
            for j in range(n):
                p = r * n + j
                if j != i and in_range(pos[q, 0], pos[q, 1], pos[p, 0], pos[p, 1], rho_comm2):
                    ids[c], peers[c] = j + 1.0, own[j]
                    c += 1
            phase = own[i]
            if unrolled:
                phase = separated_start_of(i + 1.0, own[i], ids, peers, c, fixed, has_fixed)
            ctl[r, i, PHASE] = wrap(phase)


start_phases = compiled(_start_phases)
