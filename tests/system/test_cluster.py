"""``operator study`` and ``operator sim --runs K`` on a real Dask cluster on loopback: a
``dask scheduler`` and two ``dask worker`` processes started here, the sweep sent to
them with ``--scheduler``, its rows compared with the same sweep run on this machine;
and a worker killed (SIGKILL) while it flies a cell, whose cells the other worker flies
again.  docs/cluster.md."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from .conftest import BIN, failed, operator_cli, wait_for

pytestmark = pytest.mark.system

STUDY = ["--laws", "ring-unrolled", "--n", "2", "3", "--sizings", "R=0.8", "--seeds", "2"]
"""16 cells (2 N x 4 starts x with and without disturbance) of 2 flights each."""
LONG = ["--laws", "ring-unrolled", "--n", "3", "16", "--sizings", "R=0.8", "--disturbance", "none"]
LONG_SEEDS = ["--seeds", "16"]
"""8 cells, the first (the largest) N = 16 through three formations, 16 flights: about 2.5 s
of one core, long enough to be killed in (the others take 0.1-0.8 s)."""
BIG = "cell ring-unrolled N=16 R=0.8 transitions"
KEY = ("law", "n", "sizing", "start", "disturbed", "shape")
TIMING = {"wall_s"}
"""The only fields of a row that are not the flights' numbers: how long the cell took."""


@dataclass
class Proc:
    name: str
    process: subprocess.Popen[bytes]
    log: Path

    @property
    def pid(self) -> int:
        return self.process.pid

    def text(self) -> str:
        return self.log.read_text(errors="replace") if self.log.exists() else ""


@dataclass
class Cluster:
    address: str
    scheduler: Proc
    workers: list[Proc]
    worker_addresses: dict[str, str] = field(default_factory=dict)
    """Worker name -> its address, as the scheduler knows it."""


def _start(name: str, args: list[str], logs: Path) -> Proc:
    log = logs / f"{name}.log"
    with log.open("wb") as out:
        process = subprocess.Popen(
            args, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True
        )
    return Proc(name, process, log)


def _stop(p: Proc) -> None:
    if p.process.poll() is None:
        p.process.send_signal(signal.SIGTERM)
        try:
            p.process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            p.process.kill()
            p.process.wait(timeout=15)


@contextlib.contextmanager
def client_of(address: str) -> Iterator[Any]:
    from distributed import Client

    client = Client(address, timeout=30, set_as_default=False)
    try:
        yield client
    finally:
        client.close()


@pytest.fixture
def cluster(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Cluster]:
    """A scheduler on 127.0.0.1 (a port the system picks, read from its scheduler file)
    and two single-thread workers without a nanny (the worker is the process: killing
    its PID kills the worker).  Stopped at the end, workers first, by PID."""
    logs = tmp_path / "cluster"
    logs.mkdir()
    file = logs / "scheduler.json"
    procs: list[Proc] = []
    try:
        sched = _start(
            "scheduler",
            [
                str(BIN / "dask"),
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(file),
            ],
            logs,
        )
        procs.append(sched)

        def address_written() -> bool:
            assert sched.process.poll() is None, "the scheduler exited"
            with contextlib.suppress(ValueError, OSError):
                return str(json.loads(file.read_text())["address"]).startswith("tcp://127.0.0.1:")
            return False

        wait_for(address_written, 60, "the scheduler's address in its scheduler file")
        address = str(json.loads(file.read_text())["address"])
        workers = []
        for k in range(2):
            w = _start(
                f"worker{k}",
                [
                    str(BIN / "dask"),
                    "worker",
                    address,
                    "--name",
                    f"worker{k}",
                    "--nthreads",
                    "1",
                    "--no-nanny",
                    "--no-dashboard",
                    "--host",
                    "127.0.0.1",
                    # A worker whose scheduler is gone stops by itself.
                    "--death-timeout",
                    "60",
                ],
                logs,
            )
            procs.append(w)
            workers.append(w)
        c = Cluster(address, sched, workers)
        with client_of(address) as client:
            client.wait_for_workers(2, timeout=90)
            info = client.scheduler_info()["workers"]
            c.worker_addresses = {str(v["name"]): str(a) for a, v in info.items()}
        yield c
    finally:
        for p in reversed(procs):
            _stop(p)
        if failed(request):
            for p in procs:
                print(f"--- {p.name} (pid {p.pid})\n" + "\n".join(p.text().splitlines()[-40:]))
        for p in procs:
            assert p.process.poll() is not None, f"{p.name} (pid {p.pid}) still running"


def rows_of(path: Path) -> list[dict[str, object]]:
    return [{k: v for k, v in r.items() if k not in TIMING} for r in json.loads(path.read_text())["rows"]]


def study_args(out: Path, *flags: str, cells: list[str] = STUDY) -> list[str]:
    return ["study", *cells, "--results", str(out / "rows.json"), "--out", str(out / "doc.md"), *flags]


def study(out: Path, *flags: str, cells: list[str] = STUDY) -> subprocess.CompletedProcess[str]:
    return operator_cli(*study_args(out, *flags, cells=cells), timeout=240)


def _local(out: Path, cells: list[str]) -> list[dict[str, object]]:
    """The sweep on this machine, over two processes, as ``operator study`` runs it."""
    proc = study(out, "--jobs", "2", cells=cells)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return rows_of(out / "rows.json")


@pytest.fixture(scope="module")
def local_rows(tmp_path_factory: pytest.TempPathFactory) -> list[dict[str, object]]:
    return _local(tmp_path_factory.mktemp("local"), STUDY)


@pytest.fixture(scope="module")
def long_local_rows(tmp_path_factory: pytest.TempPathFactory) -> list[dict[str, object]]:
    return _local(tmp_path_factory.mktemp("long"), [*LONG, *LONG_SEEDS])


def test_study_on_the_cluster_gives_the_local_rows(
    cluster: Cluster, local_rows: list[dict[str, object]], tmp_path: Path
) -> None:
    t0 = time.monotonic()
    proc = study(tmp_path, "--scheduler", cluster.address)
    assert proc.returncode == 0, proc.stderr[-4000:]
    rows = rows_of(tmp_path / "rows.json")
    # Bit for bit: the JSON text of every row but its wall time.
    assert json.dumps(rows) == json.dumps(local_rows)
    assert len(rows) == 24  # 8 transitions cells of 3 formations, 8 random starts of 1
    meta = json.loads((tmp_path / "rows.json").read_text())["meta"]
    assert meta["cluster"] == {"workers": 2, "threads": 2}
    progress = [line for line in proc.stdout.splitlines() if line.startswith("[")]
    assert [line.split("]")[0] for line in progress] == [f"[{k}/16" for k in range(1, 17)]
    # Both workers flew cells.
    for w in cluster.workers:
        assert "uavswarm: done cell" in w.text(), w.name
    print(f"cluster sweep {time.monotonic() - t0:.1f} s")


def _started(text: str) -> list[str]:
    return re.findall(r"uavswarm: started (cell .*) \(pid", text)


def _done(text: str) -> list[str]:
    return re.findall(r"uavswarm: done (cell .*) in ", text)


def test_a_worker_killed_mid_sweep_loses_no_cell(
    cluster: Cluster, long_local_rows: list[dict[str, object]], tmp_path: Path
) -> None:
    cells = [*LONG, *LONG_SEEDS]
    args = [str(BIN / "operator"), *study_args(tmp_path, "--scheduler", cluster.address, cells=cells)]
    with client_of(cluster.address) as client, (tmp_path / "study.out").open("w") as out:
        sweep = subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        try:
            # The worker that has begun the long cell is the one killed, in the middle of it.
            wait_for(
                lambda: any(BIG in _started(w.text()) for w in cluster.workers), 120, "a worker starting it"
            )
            victim, other = sorted(cluster.workers, key=lambda w: BIG not in _started(w.text()))
            held = client.processing(workers=[cluster.worker_addresses[victim.name]])
            os.kill(victim.pid, signal.SIGKILL)
            victim.process.wait(timeout=10)
            lost = sorted(set(_started(victim.text())) - set(_done(victim.text())))
            rc = sweep.wait(timeout=240)
        finally:
            if sweep.poll() is None:
                sweep.kill()
                sweep.wait()
    output = (tmp_path / "study.out").read_text()
    assert rc == 0, output[-4000:]
    print(
        f"killed {victim.name} (pid {victim.pid}) holding {sum(len(v) for v in held.values())} task(s) "
        f"on the scheduler, in the middle of {len(lost)} cell(s): {lost}"
    )
    assert BIG in lost, "the long cell ended before the kill"
    # The cells it was flying were flown again, by the other worker.
    again = _started(other.text())
    assert all(cell in again for cell in lost), (lost, again)
    rows = rows_of(tmp_path / "rows.json")
    counts = Counter(tuple(r[k] for k in KEY) for r in rows)
    assert all(v == 1 for v in counts.values()), [k for k, v in counts.items() if v > 1]
    assert json.dumps(rows) == json.dumps(long_local_rows)
    assert output.count("] ring-unrolled") == 8


def test_sim_runs_on_the_cluster_give_the_local_runs(cluster: Cluster) -> None:
    flags = ["--agents", "4", "--runs", "6", "--duration", "10", "--seed", "5", "--latency", "0.05", "--json"]
    local = operator_cli("sim", *flags, timeout=240)
    assert local.returncode == 0, local.stderr[-4000:]
    remote = operator_cli("sim", *flags, "--scheduler", cluster.address, timeout=240)
    assert remote.returncode == 0, remote.stderr[-4000:]
    mine, theirs = json.loads(local.stdout), json.loads(remote.stdout)
    # Four chunks of seeds (two per worker thread) joined in seed order: the one call's runs.
    assert theirs["cluster"] == {"workers": 2, "chunks": 4}
    assert [r["seed"] for r in theirs["runs"]] == list(range(5, 11))
    assert json.dumps(theirs["runs"]) == json.dumps(mine["runs"])
    flown = [_done_runs(w.text()) for w in cluster.workers]
    assert sorted(r for w in flown for r in w) == sorted(
        ["runs 5..6", "runs 7..8", "runs 9..9", "runs 10..10"]
    )


def _done_runs(text: str) -> list[str]:
    return re.findall(r"uavswarm: done (runs \d+\.\.\d+) of", text)


def test_a_workers_address_is_refused_naming_it(cluster: Cluster) -> None:
    """A worker speaks Dask but is no scheduler: the client's handshake with it ended in a
    traceback (TypeError of the worker's identity), now in one line."""
    worker = cluster.worker_addresses["worker0"]
    out = operator_cli("sim", "--agents", "3", "--runs", "2", "--duration", "2", "--scheduler", worker,
                       "--scheduler-timeout", "5", timeout=120)  # fmt: skip
    assert out.returncode == 2, out.stderr
    assert f"{worker} is a Dask worker, not a scheduler" in out.stderr
    assert "Traceback" not in out.stderr


def _kill_scheduler_when(
    cluster: Cluster, args: list[str], out: Path, ready: Callable[[], bool], what: str
) -> tuple[int, str, str]:
    """Run ``operator args``, kill the scheduler (SIGKILL, by PID) once ``ready()`` holds
    while it runs, and wait for it to end: its exit status, stdout and stderr."""
    with (out / "cmd.out").open("w") as stdout, (out / "cmd.err").open("w") as stderr:
        proc = subprocess.Popen(
            [str(BIN / "operator"), *args], stdout=stdout, stderr=stderr, stdin=subprocess.DEVNULL
        )
        try:
            wait_for(ready, 120, what)
            assert proc.poll() is None, "it ended before the scheduler was killed"
            os.kill(cluster.scheduler.pid, signal.SIGKILL)
            cluster.scheduler.process.wait(timeout=10)
            rc = proc.wait(timeout=120)  # a hang fails here
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    return rc, (out / "cmd.out").read_text(), (out / "cmd.err").read_text()


def test_the_scheduler_killed_mid_study_saves_the_cells_done(
    cluster: Cluster, long_local_rows: list[dict[str, object]], tmp_path: Path
) -> None:
    """A traceback before; now one line naming the cells completed, their rows saved in
    --results (the same numbers as flown here), the page not written, exit 1."""
    args = study_args(tmp_path, "--scheduler", cluster.address, cells=[*LONG, *LONG_SEEDS])
    rc, stdout, stderr = _kill_scheduler_when(
        cluster, args, tmp_path, lambda: "[1/8]" in (tmp_path / "cmd.out").read_text(), "a cell done"
    )
    assert rc == 1, stderr[-4000:]
    assert "Traceback" not in stderr and len(stderr.splitlines()) == 1, stderr[-4000:]
    said = re.fullmatch(
        rf"operator study: the Dask scheduler at {re.escape(cluster.address)} was lost: (\d+) of 8 cells "
        rf"completed; their rows are saved in {re.escape(str(tmp_path / 'rows.json'))}; the page is not "
        r"written \(rerun with --missing to complete it\)",
        stderr.strip(),
    )
    assert said is not None, stderr
    done = int(said[1])
    assert 1 <= done < 8
    assert stdout.count("] ring-unrolled") == done
    rows = rows_of(tmp_path / "rows.json")
    cells = {tuple(r[k] for k in KEY[:5]) for r in rows}
    assert len(cells) == done
    local = {tuple(r[k] for k in KEY): r for r in long_local_rows}
    assert all(json.dumps(r) == json.dumps(local[tuple(r[k] for k in KEY)]) for r in rows)
    meta = json.loads((tmp_path / "rows.json").read_text())["meta"]
    assert meta["stopped"] == f"the Dask scheduler at {cluster.address} was lost: {done} of 8 cells completed"
    assert not (tmp_path / "doc.md").exists()
    # The same command with --missing, here: only the cells not saved are flown, and the
    # file then holds the whole sweep, the numbers of the sweep flown at once.
    proc = operator_cli(
        *study_args(tmp_path, "--missing", "--jobs", "2", cells=[*LONG, *LONG_SEEDS]), timeout=240
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert (
        f"{done} of 8 cells are in {tmp_path / 'rows.json'} with --seeds 16; flying the other {8 - done}"
        in (proc.stderr)
    ), proc.stderr[-4000:]
    assert proc.stdout.count("] ring-unrolled") == 8 - done, proc.stdout
    assert sorted(map(json.dumps, rows_of(tmp_path / "rows.json"))) == sorted(
        map(json.dumps, long_local_rows)
    )
    assert (tmp_path / "doc.md").exists()


def test_the_scheduler_killed_mid_sim_says_so_in_a_line(cluster: Cluster, tmp_path: Path) -> None:
    """A traceback before; now one line, nothing on stdout, exit 1."""
    args = ["sim", "--agents", "16", "--runs", "4", "--duration", "120", "--scheduler", cluster.address]
    rc, stdout, stderr = _kill_scheduler_when(
        cluster,
        args,
        tmp_path,
        lambda: any("uavswarm: started runs" in w.text() for w in cluster.workers),
        "a worker flying a chunk",
    )
    assert rc == 1, stderr[-4000:]
    assert stdout == ""
    assert re.fullmatch(
        rf"operator sim: the Dask scheduler at {re.escape(cluster.address)} was lost: [0-3] of 4 chunks of "
        r"runs had come back \([0-3] of 4 runs\); nothing is printed",
        stderr.strip(),
    ), stderr[-4000:]
