"""Virtual-phase laws on the virtual system alone (ideal tracking): their equilibria and
convergence against closed forms and docs/formation-laws.md ("Why the default differs")."""

from __future__ import annotations

import math
import random

import pytest

from uavswarm.agent.config import AgentConfig
from uavswarm.agent.lawspec import load_law
from uavswarm.core.formation import TWO_PI, Formation, Shape, map_phase, wrap
from uavswarm.core.lawapi import MAX_PREDICTION, Heard
from uavswarm.core.laws import (
    DEFAULT_LAW,
    START_TIE,
    LawName,
    PhaseLaw,
    kuramoto_rate,
    ring_rate,
    separated_start_phase,
)
from uavswarm.core.metrics import spacing


def integrate(
    law: PhaseLaw, phases: list[float], formation: Formation, seconds: float, dt: float = 0.01
) -> list[float]:
    """All-to-all virtual system with ideal tracking (each robot hears every other)."""
    fixed = law.fixed_phase(formation)
    ph = list(phases)
    for _ in range(int(seconds / dt)):
        rates = [
            law.rate(i + 1, ph[i], [Heard(j + 1, ph[j], 0.0, 0.0) for j in range(len(ph)) if j != i], fixed)
            for i in range(len(ph))
        ]
        ph = [wrap(p + dt * r) for p, r in zip(ph, rates, strict=True)]
    return ph


def final_spread(law: PhaseLaw, n: int, shape: Shape, seed: int, seconds: float = 60.0) -> float:
    rng = random.Random(seed)
    alpha = {Shape.CIRCLE: 0.0, Shape.LINE: math.pi / 4, Shape.SECTOR: 3 * math.pi / 2}[shape]
    f = Formation(shape=shape, radius=0.8, alpha=alpha)
    ph = integrate(law, [rng.uniform(-math.pi, math.pi) for _ in range(n)], f, seconds)
    fixed = law.fixed_phase(f)
    refs = [map_phase(f, p, fixed if fixed is not None else math.pi) for p in ph]
    return spacing(f, refs).spread


def test_the_default_law_is_one_set_of_parameters() -> None:
    """A bare PhaseLaw() (the default of AgentConfig and the simulators) is the law that
    `--law ring-unrolled` names: the same gain, speed bound, prediction and pairs."""
    assert PhaseLaw() == PhaseLaw.named(DEFAULT_LAW) == load_law(DEFAULT_LAW.value)
    assert AgentConfig(id=1).law == PhaseLaw()
    assert (PhaseLaw().gain, PhaseLaw().max_speed, PhaseLaw().hops) == (12.0, 0.3, 4)


@pytest.mark.parametrize("n", [3, 4, 5, 6])
@pytest.mark.parametrize("shape", list(Shape))
def test_default_law_spreads_evenly(n: int, shape: Shape) -> None:
    for seed in range(3):
        assert final_spread(PhaseLaw(), n, shape, seed, seconds=20.0) < 0.01


def test_paper_law_as_printed_leaves_n4_circle_uneven() -> None:
    """floor(|N_i|/2) = 1 harmonic for N = 4 admits unbalanced equilibria."""
    spreads = [final_spread(PhaseLaw.named(LawName.PAPER), 4, Shape.CIRCLE, seed) for seed in range(8)]
    assert max(spreads) > 0.5


def test_paper_law_counting_self_reaches_even_n4_circle() -> None:
    spreads = [final_spread(PhaseLaw.named(LawName.PAPER_SELF), 4, Shape.CIRCLE, seed) for seed in range(8)]
    assert max(spreads) < 0.01


def test_kuramoto_harmonic_bound() -> None:
    # One neighbour, as printed: floor(1/2) = 0 harmonics, no motion.
    assert kuramoto_rate(0.3, [0.1], None, count_self=False) == 0.0
    # Counting self: floor(2/2) = 1 harmonic: sin(0.2).
    assert kuramoto_rate(0.3, [0.1], None, count_self=True) == pytest.approx(math.sin(0.2))
    # No neighbour keeps the phase (eq. 13 divides by |N_i|).
    assert kuramoto_rate(0.3, [], None, count_self=True) == 0.0


def test_kuramoto_rate_is_the_printed_sum_of_sines() -> None:
    # Eq. (13) term by term, sin(m d) / m, against the kernel's turned sines: up to 32
    # harmonics (N = 64), with and without the fixed node of eq. (15).
    rng = random.Random(5)
    for nodes in (2, 3, 8, 17, 64):
        own = rng.uniform(-math.pi, math.pi)
        phases = [rng.uniform(-math.pi, math.pi) for _ in range(nodes - 1)]
        for fixed in (None, rng.uniform(-math.pi, math.pi)):
            for count_self in (False, True):
                heard = phases + ([fixed] if fixed is not None else [])
                harmonics = (len(heard) + 1) // 2 if count_self else len(heard) // 2
                printed = sum(
                    math.sin(m * (own - p)) / m for p in heard for m in range(1, harmonics + 1)
                ) / len(heard)
                got = kuramoto_rate(own, phases, fixed, count_self=count_self)
                assert abs(got - printed) < 1e-12, (nodes, fixed, count_self)


def test_ring_rate_moves_to_midpoint() -> None:
    # Ahead at +1.0, behind at -0.4: midpoint offset (1.0 - 0.4) / 2 = 0.3.
    assert ring_rate(1, 0.0, [(2, 1.0), (3, -0.4)], None) == pytest.approx(0.3)
    # One neighbour: toward the antipode.
    assert ring_rate(1, 0.0, [(2, 1.0)], None) == pytest.approx(1.0 - math.pi)
    assert ring_rate(1, 0.0, [], None) == 0.0


def test_ring_rate_orders_equal_phases_by_id() -> None:
    # Two robots on the same phase are pushed apart in opposite directions.
    a = ring_rate(1, 0.5, [(2, 0.5)], None)
    b = ring_rate(2, 0.5, [(1, 0.5)], None)
    assert a == pytest.approx(-math.pi) and b == pytest.approx(math.pi)


def test_unrolled_fixed_node_is_perpendicular_to_line() -> None:
    f = Formation(shape=Shape.LINE, radius=0.8, alpha=0.3)
    fixed = PhaseLaw().fixed_phase(f)
    assert fixed is not None
    assert math.cos(fixed - (0.3 + math.pi / 2)) == pytest.approx(1.0)
    assert PhaseLaw.named(LawName.RING).fixed_phase(f) == pytest.approx(math.pi)
    assert PhaseLaw().fixed_phase(Formation(shape=Shape.CIRCLE, radius=1.0)) is None


def test_ring_keeps_cyclic_order() -> None:
    rng = random.Random(7)
    f = Formation(shape=Shape.LINE, radius=0.8, alpha=math.pi / 4)
    start = sorted(rng.uniform(-math.pi, math.pi) for _ in range(6))
    end = integrate(PhaseLaw(), start, f, 5.0)
    order_start = sorted(range(6), key=lambda i: start[i] % TWO_PI)
    rot = sorted(range(6), key=lambda i: end[i] % TWO_PI)
    k = rot.index(order_start[0])
    assert rot[k:] + rot[:k] == order_start


def test_law_gain_validation() -> None:
    with pytest.raises(ValueError, match="gain"):
        PhaseLaw(gain=0.0)


def integrate_delayed(
    law: PhaseLaw, phases: list[float], formation: Formation, seconds: float, delay: int, dt: float = 0.01
) -> list[float]:
    """As ``integrate``, but each robot hears (phase, applied rate) ``delay`` ticks old,
    as the agent does over a late radio, and applies the law's rate bound."""
    fixed = law.fixed_phase(formation)
    limit = law.max_rate(formation)
    ph = list(phases)
    sent: list[tuple[list[float], list[float]]] = []
    for _ in range(int(seconds / dt)):
        heard = sent[-1 - delay] if len(sent) > delay else None
        rates = []
        for i in range(len(ph)):
            peers = []
            if heard is not None:
                was, rate = heard
                age = delay * dt
                peers = [Heard(j + 1, was[j], rate[j], age) for j in range(len(ph)) if j != i]
            rates.append(max(-limit, min(limit, law.rate(i + 1, ph[i], peers, fixed))))
        ph = [wrap(p + dt * r) for p, r in zip(ph, rates, strict=True)]
        sent.append((ph, rates))
    return ph


def gaps(law: PhaseLaw, formation: Formation, phases: list[float]) -> list[float]:
    """The gaps between consecutive virtual nodes, the fixed node included [rad]."""
    fixed = law.fixed_phase(formation)
    assert fixed is not None
    nodes = sorted((p - fixed) % TWO_PI for p in phases)
    return [b - a for a, b in zip([0.0, *nodes], [*nodes, TWO_PI], strict=True)]


def test_heard_phase_is_extrapolated_by_its_age() -> None:
    assert PhaseLaw(predicts=False).predicted(0.5, 0.2, 0.1) == 0.5  # --no-predict-phases
    law = PhaseLaw()  # the default law predicts
    assert law.predicts and PhaseLaw.named(LawName.RING_UNROLLED).predicts
    assert not PhaseLaw.named(LawName.RING).predicts
    assert law.predicted(0.5, 0.2, 0.1) == pytest.approx(0.52)
    assert law.predicted(3.1, 1.0, 0.1) == pytest.approx(wrap(3.2))
    assert law.predicted(0.5, 0.2, -1.0) == 0.5  # a state from the future is taken as is
    assert law.predicted(0.5, 0.2, 10.0) == pytest.approx(0.5 + 0.2 * MAX_PREDICTION)
    assert PhaseLaw.named(LawName.PAPER).predicted(0.5, 0.2, 0.1) == 0.5  # as printed


def test_latency_locks_two_close_phases_unless_extrapolated() -> None:
    """With 50 ms old phases, two robots 0.01 rad apart each see the other on the wrong
    side, turn back, and stay locked together; read at the present they separate."""
    f = Formation(shape=Shape.LINE, radius=0.8, alpha=math.pi / 4)
    start = [0.3, 0.31, 1.5, -2.0]
    raw = PhaseLaw(predicts=False)
    assert min(gaps(raw, f, integrate_delayed(raw, start, f, 10.0, delay=5))) < 0.01
    even = TWO_PI / 5
    predicting = PhaseLaw()
    got = gaps(predicting, f, integrate_delayed(predicting, start, f, 10.0, delay=5))
    assert max(abs(g - even) for g in got) < 0.02


def test_tied_start_phases_end_a_quarter_gap_apart_higher_id_ahead() -> None:
    """Two robots at one phase (a circle: n = 2 nodes, delta = pi/4): each moves delta/2."""
    delta = math.pi / 4
    assert separated_start_phase(2, 0.5, [(1, 0.5)], None) == pytest.approx(0.5 + delta / 2)
    assert separated_start_phase(1, 0.5, [(2, 0.5)], None) == pytest.approx(0.5 - delta / 2)
    # Within START_TIE is a tie too, ordered by id whatever the sign of the gap.
    assert separated_start_phase(1, 0.5 + START_TIE / 2, [(2, 0.5)], None) < 0.5


def test_near_start_phases_keep_their_order_and_far_ones_stay() -> None:
    delta = math.pi / 4
    # 0.1 apart, the lower phase has the higher id: the order by phase is kept.
    lo = separated_start_phase(5, 0.0, [(1, 0.1)], None)
    hi = separated_start_phase(1, 0.1, [(5, 0.0)], None)
    assert lo == pytest.approx(-(delta - 0.1) / 2) and hi == pytest.approx(0.1 + (delta - 0.1) / 2)
    assert hi - lo == pytest.approx(delta)
    assert separated_start_phase(1, 0.0, [(2, 1.0), (3, -2.0)], None) == 0.0
    # Across the wrap at pi on a circle.
    assert separated_start_phase(1, math.pi - 0.01, [(2, -math.pi + 0.01)], None) < math.pi - 0.01


def test_start_phase_is_never_pushed_past_the_end_of_a_line() -> None:
    """A line's phase next to the fixed node stays on its side (no jump to the other end)."""
    fixed = math.pi
    ahead = separated_start_phase(2, math.pi - 0.01, [(1, math.pi - 0.02)], fixed)
    assert wrap(ahead - fixed) == pytest.approx(-START_TIE)
    behind = separated_start_phase(1, math.pi - 0.02, [(2, math.pi - 0.01)], fixed)
    assert behind == pytest.approx(math.pi - 0.02 - (math.pi / 6 - 0.01) / 2)


def test_start_phase_breaks_the_tie_of_the_paper_block_line() -> None:
    """The 2 x 2 paper block under a line at pi/4: robots 2 and 3 stand at one point along
    it; the default law gives them distinct start phases, robot 3 ahead; the paper's law
    keeps the bearing."""
    f = Formation(Shape.LINE, 0.8, math.pi / 4)
    block = {1: (0.075, 0.1), 2: (0.075, 0.55), 3: (0.525, 0.1), 4: (0.525, 0.55)}
    law = PhaseLaw()
    start = {
        i: law.start_phase(f, i, xy, [(j, p) for j, p in block.items() if j != i]) for i, xy in block.items()
    }
    plain = {i: law.initial_phase(f, xy) for i, xy in block.items()}
    assert plain[2] == pytest.approx(plain[3], abs=1e-12)
    delta = math.pi / (2 * 5)
    assert start[3] - start[2] >= delta - 1e-9
    assert sorted(start, key=start.__getitem__) == [1, 2, 3, 4]
    paper = PhaseLaw.named(LawName.PAPER)
    assert paper.start_phase(f, 2, block[2], [(3, block[3])]) == paper.initial_phase(f, block[2])


def _even(n: int, fixed: float | None) -> list[float]:
    """n robots evenly spaced on the ring (with the fixed node as node n + 1 when given)."""
    nodes = n if fixed is None else n + 1
    base = 0.0 if fixed is None else fixed
    return [wrap(base + TWO_PI * (k + 1) / nodes) for k in range(n)]


@pytest.mark.parametrize("fixed", [None, math.pi, 0.7])
@pytest.mark.parametrize("hops", [1, 2, 4, 16])
def test_further_pairs_keep_the_even_ring_at_rest(fixed: float | None, hops: int) -> None:
    ph = _even(12, fixed)
    for i, p in enumerate(ph):
        peers = [(j + 1, q) for j, q in enumerate(ph) if j != i]
        assert ring_rate(i + 1, p, peers, fixed, hops) == pytest.approx(0.0, abs=1e-12)


def test_further_pairs_speed_up_the_slow_mode_of_a_sector() -> None:
    """N = 16 in a sector, every robot hearing every other: the gaps' slowest mode
    decays as k (pi / 17)^2 / 2 with the nearest pair alone (20 s at k = 3)."""
    f = Formation(shape=Shape.SECTOR, radius=0.8, alpha=3 * math.pi / 2)
    fixed = PhaseLaw().fixed_phase(f)
    assert fixed is not None
    even = _even(16, fixed)
    # The slow mode: everyone displaced by a half sine along the path.
    start = [wrap(p + 0.3 * math.sin(math.pi * (k + 1) / 17)) for k, p in enumerate(even)]

    def error_after(hops: int) -> float:
        law = PhaseLaw(gain=3.0, hops=hops, max_speed=None)
        end = integrate(law, start, f, 10.0)
        return max(abs(wrap(a - b)) for a, b in zip(end, even, strict=True))

    one, four = error_after(1), error_after(4)
    assert one > 0.3 * 0.5  # nearest pairs: exp(-10 / 20) of the displacement is left
    assert four < 0.3 * 0.05  # with 4 pairs, less than 5 % of it


def test_further_pairs_stop_at_the_fixed_node() -> None:
    """A robot beside a line's middle hears the next robot ahead and one behind; the
    fixed node (the line's ends) is the second node ahead only if those between are
    heard, which the robot cannot know: it is not paired (the ring law's rate)."""
    fixed = 2.356
    own = -0.601
    peers = [(1, -1.341), (4, -0.971), (9, -0.232)]
    assert ring_rate(8, own, peers, fixed, 4) == pytest.approx(ring_rate(8, own, peers, fixed, 1))


def test_further_pairs_never_drive_a_robot_onto_its_nearest_node() -> None:
    """The robot just ahead of the fixed node misses the robot between (not heard): the
    further pairs pull it back, but never past half its gap to the fixed node."""
    fixed = math.pi
    own = wrap(fixed + 0.05)  # 0.05 rad ahead of the fixed node
    ahead = [(k + 2, wrap(own + 0.4 * k)) for k in range(1, 5)]
    behind = [(k + 10, wrap(fixed - 0.3 * k)) for k in range(1, 5)]  # beyond the fixed node
    rate = ring_rate(1, own, ahead + behind, fixed, 4)
    assert rate >= (0.4 - 0.05) / 2.0 - 0.05 / 2.0 - 1e-12
    assert rate > 0.0  # away from the fixed node


def test_hops_must_be_in_range() -> None:
    with pytest.raises(ValueError, match="hops"):
        PhaseLaw(hops=0)
    for kuramoto in (LawName.PAPER, LawName.PAPER_SELF):
        # Built in Python as on the command line (--law-param hops=3 is refused there).
        with pytest.raises(ValueError, match=f"law {kuramoto.value} reads no hops .*got hops=3"):
            PhaseLaw(kuramoto, hops=3)
        assert PhaseLaw.named(kuramoto).hops == 1
    assert PhaseLaw.named(LawName.RING).hops == 1
    assert PhaseLaw.named(LawName.RING_UNROLLED).hops == 4
