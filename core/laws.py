"""Virtual-phase laws of the formation generator (Section IV-A), selectable by name.

A law gives d(phi_vi)/dt from the robot's own phase and the phases it hears; it
also says where the fixed virtual node vl of the line and the sector sits.
Pure functions of their arguments: no clock, no I/O.

- ``paper``: eq. (13) / (15) exactly as printed (harmonics 1..floor(|N_i*|/2),
  |N_i*| counting the neighbours and, for line and sector, the fixed node at pi).
- ``paper-self``: the same with the harmonic bound counting the robot itself,
  floor((|N_i*| + 1)/2); the printed bound leaves non-even equilibria for even N
  (two antipodal pairs at N = 4), this one gives the paper's lambda = 1.131 m for
  N = 4 and 1.386 m for N = 3.
- ``ring``: each node moves toward the midpoint of the nearest node ahead and the
  nearest node behind among the phases it hears (fixed node included):
  dphi_i = k (gap_ahead - gap_behind) / 2; it keeps the cyclic order of the nodes
  and its equilibrium is even spacing as long as ring neighbours hear each other.
- ``ring-unrolled`` (the default): the ring law with the line's fixed node placed
  perpendicular to the line, at alpha_F + pi/2, so that a circle becomes a line
  by unrolling it instead of sending the two robots beside pi across the
  formation to opposite ends, and with the 2nd to 4th nearest
  nodes ahead and behind paired too (``PhaseLaw.hops``), which forms large N
  lines and sectors about ten times faster.  See docs/formation-laws.md.
  It reads each heard phase as extrapolated to the present by the phase rate
  its sender applied and the age of the message (``PhaseLaw.predicted``); the
  other three read it as heard.

The formulas are the scalar kernels of core/lawkernels.py, which the simulator
compiles; the functions here give them the agent's arguments.

``FormationLaw`` is the interface the runtime calls (docs/extending.md); ``PhaseLaw``
implements it for these four, and a law from outside implements it too
(agent/lawspec.py loads one).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

from uavswarm.core.formation import TWO_PI, Formation, Shape
from uavswarm.core.lawapi import Heard, extrapolated, max_rate
from uavswarm.core.lawkernels import (
    START_TIE,
    initial_phase_xy,
    kuramoto_rate_of,
    phase_rate,
    ring_rate_of,
    separated_start_of,
)

PAPER_FIXED_PHASE = math.pi
"""phi_vl = pi, the paper's fixed virtual node (Section IV-B.2)."""


class LawName(StrEnum):
    PAPER = "paper"
    PAPER_SELF = "paper-self"
    RING = "ring"
    RING_UNROLLED = "ring-unrolled"


DEFAULT_LAW = LawName.RING_UNROLLED

DEFAULT_GAINS = {
    LawName.PAPER: 1.0,
    LawName.PAPER_SELF: 1.0,
    LawName.RING: 1.0,
    # Where the vehicles set the pace (N <= 8) k hardly matters: k = 1 takes
    # > 15 s to bring N = 6 lines and sectors within 5 %, k = 3 < 10 s, k = 6 and
    # 12 the same.  Where the phases do (the gaps' consensus over a ring of 32 or
    # 64, whose slowest mode decays as k), k = 12 forms a circle of 32 from the
    # bunched start in 24 s instead of 28 s at k = 6 (and no faster at k = 16-24),
    # and lines and sectors of 64 from random hover positions in at most 124 s and
    # 130 s instead of 162 s and 220 s (docs/formation-laws.md).  The ring's
    # fastest mode, 2.7 k /s with four pairs, leaves forward Euler stable below
    # 0.06 s ticks; with 50 ms of radio latency the study's formations still settle.
    LawName.RING_UNROLLED: 12.0,
}

DEFAULT_MAX_SPEED: dict[LawName, float | None] = {
    LawName.PAPER: None,
    LawName.PAPER_SELF: None,
    LawName.RING: None,
    # The references move at most 0.3 m/s: robots that start far apart, out of
    # radio range, can otherwise see their references swept past each other faster
    # than the vehicles follow (docs/formation-laws.md).
    LawName.RING_UNROLLED: 0.3,
}


DEFAULT_HOPS = {
    LawName.PAPER: 1,
    LawName.PAPER_SELF: 1,
    LawName.RING: 1,
    # Nearest-neighbour gaps alone spread a disturbance over the ring like heat along
    # a rod: with a fixed node (line, sector) the slowest mode decays at
    # k (pi / (N + 1))^2 / 2, 5 s at N = 16 (k = 12).  Pairs further out, as far as
    # the robot hears them on both sides, speed it up (``ring_rate``).
    LawName.RING_UNROLLED: 4,
}

DEFAULT_PREDICTS = {
    LawName.PAPER: False,
    LawName.PAPER_SELF: False,
    LawName.RING: False,
    # A heard phase is latency seconds old.  Two robots whose phases are within
    # (rate x latency) of each other each see the other on the wrong side and
    # turn back, so the pair locks together instead of separating: read the phase
    # extrapolated to now.  Over a radio without latency or loss every state is
    # fresh and the law is unchanged.  On 48 disturbed cells of the study (20 % loss,
    # 50 ms latency, gusts; 50 seeds) the worst spread is 15 % with it, 598 % without.
    LawName.RING_UNROLLED: True,
}

MAX_HOPS = 16
"""The most node pairs a ring law may use (``PhaseLaw.hops``)."""


@dataclass(frozen=True, slots=True)
class PhaseLaw:
    """The four built-in virtual-phase laws (a ``FormationLaw``) and their gain.

    ``gain`` is k of the ring laws [1/s]; the Kuramoto laws use it as a
    multiplier of eq. (13) (1.0 is the paper's law).
    """

    name: LawName = DEFAULT_LAW
    gain: float = DEFAULT_GAINS[DEFAULT_LAW]
    max_speed: float | None = DEFAULT_MAX_SPEED[DEFAULT_LAW]
    """Bound on the speed of the reference the phase moves [m/s]: |dphi/dt| <= max_speed / R.
    None: unbounded, as in the paper."""
    predicts: bool = DEFAULT_PREDICTS[DEFAULT_LAW]
    """Extrapolate each heard phase to the present (``predicted``); False: use it as heard."""
    hops: int = DEFAULT_HOPS[DEFAULT_LAW]
    """The ring laws' pairs of nodes: 1 is the nearest node ahead and behind only; h > 1
    adds the m-th nearest ahead and behind for m <= h where it hears both (``ring_rate``)."""

    @classmethod
    def named(cls, name: LawName | str, gain: float | None = None) -> PhaseLaw:
        """The law ``name`` with its default gain and speed bound unless ``gain`` is given."""
        law = LawName(name)
        return cls(
            law,
            DEFAULT_GAINS[law] if gain is None else gain,
            DEFAULT_MAX_SPEED[law],
            DEFAULT_PREDICTS[law],
            DEFAULT_HOPS[law],
        )

    def __post_init__(self) -> None:
        if not (math.isfinite(self.gain) and self.gain > 0.0):
            raise ValueError(f"law gain must be positive and finite, got {self.gain}")
        if self.max_speed is not None and not (math.isfinite(self.max_speed) and self.max_speed > 0.0):
            raise ValueError(f"law max_speed must be positive and finite, got {self.max_speed}")
        if not 1 <= self.hops <= MAX_HOPS:
            raise ValueError(f"law hops must be in [1, {MAX_HOPS}], got {self.hops}")
        if self.kuramoto and self.hops != DEFAULT_HOPS[self.name]:
            # Set, it would change nothing: eqs. (13) and (15) sum over every neighbour heard.
            raise ValueError(
                f"law {self.name} reads no hops (its sum is over every neighbour heard), got hops={self.hops}"
            )

    def max_rate(self, formation: Formation) -> float:
        """The bound on |dphi/dt| [rad/s] (inf when unbounded): ``max_rate``."""
        return max_rate(self, formation)

    def predicted(self, phase: float, rate: float, age: float) -> float:
        """A heard phase [rad] as this law reads it: ``extrapolated`` if it predicts,
        else as heard.  ``rate`` [rad/s] is the phase rate its sender applied to reach
        ``phase`` and ``age`` [s] how long ago it started to hold it."""
        return extrapolated(phase, rate, age) if self.predicts else phase

    def initial_phase(self, formation: Formation, xy: tuple[float, float]) -> float:
        """The phase of a robot at ``xy`` when a formation starts while it hovers:
        ``initial_phase_xy``.

        The paper's laws take the bearing from the target (Section IV-B); the
        default law takes ``natural_phase``, the phase whose reference is nearest the
        robot, which for the line keeps the robots' order along it.
        """
        fixed = self.fixed_phase(formation)
        tx, ty = formation.target
        return initial_phase_xy(
            self.name is LawName.RING_UNROLLED,
            formation.shape.code,
            formation.radius,
            formation.alpha,
            tx,
            ty,
            xy[0],
            xy[1],
            math.pi if fixed is None else fixed,
        )

    def start_phase(
        self,
        formation: Formation,
        own_id: int,
        xy: tuple[float, float],
        peers_xy: Sequence[tuple[int, tuple[float, float]]],
    ) -> float:
        """``initial_phase`` with near ties broken, given the hovering peers it hears (id, x-y).

        The default law computes every heard peer's initial phase as the peer does
        and moves its own away from those nearer than a quarter of the even gap
        (``separated_start_phase``): two robots at the same point along a line, or
        on one ray from the target, would otherwise head for one reference.  The
        paper's laws start from the bearing as printed.
        """
        own = self.initial_phase(formation, xy)
        if self.name is not LawName.RING_UNROLLED or not peers_xy:
            return own
        others = [(i, self.initial_phase(formation, p)) for i, p in peers_xy]
        return separated_start_phase(own_id, own, others, self.fixed_phase(formation))

    def fixed_phase(self, formation: Formation) -> float | None:
        """phi_vl of the fixed virtual node, or None for the circle."""
        if formation.shape is Shape.CIRCLE:
            return None
        if self.name is LawName.RING_UNROLLED and formation.shape is Shape.LINE:
            return math.remainder(formation.alpha + math.pi / 2.0, TWO_PI)
        return PAPER_FIXED_PHASE

    @property
    def kuramoto(self) -> bool:
        """Whether the law is eq. (13) / (15) (``paper``, ``paper-self``), else a ring law."""
        return self.name in (LawName.PAPER, LawName.PAPER_SELF)

    @property
    def unread_parameters(self) -> tuple[str, ...]:
        """The fields this law never reads, which are then not its parameters
        (``law_parameters``): ``hops`` for the Kuramoto laws, whose eqs. (13) and (15) sum
        over every neighbour heard."""
        return ("hops",) if self.kuramoto else ()

    def rate(self, own_id: int, own_phase: float, heard: Sequence[Heard], fixed_phase: float | None) -> float:
        """d(phi_vi)/dt [rad/s] given the neighbours heard, each read as ``predicted``: ``phase_rate``."""
        ids = [h.id for h in heard]
        if self.predicts:
            phases = [extrapolated(h.phase, h.rate, h.age) for h in heard]
        else:
            phases = [h.phase for h in heard]
        return phase_rate(
            self.kuramoto,
            self.name is LawName.PAPER_SELF,
            self.gain,
            self.hops,
            own_id,
            own_phase,
            ids,
            phases,
            len(ids),
            0.0 if fixed_phase is None else fixed_phase,
            fixed_phase is not None,
            [0.0] * self.hops,
            [0.0] * self.hops,
        )


def kuramoto_rate(
    own_phase: float,
    neighbour_phases: Sequence[float],
    fixed_phase: float | None,
    *,
    count_self: bool,
) -> float:
    """Eq. (13) (circle) or eq. (15) (with the fixed node), as printed: ``kuramoto_rate_of``."""
    phases = list(neighbour_phases)
    fixed = 0.0 if fixed_phase is None else fixed_phase
    return kuramoto_rate_of(own_phase, phases, len(phases), fixed, fixed_phase is not None, count_self)


def ring_rate(
    own_id: int,
    own_phase: float,
    neighbours: Sequence[tuple[int, float]],
    fixed_phase: float | None,
    hops: int = 1,
) -> float:
    """The ring law of the (id, phase) pairs heard: ``ring_rate_of``."""
    ids = [float(i) for i, _ in neighbours]
    phases = [p for _, p in neighbours]
    fixed = 0.0 if fixed_phase is None else fixed_phase
    return ring_rate_of(
        own_id,
        own_phase,
        ids,
        phases,
        len(ids),
        fixed,
        fixed_phase is not None,
        hops,
        [0.0] * hops,
        [0.0] * hops,
    )


def separated_start_phase(
    own_id: int, own_phase: float, peers: Sequence[tuple[int, float]], fixed_phase: float | None
) -> float:
    """A start phase moved away from the heard start phases that nearly tie with it:
    ``separated_start_of``."""
    ids = [float(i) for i, _ in peers]
    phases = [p for _, p in peers]
    fixed = 0.0 if fixed_phase is None else fixed_phase
    return separated_start_of(own_id, own_phase, ids, phases, len(ids), fixed, fixed_phase is not None)


__all__ = ["START_TIE", "LawName", "PhaseLaw", "kuramoto_rate", "ring_rate", "separated_start_phase"]
