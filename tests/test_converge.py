"""When a simulated flight counts as converged (sim/batchresult.py ``PhaseResult.converge_s``):
within tolerance from some sample to the end of the phase, held for the spec's settle window
or longer; a flight that enters the band only at the end, or comes back into it after a
late dip, has not been seen to settle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavswarm.core.formation import Formation, Shape
from uavswarm.core.metrics import SETTLE_WINDOW
from uavswarm.sim.batchresult import PhaseResult
from uavswarm.sim.batchsim import BatchSpec, simulate_batch

START, END, RATE = 10.0, 20.0, 20.0
"""The phase [s] and its sample rate [Hz]: samples at 10.05, 10.10, ..., 20.00 s."""
TIMES = START + np.arange(1, round((END - START) * RATE) + 1) / RATE
IN, OUT = 0.01, 0.2
"""Errors within the 5 % band and out of it."""


def _phase(errors: np.ndarray, times: np.ndarray = TIMES, end: float = END) -> PhaseResult:
    runs = errors.shape[0]
    return PhaseResult(
        formation=Formation(Shape.CIRCLE, 1.0),
        start=START,
        end=end,
        lam=1.0,
        adjacent=np.ones((runs, 3)),
        errors=errors,
        times=times,
        min_distance=np.ones(runs),
        adjacent_mean=np.ones((runs, 3)),
        settle_window=SETTLE_WINDOW,
    )


def _within_from(t: float) -> np.ndarray:
    """Errors out of the band before ``t`` [s], within it from the sample at ``t`` on."""
    return np.where(np.greater_equal(TIMES, t - 1e-9), IN, OUT)


def _converge(*rows: np.ndarray) -> list[float]:
    return [float(v) for v in _phase(np.array(rows)).converge_s(0.05)]


def test_a_flight_within_the_band_only_at_its_last_sample_has_not_converged() -> None:
    last_only = _within_from(END)
    last_few = _within_from(END - 0.5)
    assert all(math.isnan(v) for v in _converge(last_only, last_few))


def test_a_flight_held_within_the_band_for_the_window_converged_when_it_entered() -> None:
    entered = _within_from(13.0)
    held_exactly = _within_from(END - SETTLE_WINDOW)  # 18.00 s: held for the window to the end
    a_sample_short = _within_from(END - SETTLE_WINDOW + 1.0 / RATE)  # 18.05 s: 1.95 s
    always = np.full(TIMES.size, IN)
    got = _converge(entered, held_exactly, a_sample_short, always)
    assert got[0] == pytest.approx(3.0)
    assert got[1] == pytest.approx(8.0)
    assert math.isnan(got[2])
    assert got[3] == pytest.approx(1.0 / RATE)  # the first sample, a period after the command


def test_a_late_dip_out_of_the_band_moves_the_time_or_undoes_it() -> None:
    early_dip, late_dip = _within_from(12.0), _within_from(12.0)
    early_dip[np.isclose(TIMES, 15.0)] = OUT  # 5 s before the end: converged after it
    late_dip[np.isclose(TIMES, 19.0)] = OUT  # 1 s before the end: within the window
    got = _converge(early_dip, late_dip)
    assert got[0] == pytest.approx(15.05 - START)
    assert math.isnan(got[1])


def test_never_within_the_band_and_a_phase_shorter_than_the_window() -> None:
    assert math.isnan(_converge(np.full(TIMES.size, OUT))[0])
    short = TIMES[TIMES <= START + 1.5]
    phase = _phase(np.full((1, short.size), IN), short, end=START + 1.5)
    assert math.isnan(float(phase.converge_s(0.05)[0]))


def test_a_flight_s_phases_take_the_spec_s_window() -> None:
    """The engine hands each phase ``BatchSpec.settle_window``: with a window longer than
    the phase, no flight converges, though its formation is even."""
    circle = Formation(Shape.CIRCLE, 0.8)
    spec = BatchSpec(agents=3, timeline=((0.0, circle),), duration=20.0, runs=2, seed=3)
    flown = simulate_batch(spec).phases[0]
    assert flown.settle_window == SETTLE_WINDOW
    assert np.isfinite(flown.converge_s(0.05)).all()
    longer = BatchSpec(agents=3, timeline=((0.0, circle),), duration=20.0, runs=2, seed=3, settle_window=25.0)
    assert np.isnan(simulate_batch(longer).phases[0].converge_s(0.05)).all()
