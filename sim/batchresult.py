"""What a batch of simulated flights measured (sim/batchsim.py): per formation and
per run, adjacent distances, convergence, closest approaches.  Pure code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from uavswarm.core.constants import RHO_C
from uavswarm.core.formation import Formation
from uavswarm.core.lawapi import FormationLaw
from uavswarm.core.metrics import settling_time

if TYPE_CHECKING:
    from uavswarm.sim.batchsim import BatchSpec

Array = NDArray[np.float64]


@dataclass
class PhaseResult:
    """One formation of the timeline, for every run."""

    formation: Formation
    start: float
    end: float
    lam: float
    """lambda [m]."""
    adjacent: Array
    """Adjacent distances at the end, in formation order (runs, pairs) [m]."""
    errors: Array
    """max |d - lambda| / lambda at each sample (runs, samples) [-]."""
    times: Array
    """Sample times (samples,) [s]."""
    min_distance: Array
    """Smallest 3-D distance between two vehicles during the phase (runs,) [m]."""
    adjacent_mean: Array
    """Adjacent distances of the positions averaged over the last ``settle_window``
    seconds of the phase (runs, pairs) [m]: the formation without the gusts' jitter."""
    settle_window: float
    """``BatchSpec.settle_window`` [s]: the end of the phase ``adjacent_mean`` averages, and
    how long the error must have held within a tolerance at the end (``converge_s``)."""

    @property
    def spread_mean(self) -> Array:
        """(max d - min d) / lambda of the averaged positions (runs,) [-]."""
        return np.asarray((self.adjacent_mean.max(axis=1) - self.adjacent_mean.min(axis=1)) / self.lam)

    @property
    def spread(self) -> Array:
        """(max d - min d) / lambda at the end (runs,) [-]."""
        return np.asarray((self.adjacent.max(axis=1) - self.adjacent.min(axis=1)) / self.lam)

    @property
    def final_error(self) -> Array:
        return np.asarray(np.abs(self.adjacent - self.lam).max(axis=1) / self.lam)

    def converge_s(self, tolerance: float) -> Array:
        """When each run converged to within ``tolerance`` (runs,) [s], NaN where it did not.

        The time after the command of the first sample from which the error stays
        <= ``tolerance`` to the end of the phase, provided that sample is ``settle_window``
        seconds or more before the end: a run whose error came within tolerance later (at
        the last sample, or back after a late dip out of it) has not been seen to settle,
        and counts as not converged.  So does every run of a phase shorter than the window
        (core/metrics.py ``settling_time``, which the scenarios' grading uses too).
        """
        times = self.times.tolist()
        out = np.full(self.errors.shape[0], np.nan)
        for r, errors in enumerate(self.errors.tolist()):
            settled = settling_time(times, errors, tolerance, self.start, self.end, self.settle_window)
            if settled is not None:
                out[r] = settled
        return out


def law_path(law: FormationLaw) -> str:
    """How the simulator runs ``law``: "compiled" (its kernel compiled into the engine's
    loop, sim/engine.py) or "interpreted" (the fallback: the same loop as Python, the law's
    ``rate`` called per robot per tick, sim/enginelaw.py)."""
    return "compiled" if fallback_notice(law) is None else "interpreted"


def fallback_notice(law: FormationLaw) -> str | None:
    """The one line that says the simulator falls back to the interpreted path, and why, or None."""
    from uavswarm.sim.enginelaw import fallback_reason

    reason = fallback_reason(law)
    if reason is None:
        return None
    return (
        f"law {law.name}: not compiled, {reason}; the simulator falls back to the interpreted "
        "path (the engine's loop as Python, the law's rate called per robot per tick, slower)"
    )


@dataclass
class BatchResult:
    spec: BatchSpec
    phases: list[PhaseResult] = field(default_factory=list)
    min_distance: Array = field(default_factory=lambda: np.zeros(0))
    """Smallest 3-D distance over the whole run (runs,) [m]."""
    rho_c_violations: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    """Pairs that came closer than rho_c at least once (runs,)."""
    final_positions: Array = field(default_factory=lambda: np.zeros(0))
    """(runs, N, 3) [m]."""
    sim_seconds: float = 0.0
    engine: str = "compiled"
    """How the engine ran (sim/batchsim.py ``Engine``): "compiled" or "interpreted"."""
    times: Array = field(default_factory=lambda: np.zeros(0))
    """Sample times when recorded (samples,) [s]."""
    positions: Array = field(default_factory=lambda: np.zeros(0))
    """(samples, runs, N, 3) [m] when recorded."""
    references: Array = field(default_factory=lambda: np.zeros(0))
    """(samples, runs, N, 2) [m] when recorded."""
    phases_trace: Array = field(default_factory=lambda: np.zeros(0))
    """(samples, runs, N) [rad] when recorded."""

    def to_json(self, run: int = 0) -> dict[str, object]:
        """The result of one run as plain JSON values."""

        def num(x: float) -> float | None:
            return None if not math.isfinite(x) else round(float(x), 6)

        phases = [
            {
                "shape": ph.formation.shape.value,
                "radius": ph.formation.radius,
                "alpha": ph.formation.alpha,
                "start_s": ph.start,
                "lambda": num(ph.lam),
                "adjacent_distances": [num(d) for d in ph.adjacent[run]],
                "spread": num(ph.spread[run]),
                "spread_mean": num(ph.spread_mean[run]),
                "max_error": num(ph.final_error[run]),
                "converge_s": {"2%": num(ph.converge_s(0.02)[run]), "5%": num(ph.converge_s(0.05)[run])},
                "min_distance": num(ph.min_distance[run]),
            }
            for ph in self.phases
        ]
        last = phases[-1]
        return {
            "agents": self.spec.agents,
            "law": str(self.spec.controller.law.name),
            "law_path": self.engine,
            "seed": self.spec.seed + run,
            "adjacent_distances": last["adjacent_distances"],
            "lambda": last["lambda"],
            "spread": last["spread"],
            "converge_s": last["converge_s"],
            "min_distance": num(self.min_distance[run]),
            "rho_c": RHO_C,
            "rho_c_violations": int(self.rho_c_violations[run]),
            "phases": phases,
        }
