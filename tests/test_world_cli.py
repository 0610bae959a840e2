"""uav-world's flags: a value the world cannot run with, or one that has no effect, is
refused before the session opens (exit 2, naming the flag)."""

from __future__ import annotations

import pytest

from uavswarm.core.constants import MAX_PHYSICS_RATE, MIN_PHYSICS_RATE
from uavswarm.world import cli as world_cli
from uavswarm.world.options import WorldNodeOptions, check_failsafe, check_measure_rate
from uavswarm.world.sim import WorldConfig


def _refused(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        world_cli.main(["--agents", "2", *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("uav-world: error: ")
    return err


@pytest.mark.parametrize(
    ("argv", "least"),
    [
        (["--failsafe-timeout", "0.001"], "0.02 s"),
        (["--failsafe-timeout", "0.15", "--measure-rate", "10"], "0.2 s"),
    ],
)
def test_a_failsafe_timeout_under_two_measurement_periods_is_refused(
    argv: list[str], least: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """0.001 s landed every vehicle between its agent's commands: none ever took off."""
    err = _refused(argv, capsys)
    assert "--failsafe-timeout" in err and "--measure-rate" in err and least in err


def test_a_failsafe_timeout_of_two_measurement_periods_is_taken() -> None:
    check_failsafe(0.02, 100.0)
    check_failsafe(0.5, 4.0)
    with pytest.raises(ValueError, match="--failsafe-timeout"):
        check_failsafe(float("nan"), 100.0)


@pytest.mark.parametrize("timeout", [0.0, -1.0, float("nan"), float("inf")])
def test_the_world_config_refuses_a_failsafe_timeout_that_is_not_positive_and_finite(timeout: float) -> None:
    with pytest.raises(ValueError, match="failsafe timeout"):
        WorldConfig(agents=1, failsafe_timeout=timeout)


@pytest.mark.parametrize("rate", ["inf", "nan", "1e9", "20001", "499"])
def test_a_physics_rate_out_of_bounds_is_refused(rate: str, capsys: pytest.CaptureFixture[str]) -> None:
    """inf and nan were tracebacks once the session was open; 1e9 ran 0.02 s of simulation in 6 s."""
    err = _refused(["--physics-rate", rate], capsys)
    assert f"--physics-rate must be in [{MIN_PHYSICS_RATE:g}, {MAX_PHYSICS_RATE:g}] Hz" in err


def test_the_physics_rate_bounds_are_taken() -> None:
    assert WorldConfig(agents=1, physics_rate=MAX_PHYSICS_RATE).physics_rate == MAX_PHYSICS_RATE
    assert WorldConfig(agents=1, physics_rate=MIN_PHYSICS_RATE).physics_rate == MIN_PHYSICS_RATE


def test_a_measure_rate_that_does_not_divide_the_physics_rate_is_refused(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """300 Hz at 500 Hz of physics silently measured at 250 Hz."""
    err = _refused(["--measure-rate", "300"], capsys)
    assert "--measure-rate 300 Hz does not divide --physics-rate 500 Hz" in err
    assert "nearest: 250 or 500 Hz" in err


def test_a_measure_rate_above_the_physics_rate_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    err = _refused(["--measure-rate", "1000"], capsys)
    assert "--measure-rate 1000 Hz is above --physics-rate 500 Hz" in err


@pytest.mark.parametrize(
    ("measure", "physics"), [(100.0, 500.0), (500.0, 500.0), (300.0, 600.0), (4.0, 1000.0)]
)
def test_a_measure_rate_that_divides_the_physics_rate_is_taken(measure: float, physics: float) -> None:
    check_measure_rate(measure, physics)


@pytest.mark.parametrize(("measure", "physics"), [(150.0, 500.0), (450.0, 600.0), (7.0, 1000.0)])
def test_a_measure_rate_that_does_not_divide_is_refused_by_the_check(measure: float, physics: float) -> None:
    with pytest.raises(ValueError, match="does not divide"):
        check_measure_rate(measure, physics)


@pytest.mark.parametrize("flag", ["--real-time-factor", "--lockstep-timeout"])
def test_a_lockstep_flag_with_the_real_time_clock_is_refused(
    flag: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """Both were silently ignored: the real-time clock paces the physics to the wall (operator up
    refuses the same)."""
    err = _refused([flag, "5"], capsys)
    assert f"{flag} needs --clock lockstep" in err
    err = _refused(["--clock", "realtime", flag, "5"], capsys)
    assert f"{flag} needs --clock lockstep" in err


def test_the_lockstep_flags_are_taken_with_the_lockstep_clock(monkeypatch: pytest.MonkeyPatch) -> None:
    made: list[WorldNodeOptions] = []

    class StartedError(Exception):
        """The world got past its checks: it would set up its log and open its session."""

    def record(**kwargs: object) -> WorldNodeOptions:
        made.append(WorldNodeOptions(**kwargs))  # type: ignore[arg-type]
        return made[-1]

    def started(*_args: object) -> None:
        raise StartedError

    monkeypatch.setattr(world_cli, "WorldNodeOptions", record)
    monkeypatch.setattr(world_cli, "setup_logging", started)
    lockstep = ["--clock", "lockstep", "--real-time-factor", "5", "--lockstep-timeout", "0.5"]
    with pytest.raises(StartedError):
        world_cli.main(["--agents", "2", *lockstep])
    assert (made[-1].real_time_factor, made[-1].lockstep_timeout) == (5.0, 0.5)
    with pytest.raises(StartedError):
        world_cli.main(["--agents", "2"])
    assert made[-1].lockstep_timeout == WorldNodeOptions().lockstep_timeout
