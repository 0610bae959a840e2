"""Formation mappings (10)-(17) and spacings against their closed forms."""

from __future__ import annotations

import math

import pytest

from uavswarm.core.formation import Formation, Shape, even_phases, expected_spacing, map_phase, wrap
from uavswarm.core.laws import LawName, PhaseLaw
from uavswarm.core.metrics import adjacent_distances, settling_time, spacing


def circle(r: float = 0.8) -> Formation:
    return Formation(shape=Shape.CIRCLE, radius=r)


@pytest.mark.parametrize(
    ("n", "r", "lam"), [(4, 0.8, 1.131), (3, 0.8, 1.386), (5, 0.8, 0.940), (6, 0.8, 0.800)]
)
def test_circle_lambda_closed_form(n: int, r: float, lam: float) -> None:
    assert expected_spacing(circle(r), n) == pytest.approx(2 * r * math.sin(math.pi / n))
    assert expected_spacing(circle(r), n) == pytest.approx(lam, abs=5e-4)


@pytest.mark.parametrize("n", [2, 3, 4, 5, 8])
def test_line_spacing_closed_form(n: int) -> None:
    f = Formation(shape=Shape.LINE, radius=0.8, alpha=math.pi / 4)
    assert expected_spacing(f, n) == pytest.approx(2 * math.pi * 0.8 / (n + 1))
    if n == 4:
        assert expected_spacing(f, n) == pytest.approx(1.005, abs=5e-4)


@pytest.mark.parametrize("n", [2, 3, 4, 6])
def test_sector_chord_closed_form(n: int) -> None:
    a = 3 * math.pi / 2
    f = Formation(shape=Shape.SECTOR, radius=0.8, alpha=a)
    assert expected_spacing(f, n) == pytest.approx(2 * 0.8 * math.sin(a / (2 * (n + 1))))
    if n == 4:
        assert expected_spacing(f, n) == pytest.approx(0.726, abs=5e-4)


def test_circle_mapping_is_eq_14() -> None:
    f = Formation(shape=Shape.CIRCLE, radius=0.8, target=(1.0, -2.0))
    x, y = map_phase(f, math.pi / 3)
    assert (x, y) == pytest.approx((1.0 + 0.8 * math.cos(math.pi / 3), -2.0 + 0.8 * math.sin(math.pi / 3)))


def test_line_mapping_is_eq_16_with_paper_fixed_node() -> None:
    f = Formation(shape=Shape.LINE, radius=0.8, alpha=math.pi / 4)
    x, y = map_phase(f, 1.0)  # R_i = R phi_vi along alpha_F
    assert (x, y) == pytest.approx((0.8 * math.cos(math.pi / 4), 0.8 * math.sin(math.pi / 4)))
    x, y = map_phase(f, -2.0)
    assert (x, y) == pytest.approx((-1.6 * math.cos(math.pi / 4), -1.6 * math.sin(math.pi / 4)))


def test_sector_mapping_is_eq_17() -> None:
    a = 3 * math.pi / 2
    f = Formation(shape=Shape.SECTOR, radius=0.8, alpha=a)
    x, y = map_phase(f, math.pi / 2)
    ang = (math.pi / 2) * a / (2 * math.pi)
    assert (x, y) == pytest.approx((0.8 * math.cos(ang), 0.8 * math.sin(ang)))


@pytest.mark.parametrize("shape", list(Shape))
@pytest.mark.parametrize("n", [2, 3, 4, 5, 6, 9])
@pytest.mark.parametrize("law", list(LawName))
def test_even_virtual_phases_map_to_even_formations(shape: Shape, n: int, law: LawName) -> None:
    alpha = {Shape.CIRCLE: 0.0, Shape.LINE: 0.7, Shape.SECTOR: 3 * math.pi / 2}[shape]
    f = Formation(shape=shape, radius=0.9, alpha=alpha, target=(0.3, -0.2))
    fixed = PhaseLaw.named(law).fixed_phase(f)
    phases = even_phases(n, fixed, offset=0.4)
    refs = [map_phase(f, p, fixed if fixed is not None else math.pi) for p in phases]
    d = adjacent_distances(f, refs)
    lam = expected_spacing(f, n)
    assert len(d) == (n if shape is Shape.CIRCLE and n > 2 else n - 1)
    assert max(abs(x - lam) for x in d) < 1e-9


def test_wrap_range() -> None:
    for a in [-10.0, -math.pi, 0.0, math.pi, 3 * math.pi, 7.5]:
        w = wrap(a)
        assert -math.pi < w <= math.pi
        assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-12)
    assert wrap(math.pi) == pytest.approx(math.pi)
    assert wrap(-math.pi) == pytest.approx(math.pi)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"shape": Shape.CIRCLE, "radius": 0.0}, "radius"),
        ({"shape": Shape.CIRCLE, "radius": math.nan}, "radius"),
        ({"shape": Shape.SECTOR, "radius": 1.0, "alpha": 7.0}, "alpha_S"),
        ({"shape": Shape.LINE, "radius": 1.0, "alpha": math.inf}, "alpha"),
        ({"shape": Shape.CIRCLE, "radius": 1.0, "altitude": -1.0}, "altitude"),
    ],
)
def test_formation_rejects_nonsense(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Formation(**kwargs)  # type: ignore[arg-type]


def test_spacing_error_and_settling() -> None:
    f = circle()
    square = [(0.8, 0.0), (0.0, 0.8), (-0.8, 0.0), (0.0, -0.8)]
    assert spacing(f, square).max_error == pytest.approx(0.0, abs=1e-12)
    squashed = [(0.8, 0.0), (0.0, 0.8), (-0.8, 0.0), (0.5, -0.5)]
    assert spacing(f, squashed).max_error > 0.05
    t = [0.0, 1.0, 2.0, 3.0, 4.0]
    settles = [0.5, 0.01, 0.2, 0.01, 0.0]  # within 0.05 from t = 3 s to the last sample
    assert settling_time(t, settles, 0.05, 0.0, hold=1.0) == 3.0
    # Held 1 s to the last sample, under the 2 s window: not seen to settle; held 2 s to a
    # phase that ends at 5 s: settled at 3 s.
    assert settling_time(t, settles, 0.05, 0.0) is None
    assert settling_time(t, settles, 0.05, 0.0, end=5.0) == 3.0
    assert settling_time(t, [0.5, 0.01, 0.2, 0.01, 0.3], 0.05, 0.0, hold=0.0) is None
    assert settling_time(t, [0.5, 0.01, 0.01, 0.01, 0.01], 0.05, 0.0) == 1.0
