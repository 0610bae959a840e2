"""The splay-state phase law with all-to-all coupling, as a uavswarm ``FormationLaw``.

R. Sepulchre, D. A. Paley and N. E. Leonard, "Stabilization of planar collective
motion: all-to-all communication", IEEE Transactions on Automatic Control 52(5),
pp. 811-824, 2007.  N phases theta_k on the circle, theta_k' = omega_0 + u_k.  With
the phase order parameters of the m-th harmonics

    p_m = (1 / (m N)) sum_j exp(i m theta_j),   U_m = (N / 2) |p_m|^2,

the potential U = sum_{m=1}^{floor(N/2)} K_m U_m, K_m > 0, has the splay state
(N phases evenly spaced, 2 pi / N apart) as its global minimum, and the gradient
control u_k = -dU/dtheta_k stabilises it.  Differentiating,

    -dU_m/dtheta_k = (1 / (m N)) sum_j sin(m (theta_k - theta_j)),

so with K_m = K for every m

    theta_k' = omega_0 + (K / N) sum_j sum_{m=1}^{floor(N/2)} sin(m (theta_k - theta_j)) / m.

All-to-all: N is the size of the swarm (``agents``), or, when it is 0, the robots
this one hears plus itself.  The law knows no fixed node: on a line or a sector
it spreads the N phases 2 pi / N apart over the whole circle, which the runtime
maps onto the shape through the fixed node at pi (docs/extending.md says what
that gives).

The rate is written once, as ``splay_rate``, a kernel by the rules for compiled code
(docs/extending.md): ``SplayLaw.kernel`` offers it to the simulator, which compiles
it, and ``SplayLaw.rate`` calls it for the agent.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from uavswarm.core.formation import Formation, Shape
from uavswarm.core.kerneltypes import Floats
from uavswarm.core.lawapi import Heard, LawKernel, extrapolated, kernel_rate
from uavswarm.core.laws import PAPER_FIXED_PHASE


def splay_rate(
    own_id: float,
    own_phase: float,
    ids: Floats,
    phases: Floats,
    rates: Floats,
    ages: Floats,
    count: int,
    fixed_phase: float,
    has_fixed: bool,
    params: tuple[float, float, int, bool],
) -> float:
    """theta_k' = omega_0 - dU/dtheta_k [rad/s] over the first ``count`` heard phases;
    ``params`` are (gain, omega, agents, predicts).  The fixed node is not a node of
    this law.  A kernel (core/lawapi.py ``RateKernel``)."""
    gain, omega, agents, predicts = params
    n = agents if agents > 0 else count + 1
    harmonics = n // 2
    total = 0.0
    for k in range(count):
        theta = extrapolated(phases[k], rates[k], ages[k]) if predicts else phases[k]
        diff = own_phase - theta
        for m in range(1, harmonics + 1):
            total += math.sin(m * diff) / m
    return omega + gain * total / n


@dataclass(frozen=True, slots=True)
class SplayLaw:
    """The splay-state law; its parameters are its fields (``--law-param NAME=VALUE``)."""

    name: str = "splay"
    gain: float = 1.0
    """K = K_m of every harmonic [1/s]."""
    omega: float = 0.0
    """omega_0, the collective rotation of the phases [rad/s] (0: the formation stands still)."""
    agents: int = 0
    """N of the all-to-all coupling; 0: the robots heard plus this one."""
    predicts: bool = True
    """Read each heard phase extrapolated to the present by its sender's rate and its age."""
    max_speed: float | None = None
    """Bound on the speed of the reference [m/s]; None: unbounded, as in the paper."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.gain) and self.gain > 0.0):
            raise ValueError(f"splay gain must be positive and finite (K_m > 0), got {self.gain}")
        if not math.isfinite(self.omega):
            raise ValueError(f"splay omega must be finite, got {self.omega}")
        if self.agents < 0:
            raise ValueError(f"splay agents must be >= 0, got {self.agents}")
        if self.max_speed is not None and not (math.isfinite(self.max_speed) and self.max_speed > 0.0):
            raise ValueError(f"splay max_speed must be positive and finite, got {self.max_speed}")

    def kernel(self) -> LawKernel:
        """``splay_rate`` and its parameters, for the compiled simulator."""
        return LawKernel(
            splay_rate, (float(self.gain), float(self.omega), int(self.agents), bool(self.predicts))
        )

    def rate(self, own_id: int, own_phase: float, heard: Sequence[Heard], fixed_phase: float | None) -> float:
        """``splay_rate`` of the neighbours heard [rad/s]."""
        return kernel_rate(self.kernel(), own_id, own_phase, heard, fixed_phase)

    def fixed_phase(self, formation: Formation) -> float | None:
        """The runtime's fixed node of line and sector: the paper's phi_vl = pi."""
        return None if formation.shape is Shape.CIRCLE else PAPER_FIXED_PHASE

    def start_phase(
        self,
        formation: Formation,
        own_id: int,
        xy: tuple[float, float],
        peers_xy: Sequence[tuple[int, tuple[float, float]]],
    ) -> float:
        """The heading of a particle is its phase; here the bearing from the target."""
        return math.atan2(xy[1] - formation.target[1], xy[0] - formation.target[0])
