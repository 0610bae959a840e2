"""``operator up`` stopped by a signal (SIGHUP, a closed terminal's, as SIGTERM): it stops
every process it started, exits with 128 + the signal's number, and an interrupted
scenario is saved as such, never a pass."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from ..terminal import from_a_terminal
from .conftest import BIN, gone, print_logs, wait_for

pytestmark = pytest.mark.system


@contextlib.contextmanager
def operator_up(tmp_path: Path, *args: str) -> Iterator[tuple[subprocess.Popen[bytes], Path]]:
    """``operator up ARGS`` in the background, its stderr in a file; on failure its stderr
    and every process log printed; whatever it started is killed at the end."""
    err_path = tmp_path / "operator.err"
    with err_path.open("w") as err:
        proc = subprocess.Popen(
            from_a_terminal([str(BIN / "operator"), "up", *args]),
            stdin=subprocess.DEVNULL,
            stdout=(tmp_path / "operator.out").open("w"),
            stderr=err,
            start_new_session=True,
        )
    try:
        yield proc, err_path
    except BaseException:
        print_logs(err_path, tmp_path)
        raise
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pid in _started(tmp_path):
            if not gone(pid):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)


def _started(tmp_path: Path) -> list[int]:
    """The pids ``operator up`` wrote to processes.json under ``tmp_path``."""
    pids: list[int] = []
    for path in tmp_path.rglob("processes.json"):
        with contextlib.suppress(ValueError, OSError):
            pids += [int(p) for p in json.loads(path.read_text()).values()]
    return pids


@pytest.mark.parametrize(
    "signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=["SIGINT", "SIGTERM", "SIGHUP"]
)
def test_a_signal_in_a_scenario_saves_it_interrupted_and_exits_128_plus_n(
    tmp_path: Path, swarm_name: str, signum: int
) -> None:
    out = tmp_path / "run"
    flags = ["--agents", "2", "--scenario", "paper-2", "--start", "3", "--hold", "60", "--json"]
    with operator_up(tmp_path, *flags, "--clock", "lockstep", "--out", str(out), "--swarm", swarm_name) as (
        proc,
        err,
    ):
        # The circle is commanded at 3 s; the progress line at 5 s comes after it.
        wait_for(lambda: "[  5.0/" in err.read_text(), 120.0, "the scenario at 5 s, the circle flown")
        pids = _started(tmp_path)
        proc.send_signal(signum)
        proc.wait(60.0)
        text = err.read_text()
        assert proc.returncode == 128 + signum, text
        assert "PASS" not in text and "INTERRUPTED" in text, text
        assert f"scenario interrupted by {signal.Signals(signum).name}" in text, text
        printed = json.loads((tmp_path / "operator.out").read_text())
        saved = json.loads((out / "report.json").read_text())
        for report in (printed, saved):
            assert report["interrupted"] is True and report["passed"] is False
            assert [p["label"] for p in report["phases"]] == ["circle"]
        assert (out / "flight.json.gz").exists()
        assert pids and [pid for pid in pids if not gone(pid)] == []


def test_a_signal_while_the_swarm_comes_up_stops_it_at_once(tmp_path: Path, swarm_name: str) -> None:
    """Agents that cannot find each other (no multicast, nothing to connect to) never come
    up: SIGINT in that wait ends it now, not at --ready-timeout."""
    out = tmp_path / "run"
    flags = ["--agents", "2", "--no-multicast", "--ready-timeout", "120", "--out", str(out)]
    with operator_up(tmp_path, *flags, "--swarm", swarm_name) as (proc, err):
        wait_for(lambda: "started world and 2 agents" in err.read_text(), 60.0, "the processes started")
        pids = _started(tmp_path)
        proc.send_signal(signal.SIGINT)
        proc.wait(40.0)  # the agents' grace to land, well below the 120 s of the wait
        text = err.read_text()
        assert proc.returncode == 130, text
        assert "stopped by SIGINT while the swarm came up" in text, text
        assert pids and [pid for pid in pids if not gone(pid)] == []
