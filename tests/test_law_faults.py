"""A law from outside that fails (raises, or answers with no finite number) never flies a
vehicle on it nor ends its agent: the agent holds the phase, or takes the paper's
choice, logs the fault once and flies on (agent/controller.py); the phase's step bounds
every rate (core/control_kernels.py ``bounded_phase_step``)."""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from fractions import Fraction
from itertools import combinations

import numpy as np
import pytest

from uavswarm.common import messages as msg
from uavswarm.core.constants import RHO_C
from uavswarm.core.control_kernels import MAX_PHASE_RATE, bounded_phase_step
from uavswarm.core.formation import Formation, Shape
from uavswarm.core.jit import ENABLED
from uavswarm.core.kerneltypes import Floats
from uavswarm.core.lawapi import Heard, LawKernel, kernel_rate
from uavswarm.core.laws import PhaseLaw
from uavswarm.core.types import AgentMode, AgentState, FormationCommand
from uavswarm.operator import cli as operator_cli
from uavswarm.sim import closedloop
from uavswarm.sim.enginelaw import LawError, fallback_reason, kernel_fault
from uavswarm.world.layout import Layout

START = 4.0
"""When the formation is commanded [s]: the three vehicles hover by then."""


@dataclass(frozen=True, slots=True)
class Faulty:
    """The paper's law, but for one of its answers: ``what`` raises (``value`` None) or
    says ``value``."""

    what: str
    value: float | None

    @property
    def name(self) -> str:
        return f"faulty-{self.what}"

    @property
    def max_speed(self) -> float | None:
        return PhaseLaw().max_speed

    def _answer(self, what: str, paper: float | None) -> float | None:
        if what != self.what:
            return paper
        if self.value is None:
            raise ZeroDivisionError("a bug in the law")
        return self.value

    def rate(self, own_id: int, own_phase: float, heard: Sequence[Heard], fixed_phase: float | None) -> float:
        return self._answer("rate", PhaseLaw().rate(own_id, own_phase, heard, fixed_phase))  # type: ignore[return-value]

    def fixed_phase(self, formation: Formation) -> float | None:
        return self._answer("fixed_phase", PhaseLaw().fixed_phase(formation))

    def start_phase(
        self,
        formation: Formation,
        own_id: int,
        xy: tuple[float, float],
        peers_xy: Sequence[tuple[int, tuple[float, float]]],
    ) -> float:
        paper = PhaseLaw().start_phase(formation, own_id, xy, peers_xy)
        return self._answer("start_phase", paper)  # type: ignore[return-value]


@dataclass(frozen=True, slots=True)
class RaisingRate(Faulty):
    """For ``operator sim --law``, which makes a law with no arguments."""

    what: str = "rate"
    value: float | None = None


@dataclass(frozen=True, slots=True)
class RaisingFixed(Faulty):
    what: str = "fixed_phase"
    value: float | None = None


@dataclass(frozen=True, slots=True)
class NanStart(Faulty):
    what: str = "start_phase"
    value: float | None = math.nan


@pytest.mark.parametrize(
    ("law", "said"),
    [
        ("RaisingRate", "the law faulty-rate's rate raised ZeroDivisionError('a bug in the law') (robot 1)"),
        (
            "RaisingFixed",
            "the law faulty-fixed_phase's fixed_phase raised ZeroDivisionError('a bug in the law')",
        ),
        ("NanStart", "the law faulty-start_phase's start_phase gave nan"),
    ],
)
def test_sim_of_a_failing_law_says_what_it_did_in_one_line(
    law: str, said: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """In-process no flight goes on without the law's answer: it stops, exit status 1."""
    argv = ["sim", "--agents", "2", "--law", f"{__name__}:{law}", "--shape", "line", "--duration", "5"]
    assert operator_cli.main(argv) == 1
    notice, line = capsys.readouterr().err.splitlines()
    assert "falls back to the interpreted path" in notice
    assert line == f"operator sim: {said}"


def raising_rate(
    own_id: float, own_phase: float, ids: Floats, phases: Floats, rates: Floats, ages: Floats,
    count: int, fixed_phase: float, has_fixed: bool, params: tuple[float | int | bool, ...],
) -> float:  # fmt: skip
    """A kernel with a bug: it raises past its limit, and divides by zero for a robot that
    hears no one."""
    if own_phase > params[0]:
        raise ValueError("phase too large")
    total = 0.0
    for k in range(count):
        total += phases[k]
    return total / count


@dataclass(frozen=True, slots=True)
class RaisingKernel:
    """The paper's law, but for its rate: ``raising_rate``."""

    name: str = "raising-kernel"
    limit: float = 0.5
    max_speed: float | None = None

    def kernel(self) -> LawKernel:
        return LawKernel(raising_rate, (self.limit,))

    def rate(self, own_id: int, own_phase: float, heard: Sequence[Heard], fixed_phase: float | None) -> float:
        return kernel_rate(self.kernel(), own_id, own_phase, heard, fixed_phase)

    def fixed_phase(self, formation: Formation) -> float | None:
        return PhaseLaw().fixed_phase(formation)

    def start_phase(
        self, formation: Formation, own_id: int, xy: tuple[float, float],
        peers_xy: Sequence[tuple[int, tuple[float, float]]],
    ) -> float:  # fmt: skip
        return PhaseLaw().start_phase(formation, own_id, xy, peers_xy)


def _raised(fn: Callable[[], object]) -> Exception:
    try:
        fn()
    except Exception as exc:
        return exc
    raise AssertionError(f"{fn} raised nothing")


def test_an_exception_of_a_compiled_flight_is_the_kernels_where_it_was_raised() -> None:
    """numba gives an exception raised in compiled code a last frame at its ``raise`` (in a
    parallel loop as the cause of a SystemError): there the flight names the kernel."""
    law = RaisingKernel()
    raised = _raised(
        lambda: raising_rate(
            1.0, 1.0, np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1), 0, 0.0, False, (0.5,)
        )
    )
    said = "the law raising-kernel's kernel raising_rate raised ValueError('phase too large')"
    assert str(kernel_fault(law, raised)) == said
    try:
        raise SystemError(
            "CPUDispatcher(<function fly_parallel>) returned a result with an exception set"
        ) from raised
    except SystemError as parallel:
        assert str(kernel_fault(law, parallel)) == said
    # A division by zero in compiled code has no frame of its own: the kernel's or the engine's.
    elsewhere = _raised(lambda: Fraction(1, 0))  # raised in another module's code
    assert str(kernel_fault(law, elsewhere)) == (
        "the flight of the law raising-kernel stopped on ZeroDivisionError('Fraction(1, 0)'), raised by"
        " its kernel raising_rate or by the engine (`--engine interpreted` flies the kernel as Python and"
        " says which)"
    )
    assert kernel_fault(PhaseLaw(), raised) is None  # the built-in laws' kernels are the engine's


@pytest.mark.skipif(not ENABLED, reason="compilation is off (UAVSWARM_NO_JIT)")
def test_a_kernel_that_compiles_and_raises_stops_the_flight_before_it_flies() -> None:
    """The engine calls a law's kernel once, compiled, for a robot that hears no one."""
    with pytest.raises(
        LawError, match=r"^the law raising-kernel's kernel raising_rate raised ZeroDivisionError"
    ) as err:
        fallback_reason(RaisingKernel())
    assert str(err.value).endswith("for a robot that hears no one")


def test_a_rate_that_is_no_number_holds_the_phase_and_any_other_is_bounded() -> None:
    assert bounded_phase_step(0.5, math.nan, math.inf, 0.01) == (0.5, 0.0)
    assert bounded_phase_step(0.0, math.inf, math.inf, 0.01)[1] == MAX_PHASE_RATE
    assert bounded_phase_step(0.0, -11750.5, math.inf, 0.01)[1] == -MAX_PHASE_RATE  # ring, gain 5000
    assert bounded_phase_step(0.0, 3.0, 2.0, 0.01) == (pytest.approx(0.02), 2.0)  # the law's own bound first


def test_a_state_at_the_fastest_phase_rate_is_one_every_receiver_accepts() -> None:
    s = AgentState(
        id=1, t=1.0, pos=(0.0, 0.0, 1.0), vel=(0.0, 0.0, 0.0), phase=0.0, mode=AgentMode.IN_FORMATION,
        ref=(0.0, 0.0, 1.0), command=None, phase_rate=bounded_phase_step(0.0, 1e300, math.inf, 0.01)[1],
    )  # fmt: skip
    assert msg.decode_agent_state(msg.encode_agent_state(s)).phase_rate == MAX_PHASE_RATE


@pytest.mark.parametrize(
    ("what", "value", "shape"),
    [
        ("rate", math.nan, Shape.CIRCLE),
        ("rate", None, Shape.CIRCLE),
        ("rate", math.inf, Shape.CIRCLE),
        ("start_phase", math.nan, Shape.CIRCLE),
        ("start_phase", None, Shape.CIRCLE),
        ("fixed_phase", math.nan, Shape.LINE),
        ("fixed_phase", None, Shape.SECTOR),
    ],
    ids=["rate-nan", "rate-raises", "rate-inf", "start-nan", "start-raises", "fixed-nan", "fixed-raises"],
)
def test_a_failing_law_is_logged_once_and_the_vehicles_fly_on(
    what: str, value: float | None, shape: Shape, caplog: pytest.LogCaptureFixture
) -> None:
    formation = Formation(shape, 0.8, 3 * math.pi / 2 if shape is Shape.SECTOR else 0.0, altitude=0.8)
    with caplog.at_level(logging.ERROR, logger="agent"):
        flight = closedloop.simulate(
            closedloop.SimSpec(
                agents=3,
                timeline=((START, FormationCommand(epoch=1, formation=formation)),),
                duration=10.0,
                law=Faulty(what, value),
                layout=Layout.PAPER,
            )
        )
    faults = [r.getMessage() for r in caplog.records if f"its {what} " in r.getMessage()]
    assert len(faults) == 3, caplog.text  # once per agent, however many ticks it failed
    assert ("raised ZeroDivisionError" if value is None else f"gave {value}") in faults[0]
    after = [p for t, p in zip(flight.times, flight.positions, strict=True) if t >= START]
    assert np.isfinite(np.stack(after)).all()
    assert min(float(p[:, 2].min()) for p in after) > 0.5  # airborne throughout, none dropped
    closest = min(float(np.linalg.norm(p[i] - p[j])) for p in after for i, j in combinations(range(3), 2))
    assert closest > RHO_C
    assert all(math.isfinite(phase) for phase in flight.phases[-1])
