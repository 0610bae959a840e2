"""Sending the simulator's work to a Dask distributed scheduler (``--scheduler``).

``operator study`` sends its cells and ``operator sim --runs K`` its chunks of runs to
the scheduler at ``--scheduler tcp://HOST:PORT``; without the flag both run on this
machine and nothing here imports Dask.  A unit of work is a picklable pure function of
its arguments (a cell, or a spec of some seeds), so the result does not depend on the
worker that ran it nor on the order; the answers are put back in the order of the
submitted items.  A worker lost mid-run costs nothing but time: the scheduler gives its
tasks to the workers left (up to ``distributed.scheduler.allowed-failures`` losses per
task), and every future is waited on, so no item is lost or counted twice.

The workers need this package importable (the same install as here): the functions
are sent by reference.  docs/cluster.md says how to start them.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import os
import re
import sys
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, TypeVar

from uavswarm.common.runtime import Interrupted

if TYPE_CHECKING:
    from distributed import Client

T = TypeVar("T")
R = TypeVar("R")

DEFAULT_TIMEOUT = 10.0
"""How long to wait, in all, for the scheduler to answer and for its first worker [s]."""

EXTRA = "pip install -e '.[cluster]' (or pip install distributed)"

TICK = 0.1
"""The longest the main thread waits on a thread of ``connect`` at a time [s].  Linux may
hand a stop signal sent to the process to any of its threads, and Python runs the
handler (``Interrupted``) only once the main thread runs Python again: a main thread in
one long join would not see the signal until the thread it waits for ended."""

CANCELLED_WITHIN = 5.0
"""How long the identity's thread, cancelled at the deadline, is waited for to end [s]."""

_ADDRESS = re.compile(
    r"^(?:tcp://)?(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9][A-Za-z0-9.\-_]*):(?P<port>\d{1,5})$"
)


class ClusterError(ValueError):
    """The scheduler cannot be used: a malformed address, none answering, no worker, no
    Dask installed.  The message names what to do; ``operator`` exits 2 with it."""


class ConnectInterrupted(Interrupted):
    """A stop signal while connecting to the Dask scheduler at ``address`` (``connect``):
    nothing had been sent to it.  ``during`` says when, for the command's one line."""

    def __init__(self, signum: int, address: str) -> None:
        super().__init__(signum)
        self.address = address
        self.during = f"while connecting to the Dask scheduler at {address}"


class SchedulerLostError(Exception):
    """The scheduler went away mid-run (killed, its machine gone): ``done`` holds the results
    that had come back, by the index of their items (``run_all``), of ``total`` (0: lost
    before the items were known, as the cluster's size was asked, ``size``).  Not a ClusterError:
    no usage error, ``operator`` says what was done and exits 1."""

    def __init__(self, address: str, done: dict[Any, Any], total: int) -> None:
        self.address, self.done, self.total = address, done, total
        super().__init__(f"the Dask scheduler at {address} was lost")


def check_address(address: str) -> str:
    """``tcp://HOST:PORT`` (or ``HOST:PORT``) as Dask takes it; ClusterError otherwise."""
    match = _ADDRESS.match(address.strip())
    if match is None or not 1 <= int(match["port"]) <= 65535:
        raise ClusterError(f"--scheduler must be tcp://HOST:PORT with a port in [1, 65535], got {address!r}")
    return f"tcp://{match['host']}:{int(match['port'])}"


def add_scheduler_flags(p: argparse.ArgumentParser, what: str) -> None:
    """``--scheduler`` and ``--scheduler-timeout``, the same on every command that takes them."""
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help=f"send {what} to the Dask distributed scheduler at this address (docs/cluster.md; "
        f"needs the cluster extra: {EXTRA}); default: this machine",
    )
    p.add_argument(
        "--scheduler-timeout",
        type=float,
        default=DEFAULT_TIMEOUT,
        metavar="SECONDS",
        help="how long to wait, in all, for the scheduler to answer and for its first worker "
        "(default: %(default)s)",
    )


def connect(address: str, timeout: float = DEFAULT_TIMEOUT) -> Client:
    """A client of the scheduler at ``address`` with at least one worker, or ClusterError,
    within ``timeout`` seconds in all: the connection, Dask's handshake and the wait for
    a worker.  ``Client(timeout=)`` bounds only the connection: a port that accepts it
    and never answers (another program, a stopped scheduler) would hold the handshake
    for ever.  So the scheduler is first asked who it is on an event loop in a thread of
    its own, given up at the deadline (``_ask_identity``), and the client is then made in
    a thread of its own, waited for until the deadline (``_open``).  A stop signal's
    ``Interrupted`` meanwhile is raised as ``ConnectInterrupted``: nothing had been sent."""
    address = check_address(address)
    if not (0.0 < timeout <= 600.0):
        raise ClusterError(f"--scheduler-timeout must be in (0, 600] s, got {timeout}")
    try:
        return _connect(address, timeout)
    except Interrupted as exc:
        raise ConnectInterrupted(exc.signum, address) from None


def _connect(address: str, timeout: float) -> Client:
    """``connect`` of a checked address and timeout."""
    try:
        import distributed  # noqa: F401
    except ImportError as exc:
        raise ClusterError(f"--scheduler needs Dask distributed: {EXTRA} ({exc})") from None
    deadline = time.monotonic() + timeout
    kind = _ask_identity(address, timeout, deadline)
    if kind != "Scheduler":
        what = f"a Dask {kind.lower()}" if isinstance(kind, str) else "a Dask server of no known type"
        raise ClusterError(
            f"{address} is {what}, not a scheduler: give --scheduler the address the scheduler"
            " listens on (`dask scheduler` prints it, docs/cluster.md)"
        )
    return _open(address, timeout, deadline)


def _join(thread: threading.Thread, deadline: float) -> bool:
    """Wait for ``thread`` to end until ``deadline`` (``time.monotonic``), in joins of at
    most ``TICK``; whether it ended."""
    while thread.is_alive():
        left = deadline - time.monotonic()
        if left <= 0.0:
            return False
        thread.join(min(TICK, left))
    return True


def _no_answer(address: str, timeout: float, why: object = "") -> ClusterError:
    reason = f": {why}" if str(why) else ""
    return ClusterError(
        f"no Dask scheduler answered at {address} within {timeout:g} s "
        f"(start one with `dask scheduler`, docs/cluster.md){reason}"
    )


async def _identity(address: str, timeout: float) -> object:
    """What the Dask server at ``address`` says it is (its ``identity``'s ``type``)."""
    from distributed.comm.core import connect as dial

    comm = await dial(address, timeout=timeout)  # the TCP connection and Dask's handshake
    try:
        await comm.write({"op": "identity", "reply": True})
        answer = await comm.read()
    finally:
        comm.abort()
    return answer.get("type") if isinstance(answer, dict) else answer


class _Asker(threading.Thread):
    """Asks the Dask server at ``address`` who it is (``_identity``) on an event loop of
    its own, given up at ``timeout``: ``kind`` the answer, else ``error`` why none.  A
    daemon: one still asking never holds up the process's exit, and it prints nothing."""

    def __init__(self, address: str, timeout: float) -> None:
        super().__init__(name="dask-identity", daemon=True)
        self.address, self.timeout = address, timeout
        self.kind: object = None
        self.error: BaseException | None = None
        self._lock = threading.Lock()
        self._cancelled = False
        self._task: tuple[asyncio.AbstractEventLoop, asyncio.Task[Any]] | None = None

    def run(self) -> None:
        try:
            self.kind = asyncio.run(self._ask())
        except BaseException as exc:  # said by the thread that waits for this one
            self.error = exc

    async def _ask(self) -> object:
        task = asyncio.current_task()
        assert task is not None
        with self._lock:
            if self._cancelled:
                raise asyncio.CancelledError
            self._task = (asyncio.get_running_loop(), task)
        return await asyncio.wait_for(_identity(self.address, self.timeout), self.timeout)

    def cancel(self) -> None:
        """End the ask now (from any thread): its connection and its loop are closed."""
        with self._lock:
            self._cancelled = True
            if self._task is not None:
                loop, task = self._task
                with contextlib.suppress(RuntimeError):  # the loop closed: the ask had ended
                    loop.call_soon_threadsafe(task.cancel)


def _ask_identity(address: str, timeout: float, deadline: float) -> object:
    """``_identity`` asked in a thread of its own (``_Asker``), waited for until ``deadline``
    in joins of ``TICK``, where a stop signal's ``Interrupted`` is raised within one tick
    (raised inside an event loop on this thread, it could be swallowed there).  Given up
    (the deadline, a signal), the ask is cancelled; at the deadline the thread is then
    waited for (cancelled, it ends at once), so that nothing of it is left."""
    asker = _Asker(address, timeout)
    asker.start()
    try:
        _join(asker, deadline)
    finally:
        asker.cancel()
    ended = _join(asker, time.monotonic() + CANCELLED_WITHIN)
    if not ended or isinstance(asker.error, (TimeoutError, asyncio.CancelledError)):
        raise _no_answer(address, timeout) from None  # nothing listening, or nothing answering
    if asker.error is not None:  # a refused connection, or a server that speaks something else
        raise _no_answer(address, timeout, asker.error) from None
    return asker.kind


def _open(address: str, timeout: float, deadline: float) -> Client:
    """The client, once the scheduler has at least one worker, made in a thread of its own
    and waited for until ``deadline`` (``time.monotonic``) in joins of ``TICK`` (a stop
    signal is raised within one): a scheduler that stops answering meanwhile is given up
    on then.  The client made by then is closed here unless it is returned; one made
    later, by that thread."""
    from distributed import Client

    lock = threading.Lock()
    box: dict[str, Any] = {}

    def run() -> None:
        try:
            client = Client(address, timeout=timeout, set_as_default=False)
        except Exception as exc:
            box["error"] = exc
            return
        with lock:
            late = "abandoned" in box
            box.setdefault("client", client)
        if late:
            with contextlib.suppress(Exception):
                client.close()
            return
        try:
            client.wait_for_workers(1, timeout=max(0.01, deadline - time.monotonic()))
            box["ready"] = True
        except Exception as exc:  # the deadline passed, or the client was closed at it
            with lock:
                box.setdefault("error", exc)

    opener = threading.Thread(target=run, name="dask-connect", daemon=True)
    opener.start()
    stopped = True  # by an exception here (a signal's): the client is not returned
    try:
        _join(opener, deadline)
        stopped = False
    finally:
        with lock:
            box["abandoned"] = True
            client: Client | None = box.get("client")
            ready = bool(box.get("ready")) and not stopped
            error = box.setdefault("error", None)
        if client is not None and not ready:
            with contextlib.suppress(Exception):
                client.close()
    if client is not None and ready:
        return client
    if client is not None and (error is None or isinstance(error, TimeoutError)):
        raise ClusterError(
            f"the Dask scheduler at {address} has no worker after {timeout:g} s "
            "(start some with `dask worker`, docs/cluster.md)"
        )
    raise _no_answer(address, timeout, error or "it stopped answering")


def size(client: Client, total: int = 0, timeout: float = DEFAULT_TIMEOUT) -> tuple[int, int]:
    """The workers and the worker threads (at least 1) the scheduler has now; the scheduler
    lost since the connection, or silent for ``timeout`` [s] (stopped, frozen: the call
    would wait for ever), SchedulerLostError with nothing done of ``total`` items."""
    try:
        counts: dict[str, int] = client.nthreads(callback_timeout=timeout)
    except OSError:  # distributed's CommClosedError, no new connection to it, or its TimeoutError
        raise SchedulerLostError(_where(client), {}, total) from None
    return len(counts), max(1, sum(counts.values()))


def _where(client: Client) -> str:
    return str(client.scheduler.address) if client.scheduler is not None else "?"


def traced(fn: Callable[..., R], label: str, *args: Any) -> R:
    """Run ``fn(*args)`` on a worker, saying on its stderr when it starts and ends (the
    worker's log shows what it flies; a test waits on the first line)."""
    pid = os.getpid()
    print(f"uavswarm: started {label} (pid {pid})", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    out = fn(*args)
    print(f"uavswarm: done {label} in {time.perf_counter() - t0:.2f} s", file=sys.stderr, flush=True)
    return out


def _lost(client: Client) -> bool:
    """Whether ``client`` has lost its scheduler: it reconnects, or gave up and closed."""
    return client.status != "running"


def run_all(
    client: Client,
    fn: Callable[..., R],
    items: Sequence[tuple[str, tuple[Any, ...]]],
    on_result: Callable[[int, R], None] | None = None,
) -> list[R]:
    """``fn(*args)`` for every ``(label, args)`` of ``items`` on the cluster; the results in
    the order of ``items``.  ``on_result(index, result)`` is called as each one arrives
    (in the order they finish).  A task whose workers died more often than the
    scheduler allows raises ClusterError; the scheduler lost, SchedulerLostError with the
    results that had come back (the client cancels every task it held then); any other
    exception of a task is raised here as it was raised there."""
    from distributed import CancelledError, KilledWorker, as_completed

    tag = uuid.uuid4().hex[:8]
    results: dict[int, R] = {}
    futures = []
    try:
        futures = [
            client.submit(traced, fn, label, *args, key=f"uavswarm-{tag}-{k}", pure=False)
            for k, (label, args) in enumerate(items)
        ]
        index = {f.key: k for k, f in enumerate(futures)}
        for future in as_completed(futures, loop=client.loop):
            k = index[future.key]
            try:
                out: R = future.result()
            except KilledWorker as exc:
                raise ClusterError(
                    f"{items[k][0]}: the workers running it died too often ({exc}); see the workers' logs"
                ) from None
            results[k] = out
            if on_result is not None:
                on_result(k, out)
    except (CancelledError, OSError) as exc:  # OSError: distributed's CommClosedError among them
        # The reason: the client may have reconnected already, to a scheduler started again.
        if not (_lost(client) or getattr(exc, "reason", None) == "scheduler-connection-lost"):
            raise
        raise SchedulerLostError(_where(client), dict(results), len(items)) from None
    finally:
        if not _lost(client):
            client.cancel([f for f in futures if not f.done()])
    missing = [items[k][0] for k in range(len(items)) if k not in results]
    assert not missing, f"no result for {missing}"
    return [results[k] for k in range(len(items))]


def disconnect(client: Client) -> None:
    """Close ``client``.  After its scheduler was lost, with distributed's logging off: it
    logs the reconnection that the close cuts short as an error, with a traceback, of a
    loss the caller reports in one line."""
    lost = _lost(client)
    if lost:
        logging.disable(logging.ERROR)
    try:
        client.close()
    finally:
        if lost:
            logging.disable(logging.NOTSET)
