"""The virtual-phase laws' formulas as scalar kernels (Section IV-A): the built-in laws'
phase rates, eqs. (13) and (15) and the ring laws, and their start phases.

Plain functions of floats, ints, bools and sequences of floats (lists in the agent, 1-D
float64 arrays in the compiled simulator), in the subset numba compiles in nopython
mode: no objects, no allocation; scratch is passed in.  The agent runs them as
Python (core/laws.py gives them its arguments); the simulator compiles them
(sim/kernels.py), so both run the same code.  Angles in radians, rates in rad/s.
"""

from __future__ import annotations

import math

from uavswarm.core.formation import TWO_PI, mod_2pi, natural_phase_xy, wrap
from uavswarm.core.kerneltypes import Floats, MutableFloats

START_TIE = 1e-3
"""Start phases closer than this [rad] count as tied and are ordered by id (``start_phase``)."""


def phase_rate(
    kuramoto: bool,
    count_self: bool,
    gain: float,
    hops: int,
    own_id: float,
    own_phase: float,
    ids: Floats,
    phases: Floats,
    count: int,
    fixed_phase: float,
    has_fixed: bool,
    fronts: MutableFloats,
    backs: MutableFloats,
) -> float:
    """``PhaseLaw.rate`` [rad/s] of robot ``own_id`` at ``own_phase`` [rad] from the first
    ``count`` heard ``ids`` and phases (already read as the law reads them), the fixed node
    when ``has_fixed``; ``fronts`` and ``backs`` are scratch of ``hops`` floats.  A kernel."""
    if kuramoto:
        return gain * kuramoto_rate_of(own_phase, phases, count, fixed_phase, has_fixed, count_self)
    return gain * ring_rate_of(
        own_id, own_phase, ids, phases, count, fixed_phase, has_fixed, hops, fronts, backs
    )


def kuramoto_rate_of(
    own_phase: float,
    phases: Floats,
    count: int,
    fixed_phase: float,
    has_fixed: bool,
    count_self: bool,
) -> float:
    """Eq. (13) (circle) or eq. (15) (with the fixed node at ``fixed_phase`` when
    ``has_fixed``), as printed, over the first ``count`` heard phases [rad]; [rad/s] at gain 1.

    With ``count_self`` the harmonic bound is floor((|N_i*| + 1) / 2).  A robot
    with no neighbour keeps its phase: eq. (13) divides by |N_i|.  A kernel.

    sin(m d) is sin((m - 1) d + d) by the angle-addition formulas, from the sine and
    cosine of d: one sine-cosine pair per node instead of one sine per node and
    harmonic, the same sums to a few units in the last place (the sines were a fifth
    of a compiled study cell of the printed law at N = 8).
    """
    nodes = count + (1 if has_fixed else 0)
    harmonics = (nodes + 1) // 2 if count_self else nodes // 2
    if harmonics == 0:
        return 0.0
    total = 0.0
    for k in range(nodes):
        diff = own_phase - (phases[k] if k < count else fixed_phase)
        s1, c1 = math.sin(diff), math.cos(diff)
        s, c = 0.0, 1.0
        for m in range(1, harmonics + 1):
            s, c = s * c1 + c * s1, c * c1 - s * s1  # sin(m diff), cos(m diff)
            total += s / m
    return total / nodes


def ring_rate_of(
    own_id: float,
    own_phase: float,
    ids: Floats,
    phases: Floats,
    count: int,
    fixed_phase: float,
    has_fixed: bool,
    hops: int,
    fronts: MutableFloats,
    backs: MutableFloats,
) -> float:
    """Move toward the midpoint of the nearest node ahead and behind: (gap_a - gap_b)/2 [rad/s
    at gain 1], over the first ``count`` heard ``ids`` and ``phases`` [rad] and the fixed
    node at ``fixed_phase`` when ``has_fixed``.  A kernel; ``fronts`` and ``backs`` are
    scratch of ``hops`` floats.

    With ``hops`` h > 1 the m-th nearest node ahead and behind, for 2 <= m <= h,
    add (a_m - b_m) / (2 m), where a_m and b_m are the phase distances forward and
    backward to them: the nodes less than pi ahead count as ahead, the others as
    behind, and a pair counts only while the robot hears m robots on both sides
    before the fixed node: a line or a sector is a path between its two ends, and
    the robots beyond the fixed node are at the other end of it.  Every term is
    zero in the evenly spaced ring, so the equilibrium is the ring law's;
    linearised, mode q of the gaps decays at sum_m (1 - cos(m q)) / m instead of
    1 - cos q, about h (h + 1) / 2 times faster for the slow modes that limit
    large N.  The further pairs together are bounded to
    [-gap_behind / 2, gap_ahead / 2], so that they never drive a robot onto its
    nearest node: a robot that misses a robot between it and the fixed node
    would otherwise be pushed through the fixed node, where its reference jumps
    to the other end of the line.

    Ties of equal phase are ordered by id, the fixed node counting as the
    largest id, so every robot orders the nodes alike.
    """
    if count == 0 and not has_fixed:
        return 0.0
    ahead = behind = TWO_PI
    # The robots ahead (less than pi, and before the fixed node) and behind (from pi on,
    # and past the fixed node): the h nearest of each side, kept sorted in the scratch.
    fix = mod_2pi(fixed_phase - own_phase) if has_fixed else 0.0
    front_below = min(math.pi, fix) if has_fixed else math.pi
    back_above = fix if has_fixed else -1.0
    n_front = n_back = 0
    for k in range(count):
        forward = mod_2pi(phases[k] - own_phase)
        if forward == 0.0 and ids[k] < own_id:
            forward = TWO_PI  # same phase, lower id: it sits just behind us
        ahead = min(ahead, forward)
        behind = min(behind, TWO_PI - forward)
        if hops > 1:
            if forward < front_below:
                n_front = _keep_smallest(fronts, n_front, hops, forward)
            elif forward >= math.pi and forward > back_above:
                n_back = _keep_smallest(backs, n_back, hops, TWO_PI - forward)
    if has_fixed:
        ahead = min(ahead, fix)
        behind = min(behind, TWO_PI - fix)
    rate = (ahead - behind) / 2.0
    if hops > 1:
        further = 0.0
        for m in range(2, min(hops, n_front, n_back) + 1):
            further += (fronts[m - 1] - backs[m - 1]) / (2.0 * m)
        rate += min(max(further, -behind / 2.0), ahead / 2.0)
    return rate


def _keep_smallest(kept: MutableFloats, seen: int, size: int, value: float) -> int:
    """Insert ``value`` into ``kept``, the smallest ``size`` of the ``seen`` values so far in
    ascending order; returns ``seen + 1``.  A kernel."""
    j = seen if seen < size else size - 1
    if seen >= size and value >= kept[j]:
        return seen + 1
    while j > 0 and kept[j - 1] > value:
        kept[j] = kept[j - 1]
        j -= 1
    kept[j] = value
    return seen + 1


def initial_phase_xy(
    unrolled: bool,
    shape: int,
    radius: float,
    alpha: float,
    tx: float,
    ty: float,
    x: float,
    y: float,
    fixed_phase: float,
) -> float:
    """``PhaseLaw.initial_phase`` [rad] of a robot at (x, y) [m] (the formation's arguments as
    ``natural_phase_xy`` takes them): ``natural_phase_xy`` for ``ring-unrolled``
    (``unrolled``), else the bearing from the target.  A kernel."""
    if unrolled:
        return natural_phase_xy(shape, radius, alpha, tx, ty, x, y, fixed_phase)
    return math.atan2(y - ty, x - tx)


def separated_start_of(
    own_id: float,
    own_phase: float,
    ids: Floats,
    phases: Floats,
    count: int,
    fixed_phase: float,
    has_fixed: bool,
) -> float:
    """A start phase [rad] moved away from the first ``count`` heard start phases that
    nearly tie with it (their senders' ``ids``), the fixed node at ``fixed_phase`` when
    ``has_fixed``.  A kernel.

    delta is a quarter of the even gap, pi / (2 n) for n virtual nodes (the robots
    heard, this one and the fixed node).  Each peer phase within delta pushes this
    one away by half the shortfall, (delta - |gap|) / 2, in the direction of the
    gap, so that two robots alone end delta apart and keep their order; gaps under
    START_TIE count as ties, and the robot with the higher id goes ahead (as
    ``ring_rate`` orders equal phases).  Every robot evaluates this alike from the
    same positions.  For line and sector the phase stays on its side of the fixed
    node: it is never pushed past the end of the shape.
    """
    if count == 0:
        return own_phase
    nodes = count + 1 + (1 if has_fixed else 0)
    delta = math.pi / (2 * nodes)
    ref = fixed_phase if has_fixed else math.pi
    push = 0.0
    for k in range(count):
        gap = wrap(own_phase - phases[k])
        if abs(gap) < delta:
            side = math.copysign(1.0, gap) if abs(gap) > START_TIE else (1.0 if own_id > ids[k] else -1.0)
            push += side * (delta - abs(gap)) / 2.0
    psi = wrap(own_phase - ref + math.pi) + push
    if has_fixed:
        psi = min(math.pi - START_TIE, max(-math.pi + START_TIE, psi))
    return wrap(psi + ref - math.pi)
