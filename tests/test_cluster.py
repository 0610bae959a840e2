"""``--scheduler`` without a cluster: the address checked, a scheduler that does not answer
refused with exit status 2, Dask imported only with the flag; and the split of a batch
into chunks of seeds that the cluster flies (sim/batchsim.py), the same numbers as the
batch flown whole.  The cluster itself: tests/system/test_cluster.py."""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from uavswarm.core.formation import Formation, Shape
from uavswarm.sim.batchsim import DISTURBED, BatchSpec, Disturbance, join_runs, simulate_batch, split_runs
from uavswarm.sim.cluster import ClusterError, check_address

from .terminal import operator_cli

OPERATOR = str(Path(sys.executable).parent / "operator")
SIM = ["sim", "--agents", "3", "--runs", "2", "--duration", "2"]


@pytest.mark.parametrize(
    ("address", "expected"),
    [
        ("tcp://127.0.0.1:8786", "tcp://127.0.0.1:8786"),
        ("127.0.0.1:8786", "tcp://127.0.0.1:8786"),
        ("tcp://sched-1.lab.example:0900", "tcp://sched-1.lab.example:900"),
        ("tcp://[::1]:8786", "tcp://[::1]:8786"),
    ],
)
def test_scheduler_address_accepted(address: str, expected: str) -> None:
    assert check_address(address) == expected


@pytest.mark.parametrize(
    "address",
    ["", "tcp://", "tcp://host", "tcp://host:", "tcp://host:0", "tcp://host:65536", "http://host:8786",
     "tcp://host:8786/path", "tcp://ho st:8786", "ucx://host:8786"],
)  # fmt: skip
def test_scheduler_address_refused(address: str) -> None:
    with pytest.raises(ClusterError, match="--scheduler must be tcp://HOST:PORT"):
        check_address(address)


def _run(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [OPERATOR, *args], capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL
    )


@pytest.mark.parametrize("command", [SIM, ["study", "--laws", "ring-unrolled", "--n", "2", "--seeds", "1"]])
def test_malformed_scheduler_is_a_usage_error(command: list[str], tmp_path: Path) -> None:
    files = ["--results", str(tmp_path / "r.json"), "--out", str(tmp_path / "d.md")]
    out = _run(*command, *(files if command[0] == "study" else []), "--scheduler", "tcp://nowhere")
    assert out.returncode == 2
    assert "--scheduler must be tcp://HOST:PORT" in out.stderr
    assert "Traceback" not in out.stderr


def _closed_port() -> int:
    """A loopback port nothing listens on (bound, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _refused_within_timeout(address: str, tmp_path: Path) -> None:
    """`operator sim` and `operator study` at ``address`` with a 1.5 s timeout: each exits 2
    with the one line, no traceback and no results file, well within a minute."""
    for command in (SIM, ["study", "--laws", "ring-unrolled", "--n", "2", "--seeds", "1"]):
        files = ["--results", str(tmp_path / "r.json"), "--out", str(tmp_path / "d.md")]
        t0 = time.monotonic()
        out = _run(*command, *(files if command[0] == "study" else []), "--scheduler", address,
                   "--scheduler-timeout", "1.5")  # fmt: skip
        assert out.returncode == 2, out.stderr
        assert f"no Dask scheduler answered at {address} within 1.5 s" in out.stderr
        assert "Traceback" not in out.stderr
        assert time.monotonic() - t0 < 60
        assert not (tmp_path / "r.json").exists()


def test_unreachable_scheduler_exits_2_within_its_timeout(tmp_path: Path) -> None:
    _refused_within_timeout(f"tcp://127.0.0.1:{_closed_port()}", tmp_path)


@contextlib.contextmanager
def _silent_server(accepted_one: threading.Event | None = None) -> Iterator[str]:
    """A TCP server on loopback that accepts every connection and never says a word: a
    port of another program, or a scheduler stopped (SIGSTOP), as a client sees it.
    ``accepted_one`` is set once it has accepted a connection."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(16)
    accepted: list[socket.socket] = []

    def accept() -> None:
        with contextlib.suppress(OSError):  # the socket closed at the end
            while True:
                accepted.append(server.accept()[0])
                if accepted_one is not None:
                    accepted_one.set()

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    try:
        yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    finally:
        with contextlib.suppress(OSError):
            server.shutdown(socket.SHUT_RDWR)  # wakes the accept
        server.close()
        thread.join(10)
        for conn in accepted:
            conn.close()


def test_a_port_that_never_answers_exits_2_within_the_timeout(tmp_path: Path) -> None:
    """Dask's Client(timeout=) bounds the connection, not the handshake: a silent server
    held both commands for ever. A hang fails the test at the subprocess's timeout."""
    with _silent_server() as address:
        _refused_within_timeout(address, tmp_path)


def _signal_a_thread_other_than_main(pid: int, signum: signal.Signals) -> None:
    """``signum`` to one thread of process ``pid`` that is not its main thread (tgkill):
    as the kernel may hand a signal sent to the process, whose Python handler runs only
    once the main thread runs Python again."""
    tgkill = getattr(ctypes.CDLL(None, use_errno=True), "tgkill", None)
    if tgkill is None:
        pytest.skip("no tgkill in this C library")
    others = [int(tid) for tid in os.listdir(f"/proc/{pid}/task") if int(tid) != pid]
    assert others, "the process has no thread besides its main one"
    assert tgkill(pid, others[0], signum) == 0, os.strerror(ctypes.get_errno())


@pytest.mark.timeout(120)
@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="reads /proc")
@pytest.mark.parametrize(
    ("command", "signum", "to"),
    [
        pytest.param(command, signum, to, id=f"{command}-{signum.name}-{to}")
        for command, signum, to in [
            ("sim", signal.SIGINT, "process"),
            ("sim", signal.SIGTERM, "process"),
            ("sim", signal.SIGINT, "thread"),
            ("sim", signal.SIGTERM, "thread"),
            ("study", signal.SIGINT, "process"),
            ("study", signal.SIGTERM, "thread"),
        ]
    ],
)
def test_a_signal_while_connecting_stops_at_once_and_says_so(
    command: str, signum: signal.Signals, to: str, tmp_path: Path
) -> None:
    """A stop signal while the command waits for a scheduler's handshake (a port that
    accepts and never answers) stops it at once, not at its 60 s timeout, saying that
    it came while connecting, when nothing had started; exit 128 + the signal.  Sent to
    a thread other than the main one too, as the kernel may deliver it."""
    pytest.importorskip("distributed")
    results = tmp_path / "r.json"
    study = ["study", "--laws", "ring-unrolled", "--n", "2", "--seeds", "1"]
    args = SIM if command == "sim" else [*study, "--results", str(results), "--out", str(tmp_path / "d.md")]
    accepted = threading.Event()
    with _silent_server(accepted) as address:
        proc = subprocess.Popen(
            operator_cli(*args, "--scheduler", address, "--scheduler-timeout", "60"),
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        try:
            deadline = time.monotonic() + 60
            while not accepted.wait(0.05):
                assert proc.poll() is None and time.monotonic() < deadline, "it never connected"
            if to == "thread":
                _signal_a_thread_other_than_main(proc.pid, signum)
            else:
                os.kill(proc.pid, signum)
            t0 = time.monotonic()
            out, err = proc.communicate(timeout=15)
            took = time.monotonic() - t0
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    name = signum.name
    said = {
        "sim": f"operator sim: interrupted by {name} while connecting to the Dask scheduler at {address}:"
        " no flight had started, nothing is printed",
        "study": f"operator study: stopped by {name} while connecting to the Dask scheduler at {address}:"
        f" no cell had started, {results} not written",
    }[command]
    assert proc.returncode == 128 + signum, err
    assert err.splitlines() == [said]  # one line: no traceback, nothing from a thread left behind
    assert out == ""
    assert took < 15
    assert not results.exists()


@pytest.mark.timeout(120)
def test_connect_to_a_silent_port_leaves_no_thread_behind() -> None:
    """The handshake is given up at the deadline: its thread, its event loop and its
    connection are ended before connect raises."""
    pytest.importorskip("distributed")
    from uavswarm.sim.cluster import connect

    with _silent_server() as address:
        before = set(threading.enumerate())
        t0 = time.monotonic()
        with pytest.raises(ClusterError, match="no Dask scheduler answered"):
            connect(address, timeout=0.5)
        assert time.monotonic() - t0 < 30
        assert set(threading.enumerate()) - before == set()


def test_a_scheduler_that_stops_answering_is_given_up_at_the_deadline(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A scheduler that answered who it is and then stopped (the client's handshake never
    ends) is given up on at the deadline, and the client made after it is closed."""
    distributed = pytest.importorskip("distributed")
    from uavswarm.sim import cluster

    release, closed = threading.Event(), threading.Event()

    class StuckClient:
        def __init__(self, *_args: object, **_kwargs: object) -> None:
            assert release.wait(60)

        def close(self) -> None:
            closed.set()

    monkeypatch.setattr(cluster, "_ask_identity", lambda _address, _timeout, _deadline: "Scheduler")
    monkeypatch.setattr(distributed, "Client", StuckClient)
    t0 = time.monotonic()
    with pytest.raises(ClusterError, match=r"no Dask scheduler answered .* within 0.5 s .*stopped answering"):
        cluster.connect("tcp://127.0.0.1:8786", timeout=0.5)
    assert time.monotonic() - t0 < 30
    assert not closed.is_set()
    release.set()
    assert closed.wait(30), "the client made after the deadline was not closed"


_NO_DASK = """
import sys
sys.modules["distributed"] = None  # as if the cluster extra were not installed
from uavswarm.operator.cli import main
sys.exit(main(sys.argv[1:]))
"""

_IMPORTS = """
import sys
from uavswarm.operator.cli import main
main(sys.argv[1:])
print(sorted(m for m in sys.modules if m.split(".")[0] in ("dask", "distributed")))
"""


def test_scheduler_without_dask_names_the_extra() -> None:
    out = subprocess.run(
        [sys.executable, "-c", _NO_DASK, *SIM, "--scheduler", "tcp://127.0.0.1:8786"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2
    assert "--scheduler needs Dask distributed: pip install -e '.[cluster]'" in out.stderr


def test_without_the_flag_nothing_imports_dask() -> None:
    out = subprocess.run(
        [sys.executable, "-c", _IMPORTS, *SIM, "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines()[-1] == "[]"


def _spec(runs: int, disturbance: Disturbance) -> BatchSpec:
    f = Formation(Shape.LINE, 0.8, 0.5, altitude=0.8)
    return BatchSpec(
        agents=3, timeline=((0.0, f),), duration=4.0, runs=runs, seed=11, disturbance=disturbance
    )


def test_split_runs_are_consecutive_seeds_of_even_sizes() -> None:
    chunks = split_runs(_spec(7, Disturbance(latency=0.05)), 3)
    assert [(c.seed, c.runs) for c in chunks] == [(11, 3), (14, 2), (16, 2)]
    assert len(split_runs(_spec(2, Disturbance()), 5)) == 2
    # Losses and gusts are drawn from one stream for all the runs: not split.
    assert len(split_runs(_spec(7, DISTURBED), 3)) == 1
    assert len(split_runs(_spec(7, Disturbance(loss=0.1)), 3)) == 1


@pytest.mark.parametrize("engine", ["compiled", "interpreted"])
def test_chunks_joined_are_the_batch_flown_whole(engine: str) -> None:
    """The runs are independent unless they share the random stream: flown in chunks
    (one core each, as on a worker) and joined, the per-run JSON is the one call's."""
    from uavswarm.sim.batchsim import Engine

    spec = _spec(5, Disturbance(latency=0.05))
    whole = simulate_batch(spec, engine=Engine(engine))
    parts = [simulate_batch(c, engine=Engine(engine), parallel=False) for c in split_runs(spec, 3)]
    joined = join_runs(spec, parts)
    runs = [json.dumps(joined.to_json(r)) for r in range(5)]
    assert runs == [json.dumps(whole.to_json(r)) for r in range(5)]
    assert joined.final_positions.tobytes() == whole.final_positions.tobytes()


def test_chunks_change_the_numbers_of_runs_sharing_the_stream() -> None:
    """Why a lossy batch is not split: its runs' draws depend on the runs beside them."""
    spec = _spec(4, Disturbance(loss=0.3))
    whole = simulate_batch(spec)
    halves = [simulate_batch(dataclasses.replace(spec, seed=s, runs=2)) for s in (11, 13)]
    joined = join_runs(spec, halves)
    assert json.dumps(joined.to_json(3)) != json.dumps(whole.to_json(3))


@pytest.mark.parametrize("frozen", [False, True])
@pytest.mark.parametrize("command", [SIM, ["study", "--laws", "ring-unrolled", "--n", "2", "--seeds", "1"]])
def test_a_scheduler_lost_before_anything_is_sent_is_one_line(
    command: list[str],
    frozen: bool,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """The scheduler lost between the connection and the first task, as the cluster's size
    is asked: the error distributed raises then (CommClosedError) is said in one line, exit 1.
    So is one that stops answering then (SIGSTOPped): asked with --scheduler-timeout as the
    call's bound, distributed raises TimeoutError at it (measured against a real one)."""
    pytest.importorskip("distributed")
    from distributed.comm.core import CommClosedError

    from uavswarm.lab import studycli
    from uavswarm.operator.cli import main
    from uavswarm.sim import cli as sim_cli

    class LostClient:
        status = "connecting"  # what a client whose scheduler went away says
        scheduler = type("Rpc", (), {"address": "tcp://127.0.0.1:8786"})()
        closed = False

        bound: object = None

        def nthreads(self, callback_timeout: float | None = None) -> dict[str, int]:
            LostClient.bound = callback_timeout
            if frozen:
                raise TimeoutError(f"timed out after {callback_timeout} s.")
            raise CommClosedError("in <TCP (closed) ConnectionPool.ncores>: Stream is closed")

        def close(self) -> None:
            LostClient.closed = True

    for module in (sim_cli, studycli):
        monkeypatch.setattr(module, "connect", lambda _address, _timeout: LostClient())
    files = ["--results", str(tmp_path / "r.json"), "--out", str(tmp_path / "d.md")]
    scheduler = ["--scheduler", "tcp://127.0.0.1:8786", "--scheduler-timeout", "3"]
    code = main([*command, *(files if command[0] == "study" else []), *scheduler])
    assert code == 1
    assert LostClient.bound == 3.0
    said = {
        "sim": "operator sim: the Dask scheduler at tcp://127.0.0.1:8786 was lost before the runs were"
        " sent; nothing is printed",
        "study": "operator study: the Dask scheduler at tcp://127.0.0.1:8786 was lost: 0 of 16 cells"
        f" completed; {tmp_path / 'r.json'} not written",
    }[command[0]]
    assert capsys.readouterr().err.strip().splitlines()[-1] == said
    assert LostClient.closed
    assert not (tmp_path / "r.json").exists()
