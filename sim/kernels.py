"""The core's scalar kernels made callable from the simulator's compiled engine.

The agent imports the kernels of core/ as plain Python and never imports numba; here
each is registered with ``numba.extending.register_jitable``, which leaves the
function as it is for Python and lets numba compile it into any compiled function
that calls it (sim/engine*.py), called or, for those of ``INLINED``, inlined.  So the
engine runs the agent's code, not a copy.  Registering the same function twice is
harmless (numba keeps one overload).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from uavswarm.core import control_kernels, dynamics, formation, lawapi, lawkernels, repulsion
from uavswarm.core.jit import inlined, jitable

KERNELS: tuple[Callable[..., Any], ...] = (
    formation.wrap,
    formation.mod_2pi,
    formation.spacing,
    formation.reference_xy,
    formation.fixed_psi,
    formation.reference_tangent,
    formation.natural_phase_xy,
    lawapi.extrapolated,
    lawkernels.phase_rate,
    lawkernels.kuramoto_rate_of,
    lawkernels.ring_rate_of,
    lawkernels._keep_smallest,
    lawkernels.initial_phase_xy,
    lawkernels.separated_start_of,
    repulsion.influence_distance,
    repulsion.pair_force_of,
    repulsion.bounded_force,
    control_kernels.lqr_command,
    control_kernels.integrated,
    control_kernels.integrates,
    control_kernels.norm_xy,
    control_kernels.bounded_error_xy,
    control_kernels.observed_xy,
    control_kernels.lagged_xy,
    control_kernels.ramped,
    control_kernels.bounded_phase_step,
    control_kernels.waiting_rate,
    dynamics.turned,
)
"""Every kernel the engine reaches, directly or through another kernel."""

INLINED: tuple[Callable[..., Any], ...] = (
    lawkernels.phase_rate,
    lawkernels.kuramoto_rate_of,
    lawkernels.ring_rate_of,
    dynamics.turned,
)
"""The kernels of ``KERNELS`` numba inlines into each caller (``inlined``), the others being
called: the phase rate, which takes four arrays, called per robot per tick (a call
counts two atomic references per array, more than the rate's own work at small N),
and the vehicle model's small step of a sine and cosine."""

__all__ = ["KERNELS", "inlined", "jitable"]
"""``jitable`` and ``inlined`` (core/jit.py) are the engine's to register its own functions."""

for _kernel in KERNELS:
    (inlined if _kernel in INLINED else jitable)(_kernel)
