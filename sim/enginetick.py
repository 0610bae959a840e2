"""The ticks of one run inside the compiled engine (sim/engine.py), each in two parts,
which the loops of sim/engineloop.py fly (``fly_ticks``): the robots' part over a block
of the run's robots (control, the states sent, the deliveries, the physics), then the
world's part over the whole run (the positions the links are made from, the neighbour
table, the meter).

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
def fly_ticks(
    r: int,
    lo: int,
    hi: int,
    row: int,
    c0: int,
    c1: int,
    k0: int,
    end: int,
    window_ticks: int,
    samples: NDArray[np.int64],
    w: Any,
    chunk0: int,
    rate_fn: RateKernel,
    robots: bool,
    world: bool,
) -> None:
    """Ticks c0 <= k < c1 of run ``r``, in the formation of ticks k0 <= k < ``end``, each in its
    two parts: with ``robots``, the robots' part of robots lo <= i < hi (scratch row
    ``row``); with ``world``, the world's part of the whole run after it.

    The robots' part: their control, dt [s] after the last tick, the states they send,
    the deliveries to them of the states sent a latency ago over the links of the
    tick's start, and their vehicles' physics steps.  The world's part: the positions
    the next tick's links are made from, the neighbour table rebuilt when stale, and
    the meter on the true positions (the closest approach, the pairs within rho_c, the
    positions averaged over the last ``window_ticks``, the sample ``samples[k - k0]`` if
    one is taken at this tick).

    ``w`` is the engine's world (``fly``'s argument): every array and parameter; its
    draws are those of the chunk of ticks from ``chunk0``; ``rate_fn`` the law's kernel.
    The world is taken apart once, before the ticks: numba counts two atomic references
    for each array it takes out of a tuple, about forty arrays here, which at every
    tick were a tenth of a small swarm's flight."""
    (tick, substeps, h, sparse, moved2, reach2, fleet, ctl, u, radio, table, scratch, wind, law, form,
     ctl_p, rep, gains, meter) = w  # fmt: skip
    pos, vel, euler, rates, params = fleet
    heard, heard_t, pub, delay, rho_comm2, loss, timeout, link_xy = radio
    cols, counts, built_xy, spare_k, spare_t = table
    winds, losses = wind[3], wind[4]
    (lam, rho_c, rho_comm, run_min, phase_min, violated, pos_sum, errors, final, mean, record, rec_pos,
     rec_ref, rec_phase, shape, alpha, tx, ty) = meter  # fmt: skip
    n = ctl.shape[1]
    ring = pub.shape[0]
    a, b = r * n + lo, r * n + hi
    # The block's vehicles' rows (and of ``params`` if there is one per vehicle of a run),
    # taken once: each view costs its two reference counts too.
    own = params if params.shape[0] == 1 else params[lo:hi]
    pos_b, vel_b, euler_b, rates_b, u_b = pos[a:b], vel[a:b], euler[a:b], rates[a:b], u[a:b]
    for k in range(c0, c1):
        now = k * tick
        if robots:
            dt = tick if k > 0 else 0.0
            control_run(r, lo, hi, row, now, dt, pos, vel, ctl, u, heard, heard_t, pub, cols, counts, scratch,
                        law, form, ctl_p, rep, gains, timeout, tick, rate_fn)  # fmt: skip
            # Publish this tick's states; deliver those sent ``delay`` ticks ago.  A state
            # published now is never one a robot still reads (the ring is deeper than the
            # latency plus the timeout), so the blocks may publish while others read; the
            # links are of ``link_xy``, not of ``pos``, which the other blocks' physics move
            # meanwhile.
            publish_run(r, lo, hi, k % ring, now, pos, vel, ctl, pub)
            if k >= delay:
                slot = (k - delay) % ring
                deliver_run(r, lo, hi, now, slot, link_xy, heard, heard_t, cols, counts, rho_comm2, loss,
                            losses[k - chunk0])  # fmt: skip
            # The block's vehicles, through the tick's physics steps.
            advance_fleet(pos_b, vel_b, euler_b, rates_b, u_b, own, h, substeps, winds[k - chunk0][:, a:b, :])
        if not world:
            continue
        q0, q1 = r * n, r * n + n
        for q in range(q0, q1):
            link_xy[q, 0], link_xy[q, 1] = pos[q, 0], pos[q, 1]
        if sparse and table_stale(r, pos, built_xy, moved2):
            build_table(r, now, pos, heard, heard_t, cols, counts, built_xy, reach2, timeout, spare_k,
                        spare_t)  # fmt: skip
        closest = closest_run(r, pos, cols, counts, sparse, rho_comm)
        run_min[r] = min(run_min[r], closest)
        phase_min[r] = min(phase_min[r], closest)
        if closest < rho_c:
            mark_violations(r, pos, cols, counts, rho_c * rho_c, violated)
        last = k + 1 == end
        if k + 1 > end - window_ticks:
            for i in range(n):
                for c in range(3):
                    pos_sum[r, i, c] += pos[q0 + i, c]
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
            adjacent_run(pos[q0:q1, 0:2], shape, alpha, tx, ty, adj)
            errors[r, sidx] = sample_error(adj, lam)
            if last:
                final[r, :] = adj
            if record:
                rec_pos[sidx, r, :, :] = pos[q0:q1, :]
                for i in range(n):
                    rec_ref[sidx, r, i, 0], rec_ref[sidx, r, i, 1] = ctl[r, i, REF_X], ctl[r, i, REF_X + 1]
                    rec_phase[sidx, r, i] = ctl[r, i, PHASE]


@jitable
def robots_tick(
    r: int,
    lo: int,
    hi: int,
    row: int,
    k: int,
    k0: int,
    end: int,
    window_ticks: int,
    samples: NDArray[np.int64],
    w: Any,
    chunk0: int,
    rate_fn: RateKernel,
) -> None:
    """Tick ``k``'s robots' part (``fly_ticks``), for the robot-parallel loop's blocks: a call,
    not inlined, so that the parallel loop's body stays small to compile."""
    fly_ticks(r, lo, hi, row, k, k + 1, k0, end, window_ticks, samples, w, chunk0, rate_fn, True, False)


@jitable
def world_tick(
    r: int,
    k: int,
    k0: int,
    end: int,
    window_ticks: int,
    samples: NDArray[np.int64],
    w: Any,
    chunk0: int,
    rate_fn: RateKernel,
) -> None:
    """Tick ``k``'s world's part (``fly_ticks``), for the robot-parallel loop, after its blocks."""
    n = w[7].shape[1]
    fly_ticks(r, 0, n, 0, k, k + 1, k0, end, window_ticks, samples, w, chunk0, rate_fn, False, True)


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
    n = w[7].shape[1]
    fly_ticks(r, 0, n, r, c0, c1, k0, end, window_ticks, samples, w, c0, rate_fn, True, True)
