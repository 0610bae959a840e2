"""A scenario whose world stops answering (SIGSTOP) ends stalled: what was flown is saved
in --out and marked so, never a pass, exit 1, with one line saying why."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from .conftest import BIN, RunningSwarm, gone, print_logs, wait_for

pytestmark = pytest.mark.system

TIMELINE = ["paper-2", "--start", "3", "--hold", "60", "--clock", "lockstep", "--json"]
"""The circle at 3 s, the line not before 63 s: a stall at 5 s has flown the circle alone."""


@contextlib.contextmanager
def stopped(pid: int) -> Iterator[None]:
    """Process ``pid`` stopped (SIGSTOP) for the block, continued after it however it ends."""
    os.kill(pid, signal.SIGSTOP)
    try:
        yield
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGCONT)


def _background(argv: list[str], tmp_path: Path) -> tuple[subprocess.Popen[bytes], Path, Path]:
    out_path, err_path = tmp_path / "operator.out", tmp_path / "operator.err"
    with out_path.open("w") as out, err_path.open("w") as err:
        proc = subprocess.Popen(
            argv, stdin=subprocess.DEVNULL, stdout=out, stderr=err, start_new_session=True
        )
    return proc, out_path, err_path


def _check_saved(run: Path, printed: Path, stderr: str) -> None:
    """The report printed and the one saved: stalled after the circle, not a pass."""
    assert "STALLED at t = " in stderr and "(phases flown: circle; the last cut short)" in stderr, stderr
    assert "PASS" not in stderr and "Traceback" not in stderr, stderr
    line = [s for s in stderr.splitlines() if s.startswith("operator: scenario stalled")]
    assert len(line) == 1, stderr
    assert "(the world's time stopped at t = " in line[0], line
    assert line[0].endswith(f"not a complete run; what was flown is saved in {run}/, marked stalled"), line
    for report in (json.loads(printed.read_text()), json.loads((run / "report.json").read_text())):
        assert report["passed"] is False and report["interrupted"] is True
        assert report["stalled"].startswith("the world's time stopped at t = "), report["stalled"]
        assert [p["label"] for p in report["phases"]] == ["circle"]
    assert "STALLED" in (run / "report.txt").read_text()
    assert (run / "flight.json.gz").stat().st_size > 0


def test_scenario_saves_what_it_flew_when_the_world_stops(
    start_swarm: Callable[..., RunningSwarm], swarm_name: str, tmp_path: Path
) -> None:
    swarm = start_swarm(2, swarm_name)
    run = tmp_path / "run"
    argv = [str(BIN / "operator"), "scenario", *TIMELINE, "--out", str(run), "--swarm", swarm_name]
    proc, printed, err = _background(argv, tmp_path)
    try:
        wait_for(lambda: "[  5.0/" in err.read_text(), 120.0, "the scenario at 5 s, the circle flown")
        with stopped(swarm.local.child("world").pid):
            proc.wait(60.0)  # 10 s of a world that does not move, then the report saved
        stderr = err.read_text()
        assert proc.returncode == 1, stderr
        _check_saved(run, printed, stderr)
    except BaseException:
        print_logs(err, tmp_path)
        raise
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_up_saves_what_it_flew_when_its_world_stops(tmp_path: Path, swarm_name: str) -> None:
    """Its world continued once the report is out, so that its agents land and every process
    exits 0: the exit status is the stall's alone."""
    run = tmp_path / "run"
    argv = [str(BIN / "operator"), "up", "--agents", "2", "--scenario", *TIMELINE, "--out", str(run)]
    proc, printed, err = _background([*argv, "--swarm", swarm_name], tmp_path)
    pids: list[int] = []
    try:
        wait_for(lambda: "[  5.0/" in err.read_text(), 120.0, "the scenario at 5 s, the circle flown")
        processes = json.loads((run / "processes.json").read_text())
        pids = [int(p) for p in processes.values()]
        with stopped(int(processes["world"])):
            wait_for(lambda: "STALLED at t = " in err.read_text(), 60.0, "the report, stalled")
        proc.wait(90.0)
        stderr = err.read_text()
        assert proc.returncode == 1, stderr
        assert "all 3 processes exited 0" in stderr, stderr
        _check_saved(run, printed, stderr)
        assert [pid for pid in pids if not gone(pid)] == []
    except BaseException:
        print_logs(err, tmp_path)
        raise
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pid in pids:
            if not gone(pid):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
