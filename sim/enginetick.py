"""One tick of one run inside the compiled engine (sim/engine.py), in two parts, which
the loops of sim/engineloop.py call: the robots' part over a block of the run's robots
(control, the states sent, the deliveries, the physics), then the world's part over
the whole run (the positions the links are made from, the neighbour table, the meter).

The split is what lets one large flight use every core (``fly_robots``): in the robots'
part a robot reads its own rows, the states heard before this tick and the X-Y
positions of the tick's start (``link_xy``, which the world's part wrote), and writes
only its own rows (its control state, command, state sent, what it heard, its
vehicle's state).  So the blocks can run at once, and a run split into blocks flies
the same arithmetic, in the same order per robot, as the run flown whole.  The random
draws are made before, in tick order (``draws``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from uavswarm.core.dynamics import advance_fleet
from uavswarm.core.lawapi import RateKernel
from uavswarm.sim.enginecontrol import PHASE, REF_X, control_run, publish_run
from uavswarm.sim.enginemeter import adjacent_run, closest_run, mark_violations, sample_error
from uavswarm.sim.engineradio import build_table, deliver_run, draw_losses, gust_steps, table_stale
from uavswarm.sim.kernels import inlined, jitable

Array = NDArray[np.float64]


@inlined
def robots_part(
    r: int,
    lo: int,
    hi: int,
    row: int,
    k: int,
    dt: float,
    w: Any,
    losses: Array,
    winds: Array,
    rate_fn: RateKernel,
) -> None:
    """Tick ``k`` of robots lo <= i < hi of run ``r``: their control (scratch row ``row``), dt
    [s] after the last tick, the states they send, the deliveries to them of the states
    sent a latency ago over the links of the tick's start, and their vehicles' physics
    steps.

    ``w`` is the engine's world (``fly``'s argument): every array and parameter; ``losses``
    this tick's loss draws, ``winds`` its gusts (steps, runs * N, 3, or none); ``rate_fn``
    the law's kernel."""
    (tick, substeps, h, _, _, _, fleet, ctl, u, radio, table, scratch, _, law, form, ctl_p, rep, gains, _) = w
    pos, vel, euler, rates, params = fleet
    heard, heard_t, pub, delay, rho_comm2, loss, timeout, link_xy = radio
    cols, counts = table[0], table[1]
    now = k * tick
    control_run(r, lo, hi, row, now, dt, pos, vel, ctl, u, heard, heard_t, pub, cols, counts, scratch,
                law, form, ctl_p, rep, gains, timeout, tick, rate_fn)  # fmt: skip
    # Publish this tick's states; deliver those sent ``delay`` ticks ago.  A state
    # published now is never one a robot still reads (the ring is deeper than the
    # latency plus the timeout), so the blocks may publish while others read; the links
    # are of ``link_xy``, not of ``pos``, which the other blocks' physics move meanwhile.
    ring = pub.shape[0]
    publish_run(r, lo, hi, k % ring, now, pos, vel, ctl, pub)
    if k >= delay:
        slot = (k - delay) % ring
        deliver_run(r, lo, hi, now, slot, link_xy, heard, heard_t, cols, counts, rho_comm2, loss, losses)
    # The block's vehicles, through the tick's physics steps (their rows of ``params`` if
    # there is one per vehicle of a run).
    a, b = r * ctl.shape[1] + lo, r * ctl.shape[1] + hi
    own = params if params.shape[0] == 1 else params[lo:hi]
    advance_fleet(pos[a:b], vel[a:b], euler[a:b], rates[a:b], u[a:b], own, h, substeps, winds[:, a:b, :])


@inlined
def world_part(
    r: int, k: int, k0: int, end: int, window_ticks: int, samples: NDArray[np.int64], w: Any
) -> None:
    """After the physics of tick ``k`` of run ``r``, in the formation of ticks k0 <= k < ``end``:
    the positions the next tick's links are made from, the neighbour table rebuilt
    when stale, and the meter on the true positions (the closest approach, the pairs
    within rho_c, the positions averaged over the last ``window_ticks``, the sample
    ``samples[k - k0]`` if one is taken at this tick)."""
    (tick, _, _, sparse, moved2, reach2, fleet, ctl, _, radio, table, _, _, _, _, _, _, _, meter) = w
    pos = fleet[0]
    heard, heard_t, timeout, link_xy = radio[0], radio[1], radio[6], radio[7]
    cols, counts, built_xy, spare_k, spare_t = table
    n = ctl.shape[1]
    a, b = r * n, r * n + n
    for q in range(a, b):
        link_xy[q, 0], link_xy[q, 1] = pos[q, 0], pos[q, 1]
    if sparse and table_stale(r, pos, built_xy, moved2):
        now = k * tick
        build_table(r, now, pos, heard, heard_t, cols, counts, built_xy, reach2, timeout, spare_k, spare_t)
    (lam, rho_c, rho_comm, run_min, phase_min, violated, pos_sum, errors, final, mean, record, rec_pos,
     rec_ref, rec_phase, shape, alpha, tx, ty) = meter  # fmt: skip
    closest = closest_run(r, pos, cols, counts, sparse, rho_comm)
    run_min[r] = min(run_min[r], closest)
    phase_min[r] = min(phase_min[r], closest)
    if closest < rho_c:
        mark_violations(r, pos, cols, counts, rho_c * rho_c, violated)
    last = k + 1 == end
    if k + 1 > end - window_ticks:
        for i in range(n):
            for c in range(3):
                pos_sum[r, i, c] += pos[a + i, c]
    if last:
        count = k + 1 - max(k0, end - window_ticks)
        avg = np.empty((n, 2))
        for i in range(n):
            avg[i, 0], avg[i, 1] = pos_sum[r, i, 0] / max(1, count), pos_sum[r, i, 1] / max(1, count)
        adjacent_run(avg, shape, alpha, tx, ty, mean[r])
        pos_sum[r, :, :] = 0.0
    sidx = samples[k - k0]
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
def draws(c0: int, c1: int, w: Any) -> None:
    """The random draws of ticks c0 <= k < c1, shared by the runs, in tick order: each tick
    the losses of its delivery, then its gusts."""
    radio, wind = w[9], w[12]
    rng, gusty, gust, winds, losses, g_rate, g_accel, g_short, g_long = wind
    for k in range(c0, c1):
        if k >= radio[3] and radio[5] > 0.0:
            draw_losses(rng, losses[k - c0])
        if gusty:
            gust_steps(rng, gust, winds[k - c0], g_rate, g_accel, g_short, g_long, w[2])


@jitable
def run_chunk(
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
    """Ticks c0 <= k < c1 of run ``r``, whole, in the formation of ticks k0 <= k < ``end``; its
    last ``window_ticks`` are averaged."""
    tick, winds, losses = w[0], w[12][3], w[12][4]
    n = w[7].shape[1]
    for k in range(c0, c1):
        robots_part(r, 0, n, r, k, tick if k > 0 else 0.0, w, losses[k - c0], winds[k - c0], rate_fn)
        world_part(r, k, k0, end, window_ticks, samples, w)
