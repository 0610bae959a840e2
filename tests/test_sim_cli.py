"""`operator sim`'s checks: a flight that makes no sense, or that no machine holds, is a
usage error before anything flies, one line naming the flag."""

from __future__ import annotations

import pytest

from uavswarm.operator import cli as operator_cli


@pytest.mark.parametrize(
    ("flags", "said"),
    [
        (["--seed", "-1"], "--seed must be >= 0, got -1"),
        (["--duration", "1e-12"], "--duration must be a control period or more past 0 s, got 1e-12"),
        (
            ["--scenario", "paper-2", "--duration", "35.001"],
            "--duration must be a control period or more past 35 s, got 35.001",
        ),
        (["--duration", "nan"], "--duration must be a control period or more past 0 s, got nan"),
        (
            ["--law", "paper-self", "--law-param", "hops=3"],
            "--law-param 'hops=3': law paper-self has no parameter 'hops' (gain, max_speed, predicts)",
        ),
        (
            ["--target", "1e9", "0"],
            "--radius, --target and --altitude: the circle's references would reach 1e+09 m along an"
            " axis, beyond the arena's +-1000 m",
        ),
        (
            ["--altitude", "1e6"],
            "--radius, --target and --altitude: the circle's references would reach 1e+06 m along an"
            " axis, beyond the arena's +-1000 m",
        ),
    ],
)
def test_a_flight_that_makes_no_sense_is_a_usage_error(
    flags: list[str], said: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_:
        operator_cli.main(["sim", "--agents", "3", *flags])
    assert exit_.value.code == 2
    assert capsys.readouterr().err.splitlines()[-1] == f"operator: error: {said}"


def test_a_batch_no_machine_holds_is_refused_before_it_flies(capsys: pytest.CaptureFixture[str]) -> None:
    """Both documented maxima at once: 10,000 runs of 1,024 robots, 262 GB of tables over pairs."""
    with pytest.raises(SystemExit) as exit_:
        operator_cli.main(["sim", "--agents", "1024", "--runs", "10000", "--duration", "0.5"])
    assert exit_.value.code == 2
    line = capsys.readouterr().err.splitlines()[-1]
    said = "operator: error: --runs 10000 of --agents 1024: their tables over pairs take about 262.1 GB"
    assert line.startswith(said)
    assert line.endswith("fly fewer runs at a time, or send them to a cluster (--scheduler)")
