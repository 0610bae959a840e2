"""The agents' controller and the world's vehicles in one process, paper scenario 2.

The same AgentController and World the processes run; these pin the closed-loop
behaviour so that a regression shows without starting processes.
"""

from __future__ import annotations

import numpy as np
import pytest

from uavswarm.core.constants import RHO_C
from uavswarm.core.laws import LawName, PhaseLaw
from uavswarm.core.metrics import min_pairwise_distance, settling_time, spacing
from uavswarm.core.types import VehicleStatus
from uavswarm.sim.closedloop import SimSpec, paper_scenario_2, simulate
from uavswarm.world.layout import Layout


def run(n: int, law: PhaseLaw, **params: float | tuple[float, float]) -> tuple[list[float | None], float]:
    tl = paper_scenario_2(**params)  # type: ignore[arg-type]
    r = simulate(SimSpec(agents=n, timeline=tl, duration=70.0, law=law, layout=Layout.PAPER))
    pos, t = r.positions_array(), np.array(r.times)
    airborne = [k for k in range(len(t)) if np.all(pos[k, :, 2] > 0.05)]
    min_d = min(min_pairwise_distance([tuple(p) for p in pos[k]]) for k in airborne)
    settle: list[float | None] = []
    for (tc, cmd), te in zip(tl, (30.0, 50.0, 70.0), strict=True):
        ks = [k for k in range(len(t)) if tc <= t[k] < te]
        errs = [spacing(cmd.formation, [(p[0], p[1]) for p in pos[k]]).max_error for k in ks]
        settle.append(settling_time([float(t[k]) for k in ks], errs, 0.05, tc, te))
    assert all(s is VehicleStatus.FLYING for s in r.status[-1])
    return settle, min_d


@pytest.mark.parametrize(
    ("n", "params"),
    [
        (4, {}),
        (6, {"radius": 0.9, "target": (0.4, -0.3), "altitude": 1.1, "alpha_f": -0.6, "alpha_s": 4.0}),
        # The odd N of the paper's experiments; the agent processes fly N = 4 and 6
        # (tests/system/test_paper_scenario.py).
        (3, {"radius": 0.9, "target": (0.3, -0.2), "altitude": 1.0, "alpha_f": -0.6, "alpha_s": 4.0}),
        (5, {"radius": 0.7, "target": (0.5, 0.5), "altitude": 0.6, "alpha_f": 2.0, "alpha_s": 4.5}),
    ],
)
def test_default_law_reaches_every_objective(n: int, params: dict[str, float]) -> None:
    settle, min_d = run(n, PhaseLaw(), **params)
    assert all(s is not None and s <= 15.0 for s in settle), settle
    assert min_d > RHO_C


@pytest.mark.parametrize("order", [(0, 1, 2, 3), (3, 2, 1, 0), (1, 3, 0, 2)])
def test_staggered_command_delivery_keeps_rho_c(order: tuple[int, ...]) -> None:
    """A put reaches the agents ticks apart; the formation still starts without a near miss."""
    tl = paper_scenario_2(altitude=0.9)[:1]
    r = simulate(SimSpec(agents=4, timeline=tl, duration=25.0, command_delays=tuple(0.01 * k for k in order)))
    pos, t = r.positions_array(), np.array(r.times)
    airborne = [k for k in range(len(t)) if np.all(pos[k, :, 2] > 0.05)]
    # 0.30 m measured with the spacing-following repulsion radius (0.32-0.35 m with the
    # paper's fixed rho_0 = 1 m, which keeps formations tighter than 1 m from settling).
    assert min(min_pairwise_distance([tuple(p) for p in pos[k]]) for k in airborne) > 1.75 * RHO_C


def test_paper_law_as_printed_fails_n4() -> None:
    """The printed harmonic bound leaves the N = 4 circle uneven (docs/formation-laws.md)."""
    settle, _ = run(4, PhaseLaw.named(LawName.PAPER))
    assert settle[0] is None
