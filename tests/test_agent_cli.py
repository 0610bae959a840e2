"""uav-agent's flags: a value the agent cannot fly with, or one that has no effect, is
refused before the session opens (exit 2, naming the flag)."""

from __future__ import annotations

import pytest

from uavswarm.agent import cli as agent_cli
from uavswarm.agent.config import AgentConfig


def _refused(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        agent_cli.main(["--id", "1", *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("uav-agent: error: ")
    return err


@pytest.mark.parametrize("value", ["-1", "nan", "inf", "-inf"])
def test_a_tracking_error_bound_that_is_not_a_positive_distance_is_refused(
    value: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """-1 divided the error by a negative bound (ZeroDivisionError on the first tick at 0
    error), nan silently meant unbounded."""
    err = _refused([f"--max-tracking-error={value}"], capsys)
    assert "--max-tracking-error" in err and value in err


def test_a_zero_tracking_error_bound_is_unbounded() -> None:
    args = agent_cli.build_parser().parse_args(["--id", "1", "--max-tracking-error", "0"])
    assert agent_cli.max_tracking_error_of(args) is None
    args = agent_cli.build_parser().parse_args(["--id", "1", "--max-tracking-error", "0.5"])
    assert agent_cli.max_tracking_error_of(args) == 0.5


@pytest.mark.parametrize("bound", [0.0, -0.2, float("nan"), float("inf")])
def test_the_config_refuses_a_tracking_error_bound_that_is_not_a_positive_distance(bound: float) -> None:
    with pytest.raises(ValueError, match="max tracking error"):
        AgentConfig(id=1, max_tracking_error=bound)
    assert AgentConfig(id=1, max_tracking_error=None).max_tracking_error is None
