"""The interface a virtual-phase law implements (docs/extending.md): what it receives
(``Heard``), what it returns (``FormationLaw``), the kernel a law may offer the compiled
simulator (``LawKernel``), and the helpers the runtime applies to any law (extrapolating
heard phases, the rate bound, its parameters). The built-in laws are in core/laws.py."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from typing import NamedTuple, Protocol, TypeVar, runtime_checkable

from uavswarm.core.formation import Formation, wrap
from uavswarm.core.kerneltypes import Floats

MAX_PREDICTION = 0.3
"""The longest extrapolation of a heard phase [s]; older states count as this old
(agent/node.py forgets a neighbour unheard for 0.3 s)."""


class Heard(NamedTuple):
    """A neighbour's phase as a law receives it."""

    id: int
    """The sender's id (>= 1)."""
    phase: float
    """phi_vj as sent [rad]."""
    rate: float
    """d(phi_vj)/dt its sender applied to reach ``phase`` [rad/s]."""
    age: float
    """How long ago its sender began to hold ``phase`` [s]; <= 0: it is current."""


@runtime_checkable
class FormationLaw(Protocol):
    """What the runtime asks of a virtual-phase law (docs/extending.md).

    ``rate`` is called every control tick of every robot; it must be pure (no
    clock, no I/O, no state kept between calls) scalar arithmetic over its
    arguments and the law's own numeric fields: ints, floats, tuples, no numpy,
    so that it can be compiled.  ``fixed_phase`` and ``start_phase`` run once per
    formation command.  The law's parameters are its fields (a frozen dataclass
    of numbers and booleans), set with ``with_parameters``.
    """

    @property
    def name(self) -> str:
        """The name reports and the study's tables show."""
        ...

    @property
    def max_speed(self) -> float | None:
        """Bound on the speed of the reference the phase moves [m/s], or None; the runtime
        clips the rate to max_speed / R (``max_rate``)."""
        ...

    def rate(self, own_id: int, own_phase: float, heard: Sequence[Heard], fixed_phase: float | None) -> float:
        """d(phi_vi)/dt [rad/s] of robot ``own_id`` at ``own_phase`` [rad], given the
        neighbours in formation it hears and the fixed node (None for the circle)."""
        ...

    def fixed_phase(self, formation: Formation) -> float | None:
        """phi_vl [rad] of the fixed virtual node of a line or sector; None for the circle."""
        ...

    def start_phase(
        self,
        formation: Formation,
        own_id: int,
        xy: tuple[float, float],
        peers_xy: Sequence[tuple[int, tuple[float, float]]],
    ) -> float:
        """The phase [rad] of a robot hovering at ``xy`` [m] when ``formation`` starts,
        given the hovering peers it hears (id, x-y [m])."""
        ...


RateKernel = Callable[
    [float, float, Floats, Floats, Floats, Floats, int, float, bool, tuple[float | int | bool, ...]], float
]
"""A law's rate as a kernel: ``f(own_id, own_phase, ids, phases, rates, ages, count,
fixed_phase, has_fixed, params) -> float`` [rad/s].  The heard neighbours are the first
``count`` entries of ``ids`` (floats), ``phases`` [rad], ``rates`` [rad/s] and ``ages``
[s], as ``Heard`` has them; ``fixed_phase`` [rad] counts only when ``has_fixed`` (it is
pi otherwise); ``params`` is ``LawKernel.params``.  The rules (docs/extending.md): a
plain module-level function of floats, ints, bools, a tuple of them and those
sequences, which it only indexes; ``math``, loops, the kernels of core/ it calls
(``extrapolated``, ``wrap``); no objects, no allocation, no numpy, no I/O."""


class LawKernel(NamedTuple):
    """What ``CompiledLaw.kernel`` returns: the rate as a kernel and the law's numbers."""

    rate: RateKernel
    params: tuple[float | int | bool, ...]
    """The law's parameters as ``rate`` takes them (numbers and booleans, in its order)."""


@runtime_checkable
class CompiledLaw(Protocol):
    """A ``FormationLaw`` that offers the simulator its rate as a kernel to compile.

    Its ``rate`` must be ``kernel_rate(self.kernel(), ...)``, so that the agent runs the
    kernel the simulator compiles (docs/extending.md)."""

    def kernel(self) -> LawKernel:
        """The rate kernel and its parameters."""
        ...


def law_kernel(law: FormationLaw) -> LawKernel | None:
    """``law.kernel()`` when the law offers one, else None."""
    return law.kernel() if isinstance(law, CompiledLaw) else None


def kernel_rate(
    kernel: LawKernel, own_id: int, own_phase: float, heard: Sequence[Heard], fixed_phase: float | None
) -> float:
    """``FormationLaw.rate`` through ``kernel``: the heard neighbours laid out as the
    compiled simulator lays them out (ids as floats, the fixed node pi when there is none)."""
    ids = [float(h.id) for h in heard]
    phases = [h.phase for h in heard]
    rates = [h.rate for h in heard]
    ages = [h.age for h in heard]
    fixed = math.pi if fixed_phase is None else fixed_phase
    return kernel.rate(
        float(own_id),
        own_phase,
        ids,
        phases,
        rates,
        ages,
        len(ids),
        fixed,
        fixed_phase is not None,
        kernel.params,
    )


def extrapolated(phase: float, rate: float, age: float) -> float:
    """A heard phase [rad] read at the present: phase + rate * min(age, MAX_PREDICTION),
    wrapped; ``phase`` as is when age <= 0.  Between two ticks a phase moves at a
    constant, bounded rate, so this is exact until the sender's rate changes."""
    if age <= 0.0:
        return phase
    return wrap(phase + rate * min(age, MAX_PREDICTION))


def law_parameters(law: FormationLaw) -> dict[str, object]:
    """A law's parameters and their values: the fields of its dataclass but ``name`` and
    those its optional ``unread_parameters`` names.  That attribute, a tuple of field names,
    is for a class whose variants do not all read every field (``PhaseLaw``'s Kuramoto laws
    and ``hops``): a parameter the law never reads is refused, not set to change nothing."""
    if not dataclasses.is_dataclass(law):
        return {}
    unread = set(getattr(law, "unread_parameters", ()))
    return {
        f.name: getattr(law, f.name)
        for f in dataclasses.fields(law)
        if f.name != "name" and f.name not in unread
    }


L = TypeVar("L", bound=FormationLaw)


def with_parameters(law: L, values: Mapping[str, object]) -> L:
    """``law`` with the parameters ``values`` set; ValueError naming an unknown one."""
    params = law_parameters(law)
    for key in values:
        if key not in params:
            known = ", ".join(params) or "none"
            raise ValueError(f"law {law.name} has no parameter {key!r} (its parameters: {known})")
    return dataclasses.replace(law, **values)  # type: ignore[type-var]


def max_rate(law: FormationLaw, formation: Formation) -> float:
    """The bound on |dphi/dt| [rad/s] of ``law`` in ``formation`` (inf when unbounded)."""
    return math.inf if law.max_speed is None else law.max_speed / formation.radius
