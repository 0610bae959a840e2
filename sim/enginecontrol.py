"""The agents' control tick inside the compiled engine (sim/engine.py): for every robot of
one run, the phases heard, the law's rate, the reference, the repulsion, the LQR with
integral action and the gust observer, each the core's kernel that the agent runs
(AgentController.step, PositionController.update).  What it leaves out of the agent:
take-off, landing and the failure modes.  Plain functions over arrays, compiled into
the engine's loops (``jitable``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uavswarm.core.control_kernels import (
    bounded_error_xy,
    bounded_phase_step,
    integrated,
    integrates,
    lagged_xy,
    lqr_command,
    norm_xy,
    observed_xy,
    ramped,
    waiting_rate,
)
from uavswarm.core.formation import reference_xy, spacing
from uavswarm.core.kerneltypes import Floats
from uavswarm.core.lawapi import RateKernel, extrapolated
from uavswarm.core.lawkernels import phase_rate
from uavswarm.core.repulsion import bounded_force, influence_distance, pair_force_of
from uavswarm.sim.kernels import jitable

Array = NDArray[np.float64]
Ints = NDArray[np.int64]

# The columns of the robots' control state ``ctl`` (runs, N, CTL).
PHASE, RATE, REF_X, REF_Y, Z_REF = 0, 1, 2, 3, 4
"""Virtual phase [rad], the rate applied at the last tick [rad/s], the reference [m]."""
INT_X = 5
"""The integral of eq. (9), three columns [m s]."""
EST_X, EST_Y, APP_X, APP_Y, LAST_VX, LAST_VY = 8, 9, 10, 11, 12, 13
"""The observer's estimate and attitude-lag model [m/s^2] and the last velocity [m/s]."""
CTL = 14

# A state as sent, along the last axis of the radio's ring ``pub`` (slots, runs, N, STATE):
# AgentState's phase, pos, vel, ref, phase_rate and t.
S_PHASE, S_POS, S_VEL, S_REF, S_RATE, S_T = 0, 1, 4, 7, 9, 10
STATE = 11


@jitable
def control_run(
    r: int,
    lo: int,
    hi: int,
    row: int,
    now: float,
    dt: float,
    pos: Array,
    vel: Array,
    ctl: Array,
    u: Array,
    heard: Ints,
    heard_t: Array,
    pub: Array,
    cols: Ints,
    counts: Ints,
    scratch: tuple[Array, Array, Ints, Array, Array, Array, Array],
    law: tuple[tuple[bool, bool, bool, float, int, bool], tuple[Any, ...]],
    form: tuple[int, float, float, float, float, float, float, bool, float],
    ctl_p: tuple[
        float, float, float, float, float, bool, float, float, float, float, float, float, float, float
    ],
    rep: tuple[float, float, float, float, float, float, float, float, float, float],
    gains: Array,
    timeout: float,
    tick: float,
    rate_fn: RateKernel,
) -> None:
    """One control tick at ``now`` [s], dt [s] after the last, of robots lo <= i < hi of run
    ``r``: updates their rows of ``ctl[r]`` and writes U = [phi, theta, psi, T] into their
    rows of ``u`` (runs * N, 4), with row ``row`` of each ``scratch`` array (N wide).
    Each robot reads only its own rows and the states it heard, and writes only its
    own rows, so the robots of one run can be split into blocks flown at once, each
    with a scratch row of its own (sim/engineloop.py ``fly_robots``).

    One function, for a reason: it is AgentController.step's control tick for each robot in
    the agent's order, each step one of the agent's kernels, compiled into one loop.

    ``pos``, ``vel`` (runs * N, 3); the states heard over each robot's ``counts[r, i]``
    slots ``cols[r, i]`` (sim/engineradio.py): ``heard[r, i, s]`` the slot of the ring
    ``pub`` that holds the last state robot i heard from robot ``cols[r, i, s]``, at
    ``heard_t[r, i, s]``
    [s], valid while younger than ``timeout`` [s].

    ``law`` is (the built-in law, the params of a law's kernel): a built-in law
    (``law[0][0]``) runs ``phase_rate``; any other runs its kernel ``rate_fn`` (core/lawapi.py
    ``RateKernel``) with ``law[1]``, over the heard phases, rates and ages as sent.
    """
    # The scratch row, taken once: numba counts references to each view it makes.
    ids, phases, slots, fronts, backs, rates, ages = (
        scratch[0][row],
        scratch[1][row],
        scratch[2][row],
        scratch[3][row],
        scratch[4][row],
        scratch[5][row],
        scratch[6][row],
    )
    (builtin, kuramoto, count_self, gain, hops, predicts), params = law
    shape, radius, alpha, tx, ty, altitude, fixed, has_fixed, limit = form
    (
        v_speed,
        within,
        max_err,
        int_limit,
        leak,
        observe,
        tau,
        obs_limit,
        lag,
        mass,
        hover,
        tilt,
        max_thrust,
        lead,
    ) = ctl_p
    k_rep, k_rep_v, k_rep_close, min_d, rho_0, fraction, floor, transit, braking, max_accel = rep
    n = ctl.shape[1]
    for i in range(lo, hi):
        q = r * n + i
        # The phases heard, each read as the law reads it: its age is counted from its
        # sender's send time plus one control period (AgentController.step).
        cnt = 0
        for s in range(counts[r, i]):
            j = cols[r, i, s]
            if now - heard_t[r, i, s] <= timeout:
                # Scalars read in place: a view of the row would cost numba two atomic
                # reference counts per slot, more than the rest of the loop.
                at = heard[r, i, s]
                p = pub[at, r, j, S_PHASE]
                if not builtin:
                    rates[cnt] = pub[at, r, j, S_RATE]
                    ages[cnt] = now - pub[at, r, j, S_T] - dt
                elif predicts:
                    p = extrapolated(p, pub[at, r, j, S_RATE], now - pub[at, r, j, S_T] - dt)
                ids[cnt] = j + 1.0
                phases[cnt] = p
                slots[cnt] = s
                cnt += 1
        if builtin:
            rate = phase_rate(
                kuramoto,
                count_self,
                gain,
                hops,
                i + 1.0,
                ctl[r, i, PHASE],
                ids,
                phases,
                cnt,
                fixed,
                has_fixed,
                fronts,
                backs,
            )
        else:
            rate = rate_fn(i + 1.0, ctl[r, i, PHASE], ids, phases, rates, ages, cnt, fixed, has_fixed, params)
        rate = waiting_rate(
            rate, shape, radius, alpha, tx, ty, ctl[r, i, PHASE], fixed, pos[q, 0], pos[q, 1], lead
        )
        ctl[r, i, PHASE], ctl[r, i, RATE] = bounded_phase_step(ctl[r, i, PHASE], rate, limit, dt)
        rx, ry = reference_xy(shape, radius, alpha, tx, ty, ctl[r, i, PHASE], fixed)
        ctl[r, i, REF_X], ctl[r, i, REF_Y] = rx, ry
        ctl[r, i, Z_REF] = ramped(ctl[r, i, Z_REF], altitude, v_speed * dt)
        px, py, pz = pos[q, 0], pos[q, 1], pos[q, 2]
        vx, vy, vz = vel[q, 0], vel[q, 1], vel[q, 2]
        ex, ey, ez = px - rx, py - ry, pz - ctl[r, i, Z_REF]
        # The repulsion's influence distance from the spacing being formed (the nearest
        # reference heard) and lambda for the robots heard; eqs. (19)-(21) over them.
        near = math.inf
        for c in range(cnt):
            j = cols[r, i, slots[c]]
            at = heard[r, i, slots[c]]
            near = min(near, norm_xy(rx - pub[at, r, j, S_REF], ry - pub[at, r, j, S_REF + 1]))
        lam = spacing(shape, radius, alpha, cnt + 1) if cnt > 0 else math.inf
        r0 = influence_distance(
            rho_0, fraction, floor, transit, braking, near, lam, norm_xy(ex, ey), norm_xy(vx, vy)
        )
        fx = fy = fz = 0.0
        for c in range(cnt):
            j = cols[r, i, slots[c]]
            at = heard[r, i, slots[c]]
            ax, ay, az = pair_force_of(
                px - pub[at, r, j, S_POS],
                py - pub[at, r, j, S_POS + 1],
                pz - pub[at, r, j, S_POS + 2],
                vx - pub[at, r, j, S_VEL],
                vy - pub[at, r, j, S_VEL + 1],
                vz - pub[at, r, j, S_VEL + 2],
                k_rep,
                k_rep_v,
                k_rep_close,
                min_d,
                r0,
            )
            fx += ax
            fy += ay
            fz += az
        fx, fy, fz = bounded_force(fx, fy, fz, max_accel)
        # Eq. (9)'s integral on the true error; the gains see its x-y part bounded.
        on = integrates(ex, ey, ez, within)
        ctl[r, i, INT_X] = integrated(ctl[r, i, INT_X], ex, dt, on, int_limit, leak)
        ctl[r, i, INT_X + 1] = integrated(ctl[r, i, INT_X + 1], ey, dt, on, int_limit, leak)
        ctl[r, i, INT_X + 2] = integrated(ctl[r, i, INT_X + 2], ez, dt, on, int_limit, leak)
        bx, by = bounded_error_xy(ex, ey, max_err)
        if observe:
            if dt > 0.0:
                ctl[r, i, EST_X], ctl[r, i, EST_Y] = observed_xy(
                    ctl[r, i, EST_X],
                    ctl[r, i, EST_Y],
                    ctl[r, i, APP_X],
                    ctl[r, i, APP_Y],
                    vx,
                    vy,
                    ctl[r, i, LAST_VX],
                    ctl[r, i, LAST_VY],
                    tick,
                    tau,
                    obs_limit,
                )
            ctl[r, i, LAST_VX], ctl[r, i, LAST_VY] = vx, vy
            fx, fy = fx - ctl[r, i, EST_X], fy - ctl[r, i, EST_Y]
        roll, pitch, thrust = lqr_command(
            gains,
            bx,
            by,
            ez,
            vx,
            vy,
            vz,
            ctl[r, i, INT_X],
            ctl[r, i, INT_X + 1],
            ctl[r, i, INT_X + 2],
            fx,
            fy,
            fz,
            mass,
            hover,
            tilt,
            max_thrust,
        )
        if observe:
            ctl[r, i, APP_X], ctl[r, i, APP_Y] = lagged_xy(
                ctl[r, i, APP_X], ctl[r, i, APP_Y], roll, pitch, dt, lag
            )
        u[q, 0], u[q, 1], u[q, 2], u[q, 3] = roll, pitch, 0.0, thrust


@jitable
def no_rate(
    own_id: float,
    own_phase: float,
    ids: Floats,
    phases: Floats,
    rates: Floats,
    ages: Floats,
    count: int,
    fixed_phase: float,
    has_fixed: bool,
    params: tuple[float | int | bool, ...],
) -> float:
    """The kernel ``control_run`` is given with a built-in law, which does not call it."""
    return 0.0


@jitable
def publish_run(
    r: int, lo: int, hi: int, slot: int, now: float, pos: Array, vel: Array, ctl: Array, pub: Array
) -> None:
    """The states of this tick of robots lo <= i < hi of run ``r``, sent at ``now`` [s], into
    ``pub[slot]`` (the radio's states in flight, sim/engineradio.py)."""
    n = ctl.shape[1]
    for i in range(lo, hi):
        q = r * n + i
        pub[slot, r, i, S_PHASE] = ctl[r, i, PHASE]
        for a in range(3):
            pub[slot, r, i, S_POS + a] = pos[q, a]
            pub[slot, r, i, S_VEL + a] = vel[q, a]
        pub[slot, r, i, S_REF], pub[slot, r, i, S_REF + 1] = ctl[r, i, REF_X], ctl[r, i, REF_Y]
        pub[slot, r, i, S_RATE] = ctl[r, i, RATE]
        pub[slot, r, i, S_T] = now
