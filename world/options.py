"""The world process's options: its clock, when its radio delivers, its rates and bounds.

Checked when made: a value out of range is refused with a message before the world
starts (``WorldNodeOptions.__post_init__``)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from uavswarm.common.clock import ClockMode

MAX_AGENTS = 256
"""The most vehicles a world process flies: its truth, every vehicle with its radio links,
is one message, of at most 64 KiB for observers (common/wire.py MAX_PAYLOAD): 30 kB for
256 vehicles in the paper's bunched start, 67 kB for 512.  Vehicles bunched tighter have
more links, and the world says so when a truth is larger (world/node.py)."""


def check_agents(n: int) -> None:
    """ValueError unless a world process may fly ``n`` vehicles (``MAX_AGENTS``)."""
    if not 1 <= n <= MAX_AGENTS:
        raise ValueError(
            f"--agents must be in [1, {MAX_AGENTS}], got {n}: the truth of more vehicles is too large"
        )


MIN_FAILSAFE_PERIODS = 2.0
"""The shortest failsafe timeout, in measurement periods: in lockstep an agent commands
once a measurement, and in real time it commands only while its measurements are
fresh; a shorter timeout lands every vehicle between two commands."""


def check_failsafe(failsafe_timeout: float, measure_rate: float) -> None:
    """ValueError unless ``failsafe_timeout`` [s] spans ``MIN_FAILSAFE_PERIODS`` measurement
    periods at ``measure_rate`` [Hz]."""
    least = MIN_FAILSAFE_PERIODS / measure_rate
    if not failsafe_timeout >= least:
        raise ValueError(
            f"--failsafe-timeout must be at least {MIN_FAILSAFE_PERIODS:g} measurement periods "
            f"({MIN_FAILSAFE_PERIODS:g} / --measure-rate = {least:g} s), got {failsafe_timeout}: "
            "the vehicles would land between their agents' commands"
        )


def check_measure_rate(measure_rate: float, physics_rate: float) -> None:
    """ValueError unless ``measure_rate`` divides ``physics_rate`` [Hz]: the world measures
    after a whole number of physics steps (world/realtime.py, world/lockstep.py), so any
    other rate would silently be the nearest that does."""
    ratio = physics_rate / measure_rate
    if ratio < 1.0:
        raise ValueError(
            f"--measure-rate {measure_rate:g} Hz is above --physics-rate {physics_rate:g} Hz: "
            "the world measures at most once a physics step"
        )
    steps = round(ratio)
    if abs(ratio - steps) > 1e-9 * ratio:
        fewer = int(ratio)
        raise ValueError(
            f"--measure-rate {measure_rate:g} Hz does not divide --physics-rate {physics_rate:g} Hz: "
            "the world measures after a whole number of physics steps "
            f"(nearest: {physics_rate / (fewer + 1):g} or {physics_rate / fewer:g} Hz)"
        )


class RadioDelivery(Enum):
    """When the radio medium delivers a state it received."""

    IMMEDIATE = "immediate"
    """As it comes, one delivery per receiver (real time only)."""
    PERIOD = "period"
    """With the receiver's next measurement: the newest state of each sender heard in the
    measurement period, one message per receiver per period (always so in lockstep)."""


@dataclass(frozen=True, slots=True)
class WorldNodeOptions:
    measure_rate: float = 100.0
    """Rate of vehicle/<id>/measured [Hz]."""
    truth_rate: float = 50.0
    """Rate of world/truth [Hz], >= 20."""
    max_catch_up: float = 0.02
    """Largest backlog of physics the loop integrates at once before dropping time [s]:
    two control periods. A world starved of CPU runs slower than real time instead
    of integrating a long stretch on controls held from before it (the agents' and
    the operator's time follow the world's: SourcePacedClock, run_scenario)."""
    clock: ClockMode = ClockMode.REALTIME
    lockstep_timeout: float = 2.0
    """Lockstep: the longest wait for a live agent's reply to a tick before going on without it [s, wall]."""
    real_time_factor: float | None = None
    """Lockstep: run at most this many times real time (1.0: real time, slower only while the
    slowest agent takes longer than a period to answer); None: as fast as the agents answer."""
    radio_delivery: RadioDelivery = RadioDelivery.PERIOD
    """Real time: when the radio delivers (lockstep delivers per period whatever this is)."""
    rt_priority: int | None = None
    """SCHED_FIFO priority of the loop and of the control and state callbacks
    (common/runtime.py RealtimePriority); None: the default scheduling."""
    answer_wait: float = 0.1
    """Real time: before flying a period, the longest wait for the controls answering the
    measurement before that have not come, so that none is more than a period old [s, wall];
    0: no wait (world/answers.py)."""

    @property
    def per_period(self) -> bool:
        """Whether received states wait for the receivers' next measurements."""
        return self.clock is ClockMode.LOCKSTEP or self.radio_delivery is RadioDelivery.PERIOD

    def __post_init__(self) -> None:
        if not self.lockstep_timeout > 0.0:
            raise ValueError(f"lockstep timeout must be positive, got {self.lockstep_timeout}")
        if self.real_time_factor is not None and not 0.01 <= self.real_time_factor <= 1000.0:
            raise ValueError(f"real-time factor must be in [0.01, 1000], got {self.real_time_factor}")
        if not 20.0 <= self.truth_rate <= 1000.0:
            raise ValueError(f"truth rate must be in [20, 1000] Hz, got {self.truth_rate}")
        if not 1.0 <= self.measure_rate <= 1000.0:
            raise ValueError(f"measurement rate must be in [1, 1000] Hz, got {self.measure_rate}")
        if not 0.0 <= self.answer_wait <= 10.0:
            raise ValueError(f"answer wait must be in [0, 10] s, got {self.answer_wait}")
