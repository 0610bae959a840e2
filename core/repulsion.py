"""Repulsive potential fields against collisions (Section V, eqs. (18)-(21)).

Positions in metres and velocities in m/s, world frame.  The force is in the
units of eq. (22): it is added to the commanded acceleration [m/s^2].  The formulas
are scalar kernels (``influence_distance``, ``pair_force_of``, ``bounded_force``) that
the agent runs as Python and the simulator compiles.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from uavswarm.core.constants import RHO_0

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class RepulsionParams:
    k_rep: float = 0.08
    """K_rep of eq. (18) [m^4/s^2 in the acceleration units of eq. (22)]."""
    k_rep_v: float = 0.4
    """K_rep^v of eq. (20) [1/s]: within the influence distance the relative velocity is
    damped at this rate."""
    k_rep_close: float = 1.0
    """Extra damping of the closing speed [1/s] (not in the paper; 0: eq. (20) as
    printed): within the influence distance, the component of the relative velocity
    that brings the pair closer is damped at this rate on top of ``k_rep_v``.  Unlike
    eq. (20)'s damping it does not resist robots sliding past or moving apart, so it
    brakes approaches without slowing the rest of a reconfiguration as much (a larger
    ``k_rep_v`` brakes them too but also resists robots sliding past each other, and
    slows the reconfigurations: docs/formation-laws.md)."""
    rho_0: float = RHO_0
    """Influence distance rho_0 [m]."""
    max_accel: float = 6.0
    """Bound on |F_rep_i| [m/s^2]; the tilt saturation would clip it anyway."""
    min_distance: float = 0.05
    """Distances below this are treated as this [m], so that eq. (19) stays finite."""
    spacing_fraction: float | None = 0.8
    """When set, the influence distance shrinks to this fraction of the spacing the
    robot's formation is forming (the distance from its reference to the nearest
    reference it hears), bounded by ``rho_0_floor`` and ``rho_0``: so the
    repulsion is zero in the evenly spaced formation and does not fight it when
    lambda < rho_0.  None: the paper's fixed rho_0."""
    rho_0_floor: float = 0.25
    """Smallest influence distance when it follows the spacing [m] (> rho_c), lowered
    to ``spacing_fraction`` x lambda in a formation whose even spacing lambda is
    tighter than rho_0_floor / spacing_fraction (see ``influence``)."""

    transit_gain: float = 2.0
    """The influence distance grows by this times the robot's horizontal distance from
    its reference (its tracking error) [-]: a robot still flying to its slot starts
    to give way to the settled neighbours beside the slot early enough to brake,
    and the term vanishes as it arrives, so the even formation is unchanged."""
    braking_time: float = 0.6
    """The influence distance grows by this times the robot's horizontal speed [s]: a
    fast robot is repelled from further away (at 0.5 m/s, 0.3 m further)."""

    def influence(
        self,
        spacing: float | None,
        formation_spacing: float | None = None,
        tracking_error: float = 0.0,
        speed: float = 0.0,
    ) -> float:
        """The influence distance [m] given the spacing being formed (None: not in formation).

        ``spacing`` is the distance from the robot's reference to the nearest one it
        hears; ``formation_spacing`` the even spacing lambda of its formation for the
        robots it hears (eq. (2)).  The floor protects against references that
        come close during a reconfiguration, but where lambda itself is below
        rho_0_floor / spacing_fraction (N = 16 in a sector of R = 0.8 m: 0.22 m) a
        floor of rho_0_floor would hold the evenly spaced neighbours apart and keep
        the formation from forming, so it is lowered to spacing_fraction x lambda.
        """
        return influence_distance(
            self.rho_0,
            0.0 if self.spacing_fraction is None else self.spacing_fraction,
            self.rho_0_floor,
            self.transit_gain,
            self.braking_time,
            math.inf if spacing is None else spacing,
            math.inf if formation_spacing is None else formation_spacing,
            tracking_error,
            speed,
        )

    def __post_init__(self) -> None:
        for name in ("k_rep", "k_rep_v", "k_rep_close", "max_accel", "transit_gain", "braking_time"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"RepulsionParams.{name} must be finite and >= 0, got {v}")
        if self.spacing_fraction is not None and not (
            math.isfinite(self.spacing_fraction) and self.spacing_fraction > 0.0
        ):
            raise ValueError(f"RepulsionParams.spacing_fraction must be > 0, got {self.spacing_fraction}")
        if not (math.isfinite(self.rho_0_floor) and self.rho_0_floor > self.min_distance):
            raise ValueError(f"RepulsionParams.rho_0_floor must exceed min_distance, got {self.rho_0_floor}")
        if not (math.isfinite(self.rho_0) and self.rho_0 > self.min_distance > 0.0):
            raise ValueError(
                f"RepulsionParams needs rho_0 > min_distance > 0, got {self.rho_0}, {self.min_distance}"
            )


def potential(rho: float, params: RepulsionParams) -> float:
    """V_rep(rho_ij), eq. (18)."""
    if rho > params.rho_0:
        return 0.0
    return 0.5 * params.k_rep * (1.0 / rho - 1.0 / params.rho_0) ** 2


def pair_force(
    pos_i: Vec3, vel_i: Vec3, pos_j: Vec3, vel_j: Vec3, params: RepulsionParams, rho_0: float | None = None
) -> Vec3:
    """F~_rep(rho_ij, v_i, v_j), eq. (20), built on F_rep of eq. (19): ``pair_force_of``.

    ``rho_0`` overrides ``params.rho_0`` (see ``RepulsionParams.influence``).
    """
    return pair_force_of(
        pos_i[0] - pos_j[0],
        pos_i[1] - pos_j[1],
        pos_i[2] - pos_j[2],
        vel_i[0] - vel_j[0],
        vel_i[1] - vel_j[1],
        vel_i[2] - vel_j[2],
        params.k_rep,
        params.k_rep_v,
        params.k_rep_close,
        params.min_distance,
        params.rho_0 if rho_0 is None else rho_0,
    )


def total_force(
    pos_i: Vec3,
    vel_i: Vec3,
    others: Iterable[tuple[Vec3, Vec3]],
    params: RepulsionParams,
    rho_0: float | None = None,
) -> Vec3:
    """F_rep_i = sum over heard neighbours of eq. (20), eq. (21), bounded in norm (``bounded_force``).

    ``pair_force`` of each neighbour, its arguments read once (the agent runs this every tick)."""
    k, k_v, k_close, d_min = params.k_rep, params.k_rep_v, params.k_rep_close, params.min_distance
    r0 = params.rho_0 if rho_0 is None else rho_0
    xi, yi, zi = pos_i
    ui, vi, wi = vel_i
    fx = fy = fz = 0.0
    for (xj, yj, zj), (uj, vj, wj) in others:
        px, py, pz = pair_force_of(
            xi - xj, yi - yj, zi - zj, ui - uj, vi - vj, wi - wj, k, k_v, k_close, d_min, r0
        )
        fx += px
        fy += py
        fz += pz
    return bounded_force(fx, fy, fz, params.max_accel)


# The kernels: plain functions of floats, which the simulator compiles (sim/kernels.py).


def influence_distance(
    rho_0: float,
    spacing_fraction: float,
    rho_0_floor: float,
    transit_gain: float,
    braking_time: float,
    spacing: float,
    formation_spacing: float,
    tracking_error: float,
    speed: float,
) -> float:
    """``RepulsionParams.influence`` [m] from its fields (``spacing_fraction`` 0: None) and
    the spacing being formed [m] (inf: not in formation), lambda [m] (inf: none), the
    tracking error [m] and the horizontal speed [m/s].  A kernel."""
    if spacing_fraction <= 0.0 or spacing == math.inf:
        return rho_0
    floor = min(rho_0_floor, spacing_fraction * formation_spacing)
    base = max(floor, spacing_fraction * spacing)
    return min(rho_0, base + transit_gain * tracking_error + braking_time * speed)


def pair_force_of(
    dx: float,
    dy: float,
    dz: float,
    ux: float,
    uy: float,
    uz: float,
    k_rep: float,
    k_rep_v: float,
    k_rep_close: float,
    min_distance: float,
    rho_0: float,
) -> Vec3:
    """Eq. (20) on eq. (19) [m/s^2] for the offset d = p_i - p_j [m] and the relative velocity
    u = v_i - v_j [m/s], the fields of ``RepulsionParams`` and the influence distance
    ``rho_0`` [m].  A kernel."""
    rho = math.sqrt(dx * dx + dy * dy + dz * dz)
    if rho > rho_0:
        return 0.0, 0.0, 0.0
    rho = max(rho, min_distance)
    scale = k_rep * (1.0 / rho - 1.0 / rho_0) / (rho * rho * rho)
    if k_rep_close > 0.0:
        closing = (ux * dx + uy * dy + uz * dz) / (rho * rho)
        if closing < 0.0:
            # Damp the radial closing component: -k (u . d / rho) d / rho, for u . d < 0.
            scale -= k_rep_close * closing
    return scale * dx - k_rep_v * ux, scale * dy - k_rep_v * uy, scale * dz - k_rep_v * uz


def bounded_force(fx: float, fy: float, fz: float, max_accel: float) -> Vec3:
    """The force of eq. (21) [m/s^2] scaled down to norm ``max_accel`` if above it.  A kernel."""
    norm = math.sqrt(fx * fx + fy * fy + fz * fz)
    if norm > max_accel:
        s = max_accel / norm
        return fx * s, fy * s, fz * s
    return fx, fy, fz
