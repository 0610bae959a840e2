"""``operator study``: the formation-law sweep of the fast simulator and the page it writes."""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING

from uavswarm.agent.lawspec import LawSpecError, add_law_argument, load_law, parse_parameters
from uavswarm.common.runtime import Interrupted
from uavswarm.lab.procstat import machine
from uavswarm.lab.studyresults import ResultsError, load, merge, row_key, save
from uavswarm.sim.batchresult import fallback_notice
from uavswarm.sim.cli import OfflineError, interruptible
from uavswarm.sim.cluster import (
    ConnectInterrupted,
    SchedulerLostError,
    add_scheduler_flags,
    connect,
    disconnect,
    size,
)

if TYPE_CHECKING:
    from uavswarm.lab.study import Cell

MAX_JOBS = 64
"""The most processes ``--jobs`` starts here."""


def _check(ok: bool, message: str) -> None:
    if not ok:
        raise OfflineError(message)


def _same_file(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` name one file: the same path once resolved, or (a hard link)
    the same file on disk."""
    if a.resolve() == b.resolve():
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet): not the same
        return False


def _writable(flag: str, path: Path) -> None:
    """OfflineError unless ``path`` can be written, checked before any flight so that a
    path that cannot take the results does not lose them after the sweep: not a
    directory, and under the nearest directory that exists (the rest are made), one
    that may be written into."""
    if path.is_dir():
        raise OfflineError(f"{flag} {path} is a directory")
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise OfflineError(f"{flag} {path} cannot be written: {parent} is not a directory")
    target = path if path.exists() else parent
    if not os.access(target, os.W_OK):
        raise OfflineError(f"{flag} {path} cannot be written: {target} is not writable")


def _load(results: Path) -> tuple[dict[str, object], list[dict[str, object]]]:
    try:
        return load(results)
    except ResultsError as exc:
        raise OfflineError(f"--results {exc}") from None


def _fly(todo: list[Cell], args: argparse.Namespace, cluster: dict[str, int]) -> list[dict[str, object]]:
    """The sweep's rows; ``cluster`` is given the Dask cluster's size when it began (left
    empty: flown here)."""
    from uavswarm.lab.study import sweep

    client = None
    if args.scheduler is not None:
        client = connect(args.scheduler, args.scheduler_timeout)
    try:
        if client is not None:
            workers, threads = size(client, len(todo), args.scheduler_timeout)
            cluster.update(workers=workers, threads=threads)
        return sweep(todo, args.seeds, args.jobs, client=client)
    finally:
        if client is not None:
            disconnect(client)


def _not_saved(todo: list[Cell], saved: list[dict[str, object]], seeds: int, results: Path) -> list[Cell]:
    """The cells of ``todo`` that ``saved`` (the rows of --results) has no row of at
    ``seeds`` flights; a cell flown with other seeds is flown again.  Says how many."""
    done = {row_key(r) for r in saved if r.get("seeds") == seeds}
    left = [c for c in todo if c.row_key not in done]
    print(
        f"operator study: {len(todo) - len(left)} of {len(todo)} cells are in {results} with "
        f"--seeds {seeds}; flying the other {len(left)}",
        file=sys.stderr,
    )
    return left


def _save_lost(
    lost: SchedulerLostError,
    meta: dict[str, object],
    earlier: tuple[dict[str, object], list[dict[str, object]]] | None,
    results: Path,
) -> int:
    """The scheduler lost mid-sweep: the rows of the cells that came back saved, merged
    into those of ``results`` if it has a study's (read now if not with ``--merge``), so
    that neither the flights nor the file's earlier rows are lost; the page is not
    written.  One line; exit status 1."""
    rows = [row for out in lost.done.values() for row in out]
    flown = f"{len(lost.done)} of {lost.total} cells completed"
    said = f"operator study: {lost}: {flown}"
    if not rows:
        print(f"{said}; {results} not written", file=sys.stderr)
        return 1
    if earlier is None and results.exists():
        with contextlib.suppress(ResultsError):  # not a study's results: replaced, as a sweep would
            earlier = load(results)
    meta["stopped"] = f"{lost}: {flown}"
    into = ""
    if earlier is not None:
        meta, merged = merge(*earlier, meta, rows)
        kept = len(merged) - len(rows)
        into = f", with {kept} earlier row{'' if kept == 1 else 's'} of other cells"
        rows = merged
    save(rows, results, meta)
    print(
        f"{said}; their rows are saved in {results}{into}; the page is not written (rerun with"
        " --missing to complete it)",
        file=sys.stderr,
    )
    return 1


class _StudyParser(argparse.ArgumentParser):
    """The study's parser, which keeps the arguments it was given, those after ``study``
    (``study_argv``): the page's command line, whatever options came before the
    subcommand (``operator --log-level INFO study``) and wherever the arguments came
    from (sys.argv, or ``main([...])``)."""

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        parsed, extras = super().parse_known_args(args, namespace)
        parsed.study_argv = list(sys.argv[1:] if args is None else args)
        return parsed, extras


def add_study_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    text = "run the formation-law sweep and write docs/formation-laws.md"
    p = sub.add_parser("study", help=text, description=text)
    # The subcommands' parsers are all of the parent's class (operator/cli.py): this one
    # alone records its arguments.
    p.__class__ = _StudyParser
    add_law_argument(
        p,
        "--laws",
        "--law",
        nargs="+",
        default=None,
        metavar="LAW",
        help_suffix=" (default: the four built-in laws)",
    )
    p.add_argument(
        "--law-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set one of the laws' parameters (repeatable; each law studied must have it; "
        "docs/extending.md); the page names the law with them",
    )
    p.add_argument("--n", nargs="+", type=int, default=None, help="robot counts (default: 2 3 4 5 6 8 12 16)")
    p.add_argument(
        "--sizings", nargs="+", choices=["R=0.8", "lambda=1"], default=None, help="(default: both)"
    )
    p.add_argument(
        "--disturbance",
        choices=["both", "none", "on"],
        default="both",
        help="cells without and/or with disturbance (default: %(default)s)",
    )
    p.add_argument("--seeds", type=int, default=50, help="flights per cell (default: %(default)s)")
    p.add_argument(
        "--jobs",
        type=int,
        default=min(os.cpu_count() or 1, MAX_JOBS),
        help=f"processes here, 1 flying the cells in this one (default: all cores, at most {MAX_JOBS})",
    )
    add_scheduler_flags(p, "the cells (one task each)")
    p.add_argument("--results", default="docs/formation-laws.json", help="JSON of every cell")
    p.add_argument("--out", default="docs/formation-laws.md", help="the document to write")
    p.add_argument("--render-only", action="store_true", help="only re-render --out from --results")
    p.add_argument(
        "--merge", action="store_true", help="keep the cells of --results that this run does not redo"
    )
    p.add_argument(
        "--missing",
        action="store_true",
        help="--merge, flying only the cells --results has no rows of at these --seeds "
        "(completes a sweep that was stopped or lost its scheduler)",
    )


def study(args: argparse.Namespace) -> int:
    from uavswarm.lab import study as st
    from uavswarm.lab.study_doc import render

    results, out = Path(args.results), Path(args.out)
    _check(
        not _same_file(results, out),
        f"--results and --out are the same file, {results}: the page would replace the results",
    )
    if not args.render_only:
        _writable("--results", results)
    _writable("--out", out)
    if not args.render_only:
        laws = list(dict.fromkeys(args.laws or st.law_names()))  # each checked, and said, once
        for spec in laws:
            try:
                notice = fallback_notice(parse_parameters(load_law(spec), args.law_param))
            except LawSpecError as exc:
                raise OfflineError(str(exc)) from None
            if notice is not None:
                print(notice, file=sys.stderr)
        ns = args.n or list(st.ALL_N)
        _check(all(2 <= n <= 64 for n in ns), "--n values must be in [2, 64]")
        _check(1 <= args.seeds <= 1000, f"--seeds must be in [1, 1000], got {args.seeds}")
        _check(1 <= args.jobs <= MAX_JOBS, f"--jobs must be in [1, {MAX_JOBS}], got {args.jobs}")
        earlier = None
        if (args.merge or args.missing) and results.exists():
            # Read and checked before any flight: a file that cannot be merged is said now,
            # not after the sweep, with the new rows lost.
            earlier = _load(results)
        disturbances = {"both": (False, True), "none": (False,), "on": (True,)}[args.disturbance]
        todo = st.cells(laws, ns, disturbances, args.sizings or st.SIZINGS, args.law_param)
        if args.missing:
            todo = _not_saved(todo, earlier[1] if earlier is not None else [], args.seeds, results)
        t0 = time.perf_counter()
        cluster: dict[str, int] = {}
        lost: SchedulerLostError | None = None
        try:
            # SIGTERM would otherwise end this process at once and leave the pool's workers
            # flying, and SIGINT would wait for the cells in flight: both stop the sweep now.
            with interruptible():
                rows = _fly(todo, args, cluster) if todo else []
        except SchedulerLostError as exc:
            lost, rows = exc, []
        except Interrupted as exc:
            what = ": the cells in flight are stopped"
            if isinstance(exc, ConnectInterrupted):
                what = f" {exc.during}: no cell had started"
            print(f"operator study: stopped by {exc.name}{what}, {results} not written", file=sys.stderr)
            return 128 + exc.signum
        meta = {
            **machine(),
            "wall_s": round(time.perf_counter() - t0, 1),
            "date": datetime.now(UTC).strftime("%Y-%m-%d"),
            "command": " ".join(["operator", "study", *getattr(args, "study_argv", [])]),
            "jobs": args.jobs,
        }
        if cluster:
            # The cells ran on a Dask cluster: its size when the sweep began, not this machine's.
            meta["cluster"] = cluster
        if lost is not None:
            return _save_lost(lost, meta, earlier, results)
        if earlier is not None:
            meta, rows = merge(*earlier, meta, rows)
        save(rows, results, meta)
    _check(results.exists(), f"--results {results} does not exist: run the sweep first")
    meta, rows = _load(results)
    out.parent.mkdir(parents=True, exist_ok=True)
    render(rows, meta, out)
    print(f"wrote {args.out} ({len(rows)} rows) from {results}")
    return 0
