"""The agents' control law for every simulated robot of sim/batchsim.py at once, one
control tick per call: the virtual-phase law of the neighbours' phases, the mapping
to each robot's reference, repulsion from the neighbours it hears, LQR with
integral action (eq. (9), (22)) and the gust observer, as AgentController.step and
PositionController.update do for one robot (the array forms of core/batched.py,
checked equal by tests/test_batched.py). What it leaves out of the agent:
take-off, landing and the failure modes. Pure code.

A law without an array form (one from outside: core/laws.py FormationLaw) runs on
the interpreted path: its scalar ``rate`` per robot per tick and its ``start_phase``
per robot, in a plain loop (``interpreted_rates``, ``interpreted_start_phases``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from uavswarm.agent.controller import AgentConfig
from uavswarm.core import batched
from uavswarm.core.constants import VehicleParams
from uavswarm.core.formation import Formation, wrap
from uavswarm.core.lawapi import FormationLaw, Heard, max_rate
from uavswarm.core.laws import PhaseLaw
from uavswarm.core.position_control import INTEGRAL_LEAK, INTEGRAL_LIMIT, design_lqr
from uavswarm.sim.batchresult import pair_distances2
from uavswarm.sim.neighbours import Index, Mask

Array = NDArray[np.float64]


class BatchControl:
    """The control state of (runs, N) robots: phases, altitude references, integrals and
    the observer's estimates; ``step`` advances it one control tick."""

    def __init__(
        self, config: AgentConfig, vehicle: VehicleParams, pos: Array, *, tick: float, rho_comm: float
    ) -> None:
        m, n = pos.shape[0], pos.shape[1]
        self._cfg = config
        self._array_law = config.law if isinstance(config.law, PhaseLaw) else None
        """The law when it has the array forms of core/batched.py; None: the interpreted path."""
        self.interpreted = self._array_law is None
        self._rho_comm2 = rho_comm**2
        self._vehicle = vehicle
        self._gains = design_lqr(config.lqr, vehicle)
        self._tick = tick
        self._leak = math.exp(-tick / INTEGRAL_LEAK)
        self._not_eye = ~np.eye(n, dtype=bool)
        self.phase = np.zeros((m, n))
        """Each robot's virtual phase [rad]."""
        self.rates = np.zeros((m, n))
        """The phase rates applied at the last tick [rad/s]."""
        self.ref_xy = np.zeros((m, n, 2))
        """Each robot's horizontal reference at the last tick [m]."""
        self._integral = np.zeros((m, n, 3))
        self._d_hat = np.zeros(
            (m, n, 2)
        )  # the observer's estimate, its attitude-lag model, the last velocity
        self._applied = np.zeros((m, n, 2))
        self._last_vel = np.zeros((m, n, 2))
        self._z_ref = pos[..., 2].copy()
        self._err = np.empty((m, n, 6))
        self.formation: Formation | None = None
        self._fixed: float | None = None
        self._limit = math.inf

    def command(self, formation: Formation, pos: Array, xy2: Array | None = None) -> None:
        """The formation commanded from this tick on. The first one starts while everyone
        hovers: each robot's phase is its law's start phase among the robots in range
        (AgentController._pick_phase), from the squared X-Y distances over all pairs
        ``xy2`` [m^2] (None: computed here)."""
        law = self._cfg.law
        first = self.formation is None
        self.formation = formation
        self._fixed = law.fixed_phase(formation)
        self._limit = max_rate(law, formation)
        if first:
            start_xy2 = xy2 if xy2 is not None else pair_distances2(pos)[0]
            hears = (start_xy2 < self._rho_comm2) & self._not_eye
            if self._array_law is None:
                self.phase = interpreted_start_phases(law, formation, pos[..., 0:2], hears)
            else:
                self.phase = batched.start_phases(self._array_law, formation, pos[..., 0:2], hears)

    def step(
        self, now: float, dt: float, pos: Array, vel: Array, valid: Mask, seen_state: Array, ids: Index | None
    ) -> Array:
        """The inputs U = [phi, theta, psi, T] (runs, N, 4) of the tick at ``now`` [s], dt [s]
        after the last, from the states heard (sim/batchradio.py: ``valid``, ``seen_state``
        over the slots whose senders are ``ids``)."""
        cfg, law, formation = self._cfg, self._cfg.law, self.formation
        assert formation is not None
        fixed = self._fixed
        # AgentController.step: each heard phase's age (held from sent + tick).
        ages = now - seen_state[..., 10] - dt
        fast = self._array_law
        if fast is None:
            rates = interpreted_rates(
                law, self.phase, seen_state[..., 0], seen_state[..., 9], ages, valid, fixed, ids
            )
        else:
            seen = batched.predicted_phases(fast, seen_state[..., 0], seen_state[..., 9], ages)
            rates = batched.phase_rates(fast, self.phase, seen, valid, fixed, heard_ids=ids)
        if math.isfinite(self._limit):
            rates = np.minimum(np.maximum(rates, -self._limit), self._limit)
        self.rates = rates
        self.phase = batched.wrap(self.phase + dt * rates)
        ref_xy = batched.map_phases(formation, self.phase, fixed if fixed is not None else math.pi)
        self.ref_xy = ref_xy
        step = cfg.vertical_speed * dt
        self._z_ref = self._z_ref + np.minimum(np.maximum(formation.altitude - self._z_ref, -step), step)

        err = self._err
        np.subtract(pos[..., 0:2], ref_xy, out=err[..., 0:2])
        np.subtract(pos[..., 2], self._z_ref, out=err[..., 2])
        err[..., 3:6] = vel
        ex, ey, ez = err[..., 0], err[..., 1], err[..., 2]
        exy2 = ex * ex + ey * ey
        e = np.sqrt(exy2)  # the horizontal tracking error [m]
        rep = self._repulsion(pos, vel, valid, seen_state, e)
        e3 = err[..., 0:3].copy()  # the integral runs on the true error, as the agent's
        close = np.sqrt(exy2 + ez * ez) < cfg.integrate_within
        if cfg.max_tracking_error is not None:
            exy = err[..., 0:2]
            exy *= np.minimum(1.0, cfg.max_tracking_error / np.maximum(e, 1e-12))[..., None]
        if dt > 0.0:
            lim = INTEGRAL_LIMIT
            self._integral = np.where(
                close[..., None],
                np.minimum(np.maximum(self._integral + e3 * dt, -lim), lim),
                self._integral * self._leak,
            )
        observer = cfg.observer
        if observer is not None:  # PositionController's DisturbanceObserver
            if dt > 0.0:
                self._d_hat = batched.observe_disturbances(
                    observer, self._d_hat, self._applied, vel[..., 0:2], self._last_vel, self._tick
                )
            self._last_vel = vel[..., 0:2].copy()
        u = batched.lqr_inputs(
            self._gains, self._vehicle, err, self._integral, rep, None if observer is None else self._d_hat
        )
        if observer is not None:
            self._applied = batched.lagged_accelerations(observer, self._applied, u[..., 0], u[..., 1], dt)
        return u

    def _repulsion(self, pos: Array, vel: Array, valid: Mask, seen_state: Array, e: Array) -> Array:
        """F_rep_i of eq. (21) from the neighbours heard, (runs, N, 3) [m/s^2]."""
        repulsion = self._cfg.repulsion
        rho_0 = None
        if repulsion.spacing_fraction is not None:
            assert self.formation is not None
            ref_xy = self.ref_xy
            # RepulsionParams.influence of the distance to the nearest heard reference.
            dx = ref_xy[..., :, None, 0] - seen_state[..., 7]
            dy = ref_xy[..., :, None, 1] - seen_state[..., 8]
            # The squares' sum written out (numpy's sum over a last axis of 2 is slow; the
            # same two additions).  sqrt is monotonic and correctly rounded: the root of
            # the least square is the least root.
            near = np.sqrt(batched.min_last(np.where(valid, dx * dx + dy * dy, np.inf)))
            lam_heard = batched.expected_spacings(self.formation, valid.sum(axis=-1) + 1)
            vx, vy = vel[..., 0], vel[..., 1]
            rho_0 = batched.influences(repulsion, near, lam_heard, e, np.sqrt(vx * vx + vy * vy))
        return batched.repulsion_forces(
            pos, vel, seen_state[..., 1:4], seen_state[..., 4:7], valid, repulsion, rho_0
        )


def interpreted_rates(
    law: FormationLaw,
    phase: Array,
    heard_phase: Array,
    heard_rate: Array,
    ages: Array,
    valid: Mask,
    fixed_phase: float | None,
    ids: Index | None,
) -> Array:
    """``law.rate`` of every robot (runs, N) [rad/s], one call each, as AgentController
    calls it: ``heard_*`` and ``ages`` (runs, N, K) over the slots ``valid`` whose
    senders are ``ids`` (0-based; None: slot j is robot j)."""
    m, n = phase.shape
    own = phase.tolist()
    hp, hr, ha, ok = heard_phase.tolist(), heard_rate.tolist(), ages.tolist(), valid.tolist()
    who = None if ids is None else np.broadcast_to(ids, valid.shape).tolist()
    out = np.empty((m, n))
    for r in range(m):
        for i in range(n):
            row = ok[r][i]
            cols = who[r][i] if who is not None else range(len(row))
            heard = tuple(
                Heard(int(j) + 1, hp[r][i][k], hr[r][i][k], ha[r][i][k]) for k, j in enumerate(cols) if row[k]
            )
            out[r, i] = law.rate(i + 1, own[r][i], heard, fixed_phase)
    return out


def interpreted_start_phases(law: FormationLaw, formation: Formation, xy: Array, hears: Mask) -> Array:
    """``law.start_phase`` of every robot (runs, N) [rad], as AgentController picks it:
    ``xy`` (runs, N, 2) [m], ``hears`` (runs, N, N) [i, j]: robot i hears robot j."""
    m, n = hears.shape[0], hears.shape[1]
    pts = [[(float(x), float(y)) for x, y in run] for run in xy.tolist()]
    ok = hears.tolist()
    out = np.empty((m, n))
    for r in range(m):
        for i in range(n):
            peers = [(j + 1, pts[r][j]) for j in range(n) if ok[r][i][j]]
            out[r, i] = wrap(law.start_phase(formation, i + 1, pts[r][i], peers))
    return out
