"""How the compiled engine (sim/engine.py) runs a law: the built-in laws' kernels of core/,
a law from outside's own kernel compiled into the engine's loops, or, when a law offers
no kernel or its kernel does not compile, the same loops run as Python with the law's
``rate`` called per robot per tick (the fallback, ``fallback_reason`` says why).
"""

from __future__ import annotations

import hashlib
import inspect
import math
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from uavswarm.core.formation import Formation, wrap
from uavswarm.core.jit import CACHED, ENABLED
from uavswarm.core.kerneltypes import Floats
from uavswarm.core.lawapi import FormationLaw, Heard, LawKernel, RateKernel, law_kernel
from uavswarm.core.laws import PhaseLaw
from uavswarm.core.radio import in_range
from uavswarm.sim.enginecontrol import PHASE, no_rate
from uavswarm.sim.engineloop import Loop, Loops, compiled_loops, loops
from uavswarm.sim.kernels import jitable

Array = NDArray[np.float64]


class LawError(RuntimeError):
    """A law failed where nothing can go on without its answer (a flight in-process): the
    flight stops, saying what the law did.  The agent instead goes on without it."""


_CHECKED: dict[tuple[Callable[..., Any], str], str | None] = {}


def kernel_problem(kernel: LawKernel) -> str | None:
    """Why ``kernel`` cannot be compiled into the engine, or None: it is not a plain
    module-level function, or numba does not compile it on the engine's arguments
    (numba's message), or it does not return a float.  Checked once per process; LawError
    when it compiles and raises (it would in flight: a robot that hears no one is common)."""
    fn = kernel.rate
    key = (fn, repr(tuple(type(p) for p in kernel.params)))
    if key in _CHECKED:
        return _CHECKED[key]
    name = getattr(fn, "__qualname__", repr(fn))
    problem: str | None = None
    if not inspect.isfunction(fn) or "<locals>" in fn.__qualname__ or fn.__closure__:
        problem = f"its kernel {name} is not a plain module-level function"
    elif ENABLED:
        import numba

        jitable(fn)
        args = (
            1.0,
            0.0,
            np.zeros(1),
            np.zeros(1),
            np.zeros(1),
            np.zeros(1),
            0,
            math.pi,
            False,
            kernel.params,
        )
        try:
            check: Callable[..., Any] = numba.njit(cache=CACHED)(fn)
            out = check(*args)
        except numba.core.errors.NumbaError as exc:
            problem = f"its kernel {name} does not compile ({_what(exc)})"
        except Exception as exc:  # it compiles, and fails for a robot that hears no one
            raise LawError(f"kernel {name} raised {exc!r} for a robot that hears no one") from exc
        else:
            if not isinstance(out, float):
                problem = f"its kernel {name} returns {type(out).__name__}, not a float"
    _CHECKED[key] = problem
    return problem


def _what(exc: Exception) -> str:
    """The line of numba's message that says what failed (not which pipeline step)."""
    lines = [re.sub(r"\x1b\[[0-9;]*m", "", line).strip() for line in str(exc).splitlines()]
    said = [line for line in lines if line and not line.startswith(("Failed in", "During:"))]
    return said[0] if said else type(exc).__name__


def fallback_reason(law: FormationLaw) -> str | None:
    """Why the engine cannot compile ``law``, or None (a built-in law, or a sound kernel)."""
    if isinstance(law, PhaseLaw):
        return None
    kernel = law_kernel(law)
    if kernel is None:
        return "it offers no kernel (core/lawapi.py CompiledLaw)"
    try:
        return kernel_problem(kernel)
    except LawError as exc:
        raise LawError(f"the law {law.name}'s {exc}") from exc.__cause__


def kernel_fault(law: FormationLaw, exc: Exception) -> LawError | None:
    """``exc``, raised by the compiled loop flying ``law``'s own kernel, as the flight's
    LawError; None for a built-in law (the engine's own kernels: its fault, not the law's).
    numba gives an exception raised in compiled code a last frame at the ``raise``, in a
    parallel loop as the cause of a SystemError; a kernel's division by zero, which raises
    as in Python, has none, so it may be the kernel's or the engine's."""
    kernel = None if isinstance(law, PhaseLaw) else law_kernel(law)
    if kernel is None:
        return None
    code = getattr(kernel.rate, "__code__", None)
    name = getattr(kernel.rate, "__qualname__", repr(kernel.rate))
    cause: BaseException = exc
    while isinstance(cause, SystemError) and (cause.__cause__ or cause.__context__) is not None:
        cause = cast(BaseException, cause.__cause__ or cause.__context__)
    frame = cause.__traceback__
    while frame is not None and frame.tb_next is not None:
        frame = frame.tb_next
    if code is not None and frame is not None and frame.tb_frame.f_code.co_filename == code.co_filename:
        return LawError(f"the law {law.name}'s kernel {name} raised {cause!r}")
    return LawError(
        f"the flight of the law {law.name} stopped on {cause!r}, raised by its kernel {name} or by"
        " the engine (`--engine interpreted` flies the kernel as Python and says which)"
    )


SLICE = 0.25
"""Wall seconds each call of the compiled loop is sized to fly [s] (``fly_phase``)."""
ROBOT_TICK = 2e-6
"""The wall time of one robot's tick guessed before a call has measured it [s]: above what
it takes here (0.4-1 us on two slow cores), so that the first call errs short."""


def fly_phase(
    law: FormationLaw, loop: Loop, flight: tuple[int, int, int, NDArray[np.int64], int, Any]
) -> None:
    """The ticks k0 <= k < k1 of one formation, ``flight`` = (k0, k1, window_ticks, samples,
    chunk, the world), flown by ``loop`` in slices of about ``SLICE`` s of wall time, each
    sized from the time per tick of the last (the first from ``ROBOT_TICK``): a compiled
    loop does not return to Python within a call, and a signal's handler (Ctrl-C,
    SIGTERM: common/runtime.py ``interrupt_on_signals``) runs between two calls.  A call
    costs about a millisecond of its own (numba reading the world's types), so a flight
    shorter than a slice is one call.  The same numbers however sliced: the draws are
    made tick by tick in tick order, and each run's ticks are flown in order.  A fault of
    the law's kernel is raised as its LawError (``kernel_fault``)."""
    k0, k1, window_ticks, samples, chunk, w = flight
    per_tick = ROBOT_TICK * w[7].shape[0] * w[7].shape[1]  # w[7]: the control state, runs x N
    s0 = k0
    while s0 < k1:
        size = max(1, int(SLICE / per_tick))
        s1 = k1 if 2 * (k1 - s0) < 3 * size else s0 + size  # a short rest joins this slice
        t0 = time.perf_counter()
        try:
            loop(k0, k1, s0, s1, window_ticks, samples, chunk, w)
        except LawError:  # the interpreted loop's, saying already what the law did
            raise
        except Exception as exc:
            if (fault := kernel_fault(law, exc)) is None:
                raise
            raise fault from exc
        per_tick = max(1e-9, (time.perf_counter() - t0) / (s1 - s0))
        s0 = s1


def answer_of(law: FormationLaw, what: str, ask: Callable[..., float | None], *args: Any) -> float | None:
    """What ``ask(*args)`` gets of ``law``'s ``what`` (``start_phase``, ``fixed_phase``): a flight
    in-process cannot go on without it, so LawError when it raises or is not a finite
    number (the agent goes on with the paper's instead, agent/controller.py)."""
    try:
        value = ask(*args)
    except Exception as exc:
        raise LawError(f"the law {law.name}'s {what} raised {exc!r}") from exc
    if value is not None and not math.isfinite(value):
        raise LawError(f"the law {law.name}'s {what} gave {value}")
    return value


def law_rate(
    own_id: float,
    own_phase: float,
    ids: Floats,
    phases: Floats,
    rates: Floats,
    ages: Floats,
    count: int,
    fixed_phase: float,
    has_fixed: bool,
    params: tuple[Any, ...],
) -> float:
    """The kernel of the fallback: ``params[0].rate`` of the heard neighbours, as the agent
    calls it (plain Python, never compiled)."""
    law: FormationLaw = params[0]
    heard = tuple(Heard(int(ids[k]), float(phases[k]), float(rates[k]), float(ages[k])) for k in range(count))
    try:
        return float(law.rate(int(own_id), float(own_phase), heard, fixed_phase if has_fixed else None))
    except Exception as exc:  # a flight of a broken law has no result: say which, and stop
        raise LawError(f"the law {law.name}'s rate raised {exc!r} (robot {int(own_id)})") from exc


def _source_digest(fn: Callable[..., Any]) -> str:
    """A short digest of the file that defines ``fn`` (its qualified name when there is none)."""
    try:
        source = Path(inspect.getsourcefile(fn) or "").read_bytes()
    except (OSError, TypeError):
        source = repr(fn).encode()
    return hashlib.sha256(source).hexdigest()[:16]


def law_loops(law: FormationLaw, interpreted: bool) -> tuple[Loops, RateKernel, tuple[Any, ...]]:
    """The loops that fly ``law`` (serial, over the runs, over the robots), the kernel they
    call and its params: compiled (``interpreted`` False; the law must have no
    ``fallback_reason``) or plain Python."""
    kernel = None if isinstance(law, PhaseLaw) else law_kernel(law)
    if interpreted:
        if isinstance(law, PhaseLaw):
            return loops(no_rate), no_rate, ()
        return loops(law_rate), law_rate, (law,)
    if kernel is None:
        return compiled_loops(no_rate, "builtin"), no_rate, ()
    fn = kernel.rate
    name = f"{fn.__module__}.{fn.__qualname__}.{_source_digest(fn)}"
    return compiled_loops(fn, name), fn, kernel.params


def law_start_phases(
    law: FormationLaw, formation: Formation, pos: Array, ctl: Array, rho_comm2: float
) -> None:
    """Each robot's phase when the first formation starts, all hovering: ``law.start_phase``
    among the robots in range (id, x-y), as AgentController picks it, into ``ctl[..., PHASE]``."""
    runs, n = ctl.shape[0], ctl.shape[1]
    xy = pos[:, 0:2].reshape(runs, n, 2).tolist()
    for r in range(runs):
        pts = [(float(x), float(y)) for x, y in xy[r]]
        for i in range(n):
            peers = []
            for j in range(n):
                if j != i and in_range(pts[i][0], pts[i][1], pts[j][0], pts[j][1], rho_comm2):
                    peers.append((j + 1, pts[j]))
            start = answer_of(law, "start_phase", law.start_phase, formation, i + 1, pts[i], peers)
            ctl[r, i, PHASE] = wrap(cast(float, start))
