"""uav-agent's flags: a value the agent cannot fly with, or one that has no effect, is
refused before the session opens (exit 2, naming the flag)."""

from __future__ import annotations

import pytest

from uavswarm.agent import cli as agent_cli
from uavswarm.agent.config import AgentConfig
from uavswarm.agent.flags import law_from_args
from uavswarm.agent.node import NodeOptions, RadioMode
from uavswarm.core.laws import PhaseLaw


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


@pytest.mark.parametrize(
    ("rate", "timeout"), [("100", "0.001"), ("100", "0.019"), ("10", "0.1"), ("100", "inf")]
)
def test_a_neighbour_timeout_under_two_control_periods_is_refused(
    rate: str, timeout: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """0.001 s at 100 Hz dropped every neighbour before the next tick: no formation, no repulsion."""
    err = _refused(["--rate", rate, "--neighbour-timeout", timeout], capsys)
    assert "--neighbour-timeout" in err and "2 control periods" in err and "--rate" in err


def test_a_neighbour_timeout_of_two_control_periods_is_taken() -> None:
    assert NodeOptions(rate_hz=100.0, neighbour_timeout=0.02).neighbour_timeout == 0.02
    assert NodeOptions(rate_hz=10.0, neighbour_timeout=0.2).neighbour_timeout == 0.2


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf"])
def test_a_direct_range_that_is_not_a_positive_distance_is_refused(
    value: str, capsys: pytest.CaptureFixture[str]
) -> None:
    err = _refused(["--radio", "direct", f"--range={value}"], capsys)
    assert "--range must be a positive distance" in err


def test_a_range_without_the_direct_radio_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    """The world's radio ignored --range: it has its own (uav-world --rho-comm)."""
    err = _refused(["--range", "5"], capsys)
    assert "--range" in err and "--radio direct" in err
    assert NodeOptions(radio=RadioMode.DIRECT, direct_range=5.0).direct_range == 5.0


@pytest.mark.parametrize("law", ["paper", "paper-self"])
def test_ring_hops_on_a_kuramoto_law_is_refused(law: str, capsys: pytest.CaptureFixture[str]) -> None:
    """Eqs. (13) and (15) sum over every neighbour heard: the Kuramoto laws never read hops."""
    err = _refused(["--law", law, "--ring-hops", "3"], capsys)
    assert f"--ring-hops has no effect on --law {law}" in err


def test_ring_hops_on_a_ring_law_is_taken() -> None:
    args = agent_cli.build_parser().parse_args(["--id", "1", "--law", "ring", "--ring-hops", "3"])
    law = law_from_args(args)
    assert isinstance(law, PhaseLaw) and law.hops == 3


@pytest.mark.parametrize("law", ["paper", "paper-self"])
def test_a_hops_law_param_on_a_kuramoto_law_is_refused(law: str, capsys: pytest.CaptureFixture[str]) -> None:
    """--law-param hops=3 is --ring-hops 3 by another name: refused too, in one line."""
    err = _refused(["--law", law, "--law-param", "hops=3"], capsys)
    assert err.endswith(
        f"--law-param 'hops=3': law {law} has no parameter 'hops' (gain, max_speed, predicts)"
    ), err


def test_a_hops_law_param_on_a_ring_law_is_taken() -> None:
    args = agent_cli.build_parser().parse_args(["--id", "1", "--law", "ring", "--law-param", "hops=3"])
    law = law_from_args(args)
    assert isinstance(law, PhaseLaw) and law.hops == 3


def test_a_scheduling_policy_not_offered_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    err = _refused(["--scheduling", "fifo"], capsys)
    assert "--scheduling" in err and "'fifo'" in err and "batch" in err


@pytest.mark.parametrize(
    ("argv", "scheduling"),
    [
        ([], "batch"),
        (["--clock", "lockstep"], "normal"),
        (["--rt-priority", "20"], "normal"),
        (["--scheduling", "normal"], "normal"),
        (["--clock", "lockstep", "--scheduling", "batch"], "batch"),
    ],
)
def test_the_agents_threads_are_batched_in_real_time_at_no_priority_unless_told(
    argv: list[str], scheduling: str
) -> None:
    assert agent_cli.scheduling_of(agent_cli.build_parser().parse_args(["--id", "1", *argv])) == scheduling
