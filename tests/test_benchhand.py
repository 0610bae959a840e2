"""lab/benchhand.py's command line: what it refuses before it starts anything."""

from __future__ import annotations

from pathlib import Path

import pytest

from uavswarm.lab import benchhand


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--agents", "1"], "--agents must be 2 or more, got 1"),
        (["--measure", "0"], "--measure must be a positive number of seconds, got 0.0"),
        (["--measure", "nan"], "--measure must be a positive number of seconds, got nan"),
    ],
)
def test_bad_arguments_are_refused_before_any_process_starts(
    argv: list[str],
    message: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    started: list[str] = []
    monkeypatch.setattr(benchhand.ByHand, "start", lambda self, name, *command: started.append(name))
    with pytest.raises(SystemExit) as exc:
        benchhand.main([*argv, "--logs", str(tmp_path / "hand")])
    assert exc.value.code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1].endswith(message)
    assert started == [] and not (tmp_path / "hand").exists()
