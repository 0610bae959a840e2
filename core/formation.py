"""Formation shapes and the mappings from virtual phases to references (Section IV).

Pure code: angles in radians, lengths in metres, world frame.  A formation is a
shape plus its parameters; each robot i owns a virtual phase phi_vi on a circle
and maps it to its reference p_i^ref = p_T + d_i, eq. (10), with
d_i = R_i [cos phi_i, sin phi_i], eq. (11).

The formulas are scalar kernels (``wrap``, ``spacing``, ``reference_xy``,
``natural_phase_xy``): plain functions of floats and ints, no objects, which the
agent runs as Python and the simulator compiles (docs/extending.md); the functions
of a ``Formation`` call them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

TWO_PI = 2.0 * math.pi


class Shape(Enum):
    """The three evenly spaced formations of Fig. 2."""

    CIRCLE = "circle"
    LINE = "line"
    SECTOR = "sector"

    @property
    def code(self) -> int:
        """The shape as the scalar kernels take it: ``CIRCLE_CODE``, ``LINE_CODE`` or ``SECTOR_CODE``."""
        return _SHAPE_CODES[self]


CIRCLE_CODE, LINE_CODE, SECTOR_CODE = 0, 1, 2
"""``Shape.code``: the kernels below are compiled for the simulator (sim/engine.py), where
an Enum member cannot go, so they take the shape as one of these."""
_SHAPE_CODES = {Shape.CIRCLE: CIRCLE_CODE, Shape.LINE: LINE_CODE, Shape.SECTOR: SECTOR_CODE}


@dataclass(frozen=True, slots=True)
class Formation:
    """A formation command's geometry.

    ``alpha`` is alpha_F (orientation of the line from the x-axis) for a line and
    alpha_S (central angle of the sector) for a sector; it is unused for a circle.
    """

    shape: Shape
    radius: float
    """R [m], > 0."""
    alpha: float = 0.0
    """alpha_F or alpha_S [rad]."""
    target: tuple[float, float] = (0.0, 0.0)
    """p_T, centre of the formation [m, world frame]."""
    altitude: float = 0.8
    """Hover altitude z^hov [m, world frame]."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.radius) and self.radius > 0.0):
            raise ValueError(f"radius must be a positive finite number of metres, got {self.radius}")
        if not math.isfinite(self.alpha):
            raise ValueError(f"alpha must be finite, got {self.alpha}")
        if self.shape is Shape.SECTOR and not 0.0 < self.alpha <= TWO_PI:
            raise ValueError(f"sector alpha_S must be in (0, 2 pi] rad, got {self.alpha}")
        if not all(math.isfinite(c) for c in self.target):
            raise ValueError(f"target must be finite, got {self.target}")
        if not (math.isfinite(self.altitude) and self.altitude > 0.0):
            raise ValueError(f"altitude must be positive and finite, got {self.altitude}")

    @property
    def farthest(self) -> float:
        """The largest |x| or |y| any reference of this formation can take [m, world frame]."""
        return farthest_coordinate(self.shape, self.radius, self.target)

    @property
    def has_fixed_node(self) -> bool:
        """Line and sector add the fixed virtual node vl (Section IV-B.2 and 3)."""
        return self.shape is not Shape.CIRCLE


def farthest_coordinate(shape: Shape, radius: float, target: Sequence[float]) -> float:
    """The largest |x| or |y| a reference of a formation of ``shape``, radius R [m] and
    target [m] can take [m]: the target's, and R farther on a circle or a sector, pi R on
    a line (eq. (16): R_i = R psi, |psi| <= pi); see ``reference_xy``."""
    reach = math.pi * radius if shape is Shape.LINE else radius
    return max(abs(c) for c in target) + reach


def wrap(angle: float) -> float:
    """Wrap an angle [rad] to (-pi, pi].  A kernel.

    Python's float modulo (``mod_2pi``: exact, the result in [0, 2 pi)); 0 stands for
    2 pi, so that -pi becomes pi.
    """
    a = mod_2pi(angle + math.pi)
    if a <= 0.0:
        a = TWO_PI
    return a - math.pi


def mod_2pi(x: float) -> float:
    """x % (2 pi) [rad], bit for bit Python's float modulo.  A kernel.

    Within a turn of [0, 2 pi) the remainder is x or x + 2 pi, found without the division
    (compiled, fmod costs 30 ns where the comparisons cost 5).
    """
    if 0.0 < x < TWO_PI:
        return x
    if -TWO_PI < x < 0.0:
        return x + TWO_PI
    return x % TWO_PI


def expected_spacing(formation: Formation, n: int) -> float:
    """lambda of eq. (2) for n robots evenly spaced in ``formation`` [m]: ``spacing``."""
    if n < 2:
        raise ValueError(f"spacing needs at least two robots, got n={n}")
    return spacing(formation.shape.code, formation.radius, formation.alpha, n)


def spacing(shape: int, radius: float, alpha: float, n: int) -> float:
    """lambda of eq. (2) [m] for n >= 2 robots in a shape ``Shape.code`` of radius R [m]
    and alpha_S [rad]: circle 2 R sin(pi/N); line 2 pi R/(N+1); sector
    2 R sin(alpha_S/(2(N+1))).  A kernel."""
    if shape == CIRCLE_CODE:
        return 2.0 * radius * math.sin(math.pi / n)
    if shape == LINE_CODE:
        return TWO_PI * radius / (n + 1)
    return 2.0 * radius * math.sin(alpha / (2.0 * (n + 1)))


def map_phase(formation: Formation, phase: float, fixed_phase: float = math.pi) -> tuple[float, float]:
    """Reference p_i^ref [m] of a robot whose virtual phase is ``phase``: ``reference_xy``."""
    tx, ty = formation.target
    return reference_xy(formation.shape.code, formation.radius, formation.alpha, tx, ty, phase, fixed_phase)


def reference_xy(
    shape: int, radius: float, alpha: float, tx: float, ty: float, phase: float, fixed_phase: float
) -> tuple[float, float]:
    """Reference p_i^ref [m] of the virtual phase ``phase`` [rad] in a shape ``Shape.code``
    of radius R [m], alpha [rad] and target (tx, ty) [m].  A kernel.

    Circle, eq. (14): phi_i = phi_vi, R_i = R.
    Line, eq. (16): phi_i = alpha_F, R_i = R psi with psi the phase wrapped to
    (-pi, pi] around the fixed node ``fixed_phase`` (the paper puts it at pi: psi = phi_vi).
    Sector, eq. (17): phi_i = psi alpha_S / (2 pi), R_i = R.
    Then p_ref = p_T + R_i [cos phi_i, sin phi_i], eqs. (10)-(11).
    """
    if shape == CIRCLE_CODE:
        ang, rad = phase, radius
    elif shape == LINE_CODE:
        ang, rad = alpha, radius * fixed_psi(phase, fixed_phase)
    else:
        ang, rad = fixed_psi(phase, fixed_phase) * alpha / TWO_PI, radius
    return tx + rad * math.cos(ang), ty + rad * math.sin(ang)


def fixed_psi(phase: float, fixed_phase: float) -> float:
    """psi of eqs. (16)-(17): the phase [rad] wrapped to (-pi, pi] around the fixed node.
    psi = +-pi exactly at the fixed node; the robots on either side of it take the two
    ends of the line or the sector.  A kernel."""
    return wrap(phase - fixed_phase + math.pi)


def reference_tangent(shape: int, alpha: float, phase: float, fixed_phase: float) -> tuple[float, float]:
    """The unit direction in which the reference of ``phase`` (``reference_xy``) moves as
    the phase grows: along the circle, along the line (alpha_F), along the sector's arc
    (alpha_S > 0).  A kernel."""
    if shape == CIRCLE_CODE:
        ang = phase
    elif shape == LINE_CODE:
        return math.cos(alpha), math.sin(alpha)
    else:
        ang = fixed_psi(phase, fixed_phase) * alpha / TWO_PI
    return -math.sin(ang), math.cos(ang)


def even_phases(n: int, fixed_phase: float | None, offset: float = 0.0) -> list[float]:
    """The evenly spaced equilibrium of the virtual system, for tests and checks.

    Without a fixed node: offset + 2 pi i / N.  With one at phi_vl: the N robots
    fill the other N slots of N + 1 evenly spaced nodes, phi_vl + 2 pi i/(N+1).
    """
    if fixed_phase is None:
        return [wrap(offset + TWO_PI * i / n) for i in range(n)]
    return [wrap(fixed_phase + TWO_PI * i / (n + 1)) for i in range(1, n + 1)]


def natural_phase(formation: Formation, xy: tuple[float, float], fixed_phase: float = math.pi) -> float:
    """The phase whose reference lies nearest the robot at ``xy``: ``natural_phase_xy``."""
    tx, ty = formation.target
    return natural_phase_xy(
        formation.shape.code, formation.radius, formation.alpha, tx, ty, xy[0], xy[1], fixed_phase
    )


def natural_phase_xy(
    shape: int, radius: float, alpha: float, tx: float, ty: float, x: float, y: float, fixed_phase: float
) -> float:
    """The phase [rad] whose reference lies nearest a robot at (x, y) [m]: the inverse of
    ``reference_xy`` (same arguments).  A kernel.

    Circle: the bearing from the target, the paper's initial phase (Section IV-B.1).
    Line: the position s = (p - p_T) . [cos alpha_F, sin alpha_F] along the line,
    psi = pi tanh(s / (pi R)) (about s / R near the target, and never past the
    ends), so the robots keep their order along the line and their paths do not cross.
    Sector: the bearing, psi = atan2, as the paper starts it; eq. (17) compresses it
    into the sector keeping the robots' angular order.
    Both are monotone, so two robots never get the same phase by being clipped.
    """
    dx, dy = x - tx, y - ty
    if shape == CIRCLE_CODE:
        return math.atan2(dy, dx)
    if shape == LINE_CODE:
        along = dx * math.cos(alpha) + dy * math.sin(alpha)
        psi = math.pi * math.tanh(along / (math.pi * radius))
    else:
        psi = math.atan2(dy, dx)
    return wrap(psi + fixed_phase - math.pi)


def joining_phase(bearing: float, phases: list[float], fixed_phase: float | None) -> float:
    """The phase of a robot entering a formation.

    The paper's natural initial phase is the bearing of the vehicle from the
    target, and it is kept when it is free: at least delta = pi / (n + 1) from
    every phase in use (the fixed node included; n counts them and the robot),
    about half the spacing the formation will settle to. Otherwise the robot
    takes the point of the gap that holds its bearing nearest to the bearing and
    delta from both ends (the gap's middle if the gap is narrower than 2 delta).
    So it never takes a slot already taken, and it never goes around to the far
    side of the circle, which would send it across the formation.
    """
    nodes = sorted(p % TWO_PI for p in [*phases, *([fixed_phase] if fixed_phase is not None else [])])
    if not nodes:
        return wrap(bearing)
    delta = math.pi / (len(nodes) + 2)
    b = bearing % TWO_PI
    for k, start in enumerate(nodes):
        end = nodes[k + 1] if k + 1 < len(nodes) else nodes[0] + TWO_PI
        if start <= b < end:
            offset = b - start
        elif start <= b + TWO_PI < end:
            offset = b + TWO_PI - start
        else:
            continue
        width = end - start
        if width <= 2.0 * delta:
            return wrap(start + width / 2.0)
        return wrap(start + min(max(offset, delta), width - delta))
    return wrap(bearing)  # unreachable: the gaps cover the circle
