"""A run's directory (``operator up --out``, ``operator scenario --out``): made and checked
before anything starts, so that a flown run is never lost to a path it cannot be written
to, and cleared of an earlier run's files, so that a run never reads as another's."""

from __future__ import annotations

import os
import time
from pathlib import Path

from uavswarm.operator.args import ArgumentError
from uavswarm.record import flightlog

REPORT_JSON = "report.json"
REPORT_TXT = "report.txt"
FLIGHT_LOG = flightlog.FILENAME
"""The flight log, named where it is read and written (record/flightlog.py)."""
FLIGHT_MCAP = "flight.mcap"
RERUN = "run.rrd"
PROCESSES = "processes.json"
"""Each process ``operator up`` started, by name, with its pid."""
ROUTER_CONFIG = "router.json5"


def log_name(process: str, generation: int | str = 0) -> str:
    """The log of ``process`` (world, agent-<id>, router), or of its restart ``generation``
    (1, 2, ...; a glob, ``*``, for any)."""
    return f"{process}.log" if generation == 0 else f"{process}.{generation}.log"


RUN_FILES = (
    REPORT_JSON,
    REPORT_TXT,
    FLIGHT_LOG,
    FLIGHT_MCAP,
    RERUN,
    PROCESSES,
    ROUTER_CONFIG,
    log_name("router"),
    log_name("world"),
    log_name("world", "*"),
    log_name("agent-*"),  # and their restarts': agent-3.1.log
)
"""What a run writes in its directory (the processes' logs with their restarts' too)."""


def default_run_dir(root: Path = Path("runs")) -> Path:
    """``root``/<local time to the second>, or with -2, -3, ... when that is taken (two runs
    started in the same second); made here, so that no other run takes it meanwhile."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for n in range(1, 1000):
        path = root / (stamp if n == 1 else f"{stamp}-{n}")
        try:
            path.mkdir(parents=True)
        except FileExistsError:
            continue
        except OSError as exc:
            raise ArgumentError(f"cannot make the run's directory {path}: {exc.strerror}") from None
        return path
    raise ArgumentError(f"no free run directory under {root} for {stamp}")


def prepare_run_dir(path: Path) -> Path:
    """``path`` made (with its parents) and found writable, and the files an earlier run
    left there removed; ArgumentError (a usage error, before anything starts) when it
    cannot be made or written to."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ArgumentError(f"--out {path}: {exc.strerror or exc}") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise ArgumentError(f"--out {path}: not writable")
    for pattern in RUN_FILES:
        for old in path.glob(pattern):
            try:
                old.unlink()
            except IsADirectoryError:
                raise ArgumentError(f"--out {path}: {old.name} is a directory") from None
            except OSError as exc:
                raise ArgumentError(f"--out {path}: cannot remove {old.name}: {exc.strerror}") from None
    return path
