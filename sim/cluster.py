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
import os
import re
import sys
import time
import uuid
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:
    from distributed import Client

T = TypeVar("T")
R = TypeVar("R")

DEFAULT_TIMEOUT = 10.0
"""How long to wait for the scheduler to answer, and for its first worker [s]."""

EXTRA = "pip install -e '.[cluster]' (or pip install distributed)"

_ADDRESS = re.compile(
    r"^(?:tcp://)?(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9][A-Za-z0-9.\-_]*):(?P<port>\d{1,5})$"
)


class ClusterError(ValueError):
    """The scheduler cannot be used: a malformed address, none answering, no worker, no
    Dask installed.  The message names what to do; ``operator`` exits 2 with it."""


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
        help="how long to wait for the scheduler and its first worker (default: %(default)s)",
    )


def connect(address: str, timeout: float = DEFAULT_TIMEOUT) -> Client:
    """A client of the scheduler at ``address`` with at least one worker, or ClusterError."""
    address = check_address(address)
    if not (0.0 < timeout <= 600.0):
        raise ClusterError(f"--scheduler-timeout must be in (0, 600] s, got {timeout}")
    try:
        from distributed import Client
    except ImportError as exc:
        raise ClusterError(f"--scheduler needs Dask distributed: {EXTRA} ({exc})") from None
    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ClusterError(
            f"no Dask scheduler answered at {address} within {timeout:g} s "
            f"(start one with `dask scheduler`, docs/cluster.md): {exc}"
        ) from None
    try:
        client.wait_for_workers(1, timeout=timeout)
    except (OSError, TimeoutError):
        client.close()
        raise ClusterError(
            f"the Dask scheduler at {address} has no worker after {timeout:g} s "
            "(start some with `dask worker`, docs/cluster.md)"
        ) from None
    return client


def threads(client: Client) -> int:
    """The worker threads the scheduler has now (at least 1)."""
    counts: dict[str, int] = client.nthreads()
    return max(1, sum(counts.values()))


def traced(fn: Callable[..., R], label: str, *args: Any) -> R:
    """Run ``fn(*args)`` on a worker, saying on its stderr when it starts and ends (the
    worker's log shows what it flies; a test waits on the first line)."""
    pid = os.getpid()
    print(f"uavswarm: started {label} (pid {pid})", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    out = fn(*args)
    print(f"uavswarm: done {label} in {time.perf_counter() - t0:.2f} s", file=sys.stderr, flush=True)
    return out


def run_all(
    client: Client,
    fn: Callable[..., R],
    items: Sequence[tuple[str, tuple[Any, ...]]],
    on_result: Callable[[int, R], None] | None = None,
) -> list[R]:
    """``fn(*args)`` for every ``(label, args)`` of ``items`` on the cluster; the results in
    the order of ``items``.  ``on_result(index, result)`` is called as each one arrives
    (in the order they finish).  A task whose workers died more often than the
    scheduler allows raises ClusterError; any other exception of a task is raised here
    as it was raised there."""
    from distributed import KilledWorker, as_completed

    tag = uuid.uuid4().hex[:8]
    futures = [
        client.submit(traced, fn, label, *args, key=f"uavswarm-{tag}-{k}", pure=False)
        for k, (label, args) in enumerate(items)
    ]
    index = {f.key: k for k, f in enumerate(futures)}
    results: dict[int, R] = {}
    try:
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
    finally:
        client.cancel([f for f in futures if not f.done()])
    missing = [items[k][0] for k in range(len(items)) if k not in results]
    assert not missing, f"no result for {missing}"
    return [results[k] for k in range(len(items))]
