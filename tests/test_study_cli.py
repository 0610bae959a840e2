"""``operator study``'s command line: what it refuses before any flight, and what it writes.

The sweep itself is replaced by rows made up for each cell (tests/test_study.py flies cells)."""

from __future__ import annotations

import errno
import io
import json
import os
import re
import signal
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import pytest

from uavswarm.lab import procstat, study, studyresults
from uavswarm.lab.study import Cell
from uavswarm.operator.cli import main

from .terminal import operator_cli
from .waiting import wait_for

STUDY = ["study", "--laws", "ring-unrolled", "--n", "2", "--sizings", "R=0.8", "--disturbance", "none"]
STUDY += ["--seeds", "1", "--jobs", "1"]


def _row(cell: Cell, seeds: int) -> dict[str, object]:
    return {
        "law": cell.law_label,
        "n": cell.n,
        "sizing": cell.sizing,
        "start": cell.start,
        "disturbed": cell.disturbed,
        "params": list(cell.params),
        "shape": "circle" if cell.start in ("transitions", "random-circle") else cell.start[7:],
        "seeds": seeds,
        "spread_max": 0.001,
        "min_distance": 0.5,
        "converged_2": seeds,
        "converged_5": seeds,
        "converge_2_max": 5.0,
        "converge_5_max": 4.0,
        "runs_below_rho_c": 0,
        "wall_s": 1.0,
    }


@pytest.fixture
def flown(monkeypatch: pytest.MonkeyPatch) -> list[Cell]:
    """The cells the study asked to fly, each given a made-up row."""
    cells: list[Cell] = []

    def sweep(todo: Sequence[Cell], seeds: int, jobs: int, log: bool = True, client: object = None) -> list:
        cells.extend(todo)
        return [_row(c, seeds) for c in todo]

    monkeypatch.setattr(study, "sweep", sweep)
    return cells


def _refused(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    return capsys.readouterr().err.strip().splitlines()[-1]


GOOD = {
    "meta": {"command": "operator study"},
    "rows": [_row(Cell("paper", 3, "R=0.8", "random-line", False), 1)],
}
MISSING = {"meta": {}, "rows": [{"law": "paper", "n": 3}]}


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("not json", "is not JSON"),
        ('{"foo": 1}', "is not a study's results"),
        (json.dumps(MISSING), "row 0 has no sizing, start, disturbed"),
        (json.dumps({"meta": {}, "rows": [{**GOOD["rows"][0], "n": "3"}]}), "row 0: n is '3'"),
    ],
)
def test_merge_checks_the_results_before_flying(
    text: str, needle: str, tmp_path: Path, flown: list[Cell], capsys: pytest.CaptureFixture[str]
) -> None:
    results = tmp_path / "r.json"
    results.write_text(text)
    line = _refused([*STUDY, "--merge", "--results", str(results), "--out", str(tmp_path / "p.md")], capsys)
    assert f"--results {results}" in line and needle in line, line
    assert flown == [] and results.read_text() == text


def test_missing_flies_only_the_cells_not_saved_at_these_seeds(
    tmp_path: Path, flown: list[Cell], capsys: pytest.CaptureFixture[str]
) -> None:
    """A sweep cut short completed: the cells --results has rows of at --seeds are kept and
    not flown; one saved at other seeds is flown again; the file then has every cell once."""
    results, page = tmp_path / "r.json", tmp_path / "p.md"
    todo = study.cells(["ring-unrolled"], [2], (False,), ("R=0.8",), [])
    assert len(todo) >= 3
    saved = [_row(todo[0], 1), _row(todo[1], 7)]  # the second at other seeds
    results.write_text(json.dumps({"meta": {"command": "operator study"}, "rows": [*saved, *GOOD["rows"]]}))
    assert main([*STUDY, "--missing", "--results", str(results), "--out", str(page)]) == 0
    assert flown == todo[1:]
    assert f"1 of {len(todo)} cells are in {results} with --seeds 1; flying the other {len(todo) - 1}" in (
        capsys.readouterr().err
    )
    rows = json.loads(results.read_text())["rows"]
    keys = [(r["law"], r["n"], r["sizing"], r["start"], r["disturbed"]) for r in rows]
    assert sorted(keys, key=str) == sorted(
        [c.row_key for c in todo] + [("paper", 3, "R=0.8", "random-line", False)], key=str
    )
    assert all(r["seeds"] == 1 for r in rows)
    flown.clear()
    assert main([*STUDY, "--missing", "--results", str(results), "--out", str(page)]) == 0
    assert flown == []  # complete: nothing left to fly, the page written again
    assert json.loads(results.read_text())["rows"] == rows and "| `paper` |" in page.read_text()


def test_merge_keeps_the_cells_not_flown_again(tmp_path: Path, flown: list[Cell]) -> None:
    results, page = tmp_path / "r.json", tmp_path / "p.md"
    results.write_text(json.dumps(GOOD))
    assert main([*STUDY, "--merge", "--results", str(results), "--out", str(page)]) == 0
    rows = json.loads(results.read_text())["rows"]
    assert [r["law"] for r in rows] == ["paper"] + ["ring-unrolled"] * len(flown)
    assert "| `paper` |" in page.read_text()


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("not json", "is not JSON"),
        ("", "is empty"),
        ('{"foo": 1}', "is not a study's results"),
        ("[1, 2]", "is not a study's results"),
        (json.dumps({"meta": {}, "rows": {}}), "'rows' is not a list"),
        (json.dumps({"meta": {}, "rows": [1]}), "row 0 is not an object"),
        (json.dumps(MISSING), "row 0 has no sizing"),
        (None, "is a directory"),
    ],
)
def test_render_only_says_what_is_wrong_with_the_results(
    text: str | None, needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    results = tmp_path / "r.json"
    if text is None:
        results.mkdir()
    else:
        results.write_text(text)
    line = _refused(
        ["study", "--render-only", "--results", str(results), "--out", str(tmp_path / "p.md")], capsys
    )
    assert f"--results {results}" in line and needle in line, line
    assert not (tmp_path / "p.md").exists()


def test_results_written_beside_and_renamed_so_a_failed_write_keeps_the_old(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A write that fails half-way (a full disk) leaves the earlier results whole."""
    results = tmp_path / "r.json"
    results.write_text(json.dumps(GOOD))
    real_open = io.open

    class Full:
        def __init__(self, f: io.TextIOWrapper) -> None:
            self.f = f

        def __enter__(self) -> Full:
            return self

        def __exit__(self, *exc: object) -> None:
            self.f.close()

        def write(self, data: str) -> int:
            self.f.write(data[: len(data) // 2])
            self.f.flush()
            raise OSError(errno.ENOSPC, "No space left on device")

    def opened(file: object, mode: str = "r", *args: object, **kwargs: object) -> object:
        f = real_open(file, mode, *args, **kwargs)  # type: ignore[call-overload]
        return Full(f) if "w" in mode else f

    monkeypatch.setattr(io, "open", opened)
    with pytest.raises(OSError, match="No space"):
        row = _row(Cell("ring", 2, "R=0.8", "transitions", False), 1)
        studyresults.save([row], results, {"command": "x"})
    monkeypatch.undo()
    assert json.loads(results.read_text()) == GOOD
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]


@pytest.mark.parametrize("render_only", [False, True], ids=["sweep", "render-only"])
def test_results_and_out_the_same_file_refused(
    render_only: bool, tmp_path: Path, flown: list[Cell], capsys: pytest.CaptureFixture[str]
) -> None:
    results = tmp_path / "r.json"
    results.write_text(json.dumps(GOOD))
    again = tmp_path / "sub" / ".." / "r.json"
    argv = ["study", "--render-only"] if render_only else STUDY
    line = _refused([*argv, "--results", str(results), "--out", str(again)], capsys)
    assert "--results and --out are the same file" in line, line
    assert flown == [] and json.loads(results.read_text()) == GOOD
    # A hard link is the same file under another name.
    link = tmp_path / "link.md"
    link.hardlink_to(results)
    line = _refused([*argv, "--results", str(results), "--out", str(link)], capsys)
    assert "--results and --out are the same file" in line, line
    assert flown == [] and json.loads(results.read_text()) == GOOD


@pytest.mark.parametrize(
    ("which", "render_only"),
    [("results", False), ("out", False), ("out", True)],
    ids=["results", "out", "render-only-out"],
)
def test_output_paths_that_cannot_be_written_refused_before_flying(
    which: str, render_only: bool, tmp_path: Path, flown: list[Cell], capsys: pytest.CaptureFixture[str]
) -> None:
    results, page = tmp_path / "r.json", tmp_path / "p.md"
    results.write_text(json.dumps(GOOD))
    (tmp_path / "bad.json").write_text("a file")
    (tmp_path / "adir").mkdir()
    argv = ["study", "--render-only"] if render_only else STUDY
    if which == "results":
        bad = ["--results", str(tmp_path / "bad.json" / "r.json"), "--out", str(page)]
        needle = f"cannot be written: {tmp_path / 'bad.json'} is not a directory"
    else:
        bad = ["--results", str(results), "--out", str(tmp_path / "adir")]
        needle = f"--out {tmp_path / 'adir'} is a directory"
    line = _refused([*argv, *bad], capsys)
    assert needle in line, line
    assert flown == [] and json.loads(results.read_text()) == GOOD and not page.exists()


def test_the_pages_directory_is_made(tmp_path: Path, flown: list[Cell]) -> None:
    results, page = tmp_path / "r.json", tmp_path / "new" / "p.md"
    assert main([*STUDY, "--results", str(results), "--out", str(page)]) == 0
    assert "| `ring-unrolled` |" in page.read_text()


def _children(pid: int) -> dict[int, str]:
    """The processes whose parent is ``pid``, each with its start time (so that a pid reused
    later is not taken for it)."""
    found: dict[int, str] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rpartition(")")[2].split()
        except OSError:  # it ended meanwhile
            continue
        if int(fields[1]) == pid:
            found[int(stat.parent.name)] = fields[19]
    return found


def _alive(pid: int, started: str) -> bool:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
    except OSError:
        return False
    return fields[19] == started and fields[0] != "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_stops_the_pool_and_its_workers(signum: int, tmp_path: Path) -> None:
    """SIGTERM used to end the study at once and leave its two workers flying (re-parented),
    SIGINT to wait for the cells in flight; both now stop the workers and say so."""
    results = tmp_path / "r.json"
    # Cells of many seconds each (N = 16, 8 seeds): the signal comes while they fly.
    argv = ["study", "--laws", "ring-unrolled", "--n", "16", "--sizings", "R=0.8", "--disturbance", "none"]
    argv += ["--seeds", "8", "--jobs", "2", "--results", str(results), "--out", str(tmp_path / "p.md")]
    proc = subprocess.Popen(operator_cli(*argv), stderr=subprocess.PIPE, text=True)
    workers: dict[int, str] = {}
    try:

        def pool_up() -> bool:
            workers.clear()
            workers.update(_children(proc.pid))
            return len(workers) >= 2 or proc.poll() is not None

        wait_for(pool_up, 180.0, "the pool's two workers")
        assert len(workers) >= 2 and proc.poll() is None, (workers, proc.returncode)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        left = [pid for pid, started in workers.items() if _alive(pid, started)]
        for pid in left:  # a failure here leaves nothing flying behind the test
            os.kill(pid, signal.SIGKILL)
    assert proc.returncode == 128 + signum, err
    name = signal.Signals(signum).name
    assert err.strip().splitlines()[-1] == (
        f"operator study: stopped by {name}: the cells in flight are stopped, {results} not written"
    ), err
    assert not results.exists()
    assert left == [], left


def test_the_pages_command_is_the_arguments_after_study(
    tmp_path: Path, flown: list[Cell], monkeypatch: pytest.MonkeyPatch
) -> None:
    """An option before the subcommand (``--log-level INFO``) is not taken for the study's."""
    results, page = tmp_path / "r.json", tmp_path / "p.md"
    given = [*STUDY[1:], "--results", str(results), "--out", str(page)]
    monkeypatch.setattr(sys, "argv", ["operator", "--log-level", "INFO", "study", *given])
    assert main(sys.argv[1:]) == 0
    meta = json.loads(results.read_text())["meta"]
    assert meta["command"] == "operator study " + " ".join(given)
    assert meta["command"] in page.read_text()


def test_the_results_record_the_machine_as_the_bench_does(tmp_path: Path, flown: list[Cell]) -> None:
    """The CPU's model (not only its architecture), the interpreter and the packages; the day."""
    results, page, keys = tmp_path / "r.json", tmp_path / "p.md", ("cpu", "cores", "interpreter")
    assert main([*STUDY, "--results", str(results), "--out", str(page)]) == 0
    meta, here = json.loads(results.read_text())["meta"], procstat.machine()
    assert [meta[k] for k in keys] == [here[k] for k in keys] and meta["packages"] == here["packages"]
    assert re.fullmatch(r"\d{4}-\d{2}-\d{2}", meta["date"]), meta["date"]
    assert f"{here['cores']} cores, {here['cpu']}, Python {here['python']}" in page.read_text()


def test_values_given_twice_are_flown_once_in_their_order(tmp_path: Path, flown: list[Cell]) -> None:
    argv = ["study", "--laws", "ring-unrolled", "paper", "ring-unrolled", "--n", "3", "2", "3"]
    argv += ["--sizings", "R=0.8", "R=0.8", "--disturbance", "none", "--seeds", "1", "--jobs", "1"]
    results = tmp_path / "r.json"
    assert main([*argv, "--results", str(results), "--out", str(tmp_path / "p.md")]) == 0
    assert len(flown) == len(set(flown)) == 2 * 2 * 1 * len(study.STARTS)
    assert len(json.loads(results.read_text())["rows"]) == len(flown)
    todo = study.cells(["b", "a", "b"], [3, 2, 3], [True, False, True], ["lambda=1", "R=0.8", "lambda=1"])
    assert list(dict.fromkeys((c.law, c.n, c.sizing, c.disturbed) for c in todo)) == [
        (law, n, sizing, disturbed)
        for law in ("b", "a")
        for n in (3, 2)
        for sizing in ("lambda=1", "R=0.8")
        for disturbed in (True, False)
    ]
    assert len(todo) == len(set(todo)) == 16 * len(study.STARTS)


@pytest.mark.parametrize("merge", [[], ["--merge"]])
def test_a_scheduler_lost_saves_the_cells_done_with_the_files_rows(
    merge: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The sweep's scheduler lost after two of its four cells (tests/system/test_cluster.py
    kills a real one): their rows are saved, with those the file had (neither lost, with
    or without --merge), the page not written, one line, exit 1."""
    from uavswarm.sim.cluster import SchedulerLostError

    def sweep(todo: Sequence[Cell], seeds: int, jobs: int, log: bool = True, client: object = None) -> list:
        raise SchedulerLostError("tcp://127.0.0.1:8786", {c: [_row(c, seeds)] for c in todo[:2]}, len(todo))

    monkeypatch.setattr(study, "sweep", sweep)
    results, page = tmp_path / "r.json", tmp_path / "p.md"
    results.write_text(json.dumps(GOOD))
    assert main([*STUDY, *merge, "--results", str(results), "--out", str(page)]) == 1
    err = capsys.readouterr().err.strip()
    assert err == (
        "operator study: the Dask scheduler at tcp://127.0.0.1:8786 was lost: 2 of 4 cells completed; "
        f"their rows are saved in {results}, with 1 earlier row of other cells; the page is not written "
        "(rerun with --missing to complete it)"
    )
    saved = json.loads(results.read_text())
    assert [(r["law"], r["start"]) for r in saved["rows"]] == [
        ("paper", "random-line"),
        ("ring-unrolled", "transitions"),
        ("ring-unrolled", "random-circle"),
    ]
    assert (
        saved["meta"]["stopped"]
        == "the Dask scheduler at tcp://127.0.0.1:8786 was lost: 2 of 4 cells completed"
    )
    assert not page.exists()


def test_a_scheduler_lost_before_any_cell_keeps_the_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from uavswarm.sim.cluster import SchedulerLostError

    def sweep(todo: Sequence[Cell], seeds: int, jobs: int, log: bool = True, client: object = None) -> list:
        raise SchedulerLostError("tcp://127.0.0.1:8786", {}, len(todo))

    monkeypatch.setattr(study, "sweep", sweep)
    results = tmp_path / "r.json"
    results.write_text(json.dumps(GOOD))
    assert main([*STUDY, "--results", str(results), "--out", str(tmp_path / "p.md")]) == 1
    assert capsys.readouterr().err.strip() == (
        "operator study: the Dask scheduler at tcp://127.0.0.1:8786 was lost: 0 of 4 cells completed; "
        f"{results} not written"
    )
    assert json.loads(results.read_text()) == GOOD
