"""A run's directory: made and checked before a run, cleared of an earlier run's files."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from uavswarm.common.session import NetworkOptions
from uavswarm.operator import launcher
from uavswarm.operator.args import ArgumentError
from uavswarm.operator.commands import _save_run
from uavswarm.operator.launcher import LocalSwarm
from uavswarm.operator.rundir import PROCESSES, ROUTER_CONFIG, default_run_dir, log_name, prepare_run_dir
from uavswarm.operator.verdict import RunReport
from uavswarm.record.flightlog import FlightLog


def test_an_earlier_runs_files_are_removed_and_nothing_else(tmp_path: Path) -> None:
    earlier = ["report.json", "flight.json.gz", "run.rrd", "agent-2.log", "agent-7.1.log", "world.log"]
    for name in [*earlier, "notes.txt"]:
        (tmp_path / name).write_text("an earlier run")
    (tmp_path / "figures").mkdir()
    assert prepare_run_dir(tmp_path) == tmp_path
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figures", "notes.txt"]


def test_a_directory_that_cannot_be_made_or_cleared_is_a_usage_error(tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("")
    with pytest.raises(ArgumentError, match=r"^--out .*/afile/run: Not a directory$"):
        prepare_run_dir(tmp_path / "afile" / "run")
    (tmp_path / "run" / "report.json").mkdir(parents=True)
    with pytest.raises(ArgumentError, match=r"^--out .*/run: report.json is a directory$"):
        prepare_run_dir(tmp_path / "run")


def test_runs_started_in_the_same_second_get_directories_of_their_own(tmp_path: Path) -> None:
    made = [default_run_dir(tmp_path) for _ in range(3)]
    assert len(set(made)) == 3 and all(p.is_dir() for p in made)


class _Child:
    """A process started (``subprocess.Popen``) that ends when told to."""

    def __init__(self, argv: list[str], **_kwargs: object) -> None:
        self.pid, self.returncode = 1000, None

    def poll(self) -> int | None:
        return self.returncode

    def send_signal(self, signum: int) -> None:
        self.returncode = -signum

    kill = send_signal

    def wait(self, timeout: float | None = None) -> int | None:
        return self.returncode


def test_what_a_run_writes_is_what_the_next_run_clears(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The files ``up`` and ``scenario`` write, by the names they write them under: the
    processes' logs (a world and an agent restarted too), the router's, processes.json
    and the saved run."""
    monkeypatch.setattr(launcher.subprocess, "Popen", _Child)
    swarm = LocalSwarm(agents=2, net=NetworkOptions(swarm="t"), out_dir=tmp_path)
    swarm.start()
    swarm.start_world()
    swarm.start_agent(2)
    swarm.stop()
    (tmp_path / ROUTER_CONFIG).write_text("{}")
    (tmp_path / log_name("router")).write_text("")
    (tmp_path / PROCESSES).write_text("{}")
    assert _save_run(tmp_path, RunReport(scenario="x", phases=[], min_distance=math.inf), FlightLog("x"))
    written = sorted(p.name for p in tmp_path.iterdir())
    assert {"world.log", "world.1.log", "agent-1.log", "agent-2.log", "agent-2.1.log", "report.json"} <= set(
        written
    )
    prepare_run_dir(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [], written
