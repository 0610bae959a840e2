"""Flags out of range are refused by the operator with one line naming them, exit 2,
before any session opens or process starts."""

from __future__ import annotations

import pytest

from uavswarm.operator.cli import main


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["scenario", "paper-2", "--agents", "-1"], "--agents must be >= 1"),
        (["scenario", "paper-2", "--agents", "0"], "--agents must be >= 1"),
        (["up", "--agents", "2", "--ready-timeout", "-1"], "--ready-timeout must be > 0"),
        (["up", "--agents", "2", "--ready-timeout", "nan"], "--ready-timeout must be > 0"),
        (["watch", "--save", "x.rrd", "--duration", "-5"], "--duration must be > 0"),
        (["watch", "--save", "x.rrd", "--duration", "0"], "--duration must be > 0"),
    ],
)
def test_a_flag_out_of_range_is_a_usage_error_naming_it(
    argv: list[str], flag: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exited:
        main(argv)
    assert exited.value.code == 2
    assert flag in capsys.readouterr().err.splitlines()[-1]
