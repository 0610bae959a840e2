"""A run's directory: made and checked before a run, cleared of an earlier run's files."""

from __future__ import annotations

from pathlib import Path

import pytest

from uavswarm.operator.args import ArgumentError
from uavswarm.operator.rundir import default_run_dir, prepare_run_dir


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
