"""The paper's timelines and the shorter ones ``--start`` and ``--hold`` make."""

from __future__ import annotations

import pytest

from uavswarm.core.formation import Formation, Shape
from uavswarm.core.timelines import Fault, ScenarioParams, paper_1, paper_2
from uavswarm.core.types import FaultAction
from uavswarm.operator import cli as operator_cli


def test_the_paper_timelines_are_section_vi() -> None:
    two = paper_2()
    assert [t for t, _ in two.events] == [15.0, 30.0, 50.0] and two.end == 70.0
    shapes = [e.shape for _, e in two.events if isinstance(e, Formation)]
    assert shapes == [Shape.CIRCLE, Shape.LINE, Shape.SECTOR]
    one = paper_1()
    assert [t for t, _ in one.events] == [15.0, 30.0, 50.0] and one.end == 70.0
    assert [e for _, e in one.events[1:]] == [Fault(FaultAction.FAIL, 1), Fault(FaultAction.RECOVER, 1)]


def test_start_and_hold_move_the_events() -> None:
    short = ScenarioParams(start=5.0, hold=12.0)
    assert [t for t, _ in paper_2(short).events] == [5.0, 17.0, 29.0] and paper_2(short).end == 41.0
    assert [t for t, _ in paper_1(short).events] == [5.0, 17.0, 29.0] and paper_1(short).end == 41.0
    later = paper_2(ScenarioParams(start=20.0))  # the paper's holds after a later start
    assert [t for t, _ in later.events] == [20.0, 35.0, 55.0] and later.end == 75.0


@pytest.mark.parametrize(
    ("flags", "message"),
    [(["--start", "1"], "start must be >= 3 s"), (["--hold", "2"], "hold must be >= 5 s")],
)
def test_up_refuses_a_timeline_too_short_to_fly(
    flags: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_:
        operator_cli.main(["up", "--agents", "2", "--scenario", "paper-2", *flags])
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err


def test_sim_refuses_a_scenario_formation_its_checks_refuse(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        operator_cli.main(["sim", "--agents", "2", "--scenario", "paper-2", "--alpha", "nan"])
    assert exit_.value.code == 2
    assert "paper-2's formations: alpha must be finite, got nan" in capsys.readouterr().err
