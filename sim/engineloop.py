"""The compiled engine's loops (sim/engine.py): the flight of every run over the ticks of
one formation, serial (``fly``) or with the runs spread over the cores (``fly_parallel``:
the same tick, each run in its own thread; the random draws, shared by the runs, are
made before them, in tick order), and the start phases.

The loops are made per law kernel (``loops``): a law from outside offers its rate as a
kernel (core/lawapi.py ``LawKernel``), which the loops call, so that numba compiles
the kernel into them; the built-in laws' loops take ``no_rate``.  Each law's loops are
cached on disk under a name of their own (``compiled_loops``).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from uavswarm.core.dynamics import advance_fleet
from uavswarm.core.formation import wrap
from uavswarm.core.jit import compiled
from uavswarm.core.lawapi import RateKernel
from uavswarm.core.lawkernels import initial_phase_xy, separated_start_of
from uavswarm.sim.enginecontrol import PHASE, REF_X, control_run, publish_run
from uavswarm.sim.enginemeter import adjacent_run, closest_run, mark_violations, sample_error
from uavswarm.sim.engineradio import (
    all_pairs,
    build_table,
    deliver_run,
    draw_losses,
    gust_steps,
    table_stale,
)
from uavswarm.sim.kernels import jitable

Array = NDArray[np.float64]


@jitable
def _run_tick(
    r: int,
    k: int,
    now: float,
    dt: float,
    count: int,
    last: bool,
    window: bool,
    sidx: int,
    w: Any,
    draws: Array,
    winds: Array,
    rate_fn: RateKernel,
) -> None:
    """Tick ``k`` of run ``r``: its agents' control, the radio, the vehicles, the table, the meter.

    ``w`` is the engine's world (``fly``'s argument): every array and parameter; ``draws``
    and ``winds`` this tick's loss draws and gusts; ``rate_fn`` the law's kernel.  Long, for
    a reason: the tick's parts in the order the agents and the world take them, which
    is easier to check in one place."""
    (
        tick,
        substeps,
        h,
        sparse,
        moved2,
        reach2,
        fleet,
        ctl,
        u,
        radio,
        table,
        scratch,
        _wind,
        law,
        form,
        ctl_p,
        rep,
        gains,
        meter,
    ) = w
    pos, vel, euler, rates, params = fleet
    heard, heard_t, pub, delay, rho_comm2, loss, timeout = radio
    cols, counts, built_xy, spare_k, spare_t = table
    n = ctl.shape[1]
    control_run(
        r,
        now,
        dt,
        pos,
        vel,
        ctl,
        u,
        heard,
        heard_t,
        pub,
        cols,
        counts,
        scratch,
        law,
        form,
        ctl_p,
        rep,
        gains,
        timeout,
        tick,
        rate_fn,
    )
    # Publish this tick's states; deliver those sent ``delay`` ticks ago over today's links.
    ring = pub.shape[0]
    publish_run(r, k % ring, now, pos, vel, ctl, pub)
    if k >= delay:
        deliver_run(r, now, (k - delay) % ring, pos, heard, heard_t, cols, counts, rho_comm2, loss, draws)
    a, b = r * n, r * n + n
    advance_fleet(pos[a:b], vel[a:b], euler[a:b], rates[a:b], u[a:b], params, h, substeps, winds[:, a:b, :])
    if sparse and table_stale(r, pos, built_xy, moved2):
        build_table(r, now, pos, heard, heard_t, cols, counts, built_xy, reach2, timeout, spare_k, spare_t)
    # Measured on the true positions after the physics step.
    (
        lam,
        rho_c,
        rho_comm,
        run_min,
        phase_min,
        violated,
        pos_sum,
        errors,
        final,
        mean,
        record,
        rec_pos,
        rec_ref,
        rec_phase,
        shape,
        alpha,
        tx,
        ty,
    ) = meter
    closest = closest_run(r, pos, cols, counts, sparse, rho_comm)
    run_min[r] = min(run_min[r], closest)
    phase_min[r] = min(phase_min[r], closest)
    if closest < rho_c:
        mark_violations(r, pos, cols, counts, rho_c * rho_c, violated)
    if window:
        for i in range(n):
            for c in range(3):
                pos_sum[r, i, c] += pos[a + i, c]
    if last:
        avg = np.empty((n, 2))
        for i in range(n):
            avg[i, 0], avg[i, 1] = pos_sum[r, i, 0] / max(1, count), pos_sum[r, i, 1] / max(1, count)
        adjacent_run(avg, shape, alpha, tx, ty, mean[r])
        pos_sum[r, :, :] = 0.0
    if sidx >= 0:
        adj = np.empty(final.shape[1])
        adjacent_run(pos[a:b, 0:2], shape, alpha, tx, ty, adj)
        errors[r, sidx] = sample_error(adj, lam)
        if last:
            final[r, :] = adj
        if record:
            rec_pos[sidx, r, :, :] = pos[a:b, :]
            for i in range(n):
                rec_ref[sidx, r, i, 0], rec_ref[sidx, r, i, 1] = ctl[r, i, REF_X], ctl[r, i, REF_X + 1]
                rec_phase[sidx, r, i] = ctl[r, i, PHASE]


@jitable
def _draws(c0: int, c1: int, w: Any) -> None:
    """The random draws of ticks c0 <= k < c1, shared by the runs, in tick order: each tick
    the losses of its delivery, then its gusts."""
    radio, wind = w[9], w[12]
    rng, gusty, gust, winds, draws, g_rate, g_accel, g_short, g_long = wind
    for k in range(c0, c1):
        if k >= radio[3] and radio[5] > 0.0:
            draw_losses(rng, draws[k - c0])
        if gusty:
            gust_steps(rng, gust, winds[k - c0], g_rate, g_accel, g_short, g_long, w[2])


@jitable
def _run_chunk(
    r: int,
    c0: int,
    c1: int,
    k0: int,
    end: int,
    window_ticks: int,
    samples: NDArray[np.int64],
    w: Any,
    rate_fn: RateKernel,
) -> None:
    """Ticks c0 <= k < c1 of run ``r`` in the formation of ticks k0 <= k < ``end``; its last
    ``window_ticks`` are averaged."""
    tick, winds, draws = w[0], w[12][3], w[12][4]
    for k in range(c0, c1):
        last = k + 1 == end
        window = k + 1 > end - window_ticks
        count = k + 1 - max(k0, end - window_ticks)
        _run_tick(r, k, k * tick, tick if k > 0 else 0.0, count, last, window, samples[k - k0], w,
                  draws[k - c0], winds[k - c0], rate_fn)  # fmt: skip


Loop = Callable[[int, int, int, NDArray[np.int64], int, Any], None]
"""``fly``'s signature: k0, k1, window_ticks, samples, chunk, the world."""


def loops(rate_fn: RateKernel) -> tuple[Loop, Loop]:
    """The serial and the parallel loop (plain Python) that call ``rate_fn``, a law's kernel."""

    def _fly(k0: int, k1: int, window_ticks: int, samples: NDArray[np.int64], chunk: int, w: Any) -> None:
        """Ticks k0 <= k < k1, one formation, of every run, serially: ``chunk`` ticks at a time,
        their draws first (``w``'s buffers hold ``chunk`` ticks)."""
        runs = w[7].shape[0]
        for c0 in range(k0, k1, chunk):
            c1 = min(k1, c0 + chunk)
            _draws(c0, c1, w)
            for r in range(runs):
                _run_chunk(r, c0, c1, k0, k1, window_ticks, samples, w, rate_fn)

    def _fly_parallel(
        k0: int, k1: int, window_ticks: int, samples: NDArray[np.int64], chunk: int, w: Any
    ) -> None:
        """``fly`` with the runs spread over the cores, each flying the chunk's ticks in its thread.

        numba hands a parallel loop's variables to its threads one by one and cannot hand
        them a tuple of arrays or of tuples: ``w`` is taken apart here and put together
        again in the loop.
        """
        (tick, substeps, h, sparse, moved2, reach2, fleet, ctl, u, radio, table, scratch, wind, law, form,
         ctl_p, rep, gains, meter) = w  # fmt: skip
        pos, vel, euler, rates, params = fleet
        heard, heard_t, pub, delay, rho_comm2, loss, timeout = radio
        cols, counts, built_xy, spare_k, spare_t = table
        sc0, sc1, sc2, sc3, sc4, sc5, sc6 = scratch
        winds, draws = wind[3], wind[4]
        law_of, law_params = law
        (lam, rho_c, rho_comm, run_min, phase_min, violated, pos_sum, errors, final, mean, record, rec_pos,
         rec_ref, rec_phase, shape, alpha, tx, ty) = meter  # fmt: skip
        runs = ctl.shape[0]
        for c0 in range(k0, k1, chunk):
            c1 = min(k1, c0 + chunk)
            _draws(c0, c1, w)
            for r in numba.prange(runs):
                world = (
                    tick, substeps, h, sparse, moved2, reach2, (pos, vel, euler, rates, params), ctl, u,
                    (heard, heard_t, pub, delay, rho_comm2, loss, timeout),
                    (cols, counts, built_xy, spare_k, spare_t),
                    (sc0, sc1, sc2, sc3, sc4, sc5, sc6), (0, False, winds, winds, draws),
                    (law_of, law_params), form, ctl_p, rep, gains,
                    (lam, rho_c, rho_comm, run_min, phase_min, violated, pos_sum, errors, final, mean, record,
                     rec_pos, rec_ref, rec_phase, shape, alpha, tx, ty),
                )  # fmt: skip
                _run_chunk(r, c0, c1, k0, k1, window_ticks, samples, world, rate_fn)

    return _fly, _fly_parallel


_COMPILED: dict[str, tuple[Loop, Loop]] = {}


def compiled_loops(rate_fn: RateKernel, name: str) -> tuple[Loop, Loop]:
    """``loops(rate_fn)`` compiled, once per process; numba caches them on disk under ``name``
    (letters, digits and _ kept), which must change when ``rate_fn``'s source does."""
    if name not in _COMPILED:
        serial, parallel = loops(rate_fn)
        tag = re.sub(r"[^A-Za-z0-9_]", "_", name)
        serial.__qualname__, parallel.__qualname__ = f"fly_{tag}", f"fly_parallel_{tag}"
        _COMPILED[name] = (compiled(serial), compiled(parallel, parallel=True))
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
                dx, dy = pos[q, 0] - pos[p, 0], pos[q, 1] - pos[p, 1]
                if j != i and dx * dx + dy * dy < rho_comm2:
                    ids[c], peers[c] = j + 1.0, own[j]
                    c += 1
            phase = own[i]
            if unrolled:
                phase = separated_start_of(i + 1.0, own[i], ids, peers, c, fixed, has_fixed)
            ctl[r, i, PHASE] = wrap(phase)


start_phases = compiled(_start_phases)
