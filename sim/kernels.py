"""The core's scalar kernels made callable from the simulator's compiled engine.

The agent imports the kernels of core/ as plain Python and never imports numba; here
each is registered with ``numba.extending.register_jitable``, which leaves the
function as it is for Python and lets numba compile it, inlined, into any compiled
function that calls it (sim/engine*.py).  So the engine runs the agent's code, not a
copy.  Registering the same function twice is harmless (numba keeps one overload).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from uavswarm.core import control_kernels, formation, lawapi, lawkernels, repulsion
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
)
"""Every kernel the engine reaches, directly or through another kernel."""


__all__ = ["KERNELS", "inlined", "jitable"]
"""``jitable`` and ``inlined`` (core/jit.py) are the engine's to register its own functions."""

for _kernel in KERNELS:
    jitable(_kernel)
