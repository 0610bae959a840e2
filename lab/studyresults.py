"""The formation-law study's results file (lab/study.py flies the cells): its rows
written whole or not at all, read and checked, and merged with a new sweep's.

Imports nothing heavy: ``operator study`` reads and checks the file before any flight."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path


def save(rows: list[dict[str, object]], path: Path, meta: dict[str, object]) -> None:
    """Write the results to a temporary file beside ``path``, then rename it over ``path``:
    a crash or a full disk never leaves ``path`` half-written, the earlier results lost."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(json.dumps({"meta": meta, "rows": rows}, indent=1))
        os.replace(name, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(name)
        raise


class ResultsError(ValueError):
    """A results file that cannot be read, or is not a study's results; the message names it."""


ROW_FIELDS: dict[str, tuple[type, ...]] = {
    "law": (str,),
    "n": (int,),
    "sizing": (str,),
    "start": (str,),
    "disturbed": (bool,),
    "shape": (str,),
    "seeds": (int,),
    "spread_max": (int, float),
    "min_distance": (int, float),
    "converged_2": (int,),
    "converged_5": (int,),
    "converge_2_max": (int, float, type(None)),
    "converge_5_max": (int, float, type(None)),
    "runs_below_rho_c": (int,),
}
"""The fields of a row that ``merge`` and the page (lab/study_doc.py) read, and their types."""


def _check_rows(path: Path, rows: object) -> list[dict[str, object]]:
    if not isinstance(rows, list):
        raise ResultsError(f"{path}: 'rows' is not a list")
    for k, row in enumerate(rows):
        if not isinstance(row, dict):
            raise ResultsError(f"{path}: row {k} is not an object")
        missing = [key for key in ROW_FIELDS if key not in row]
        if missing:
            raise ResultsError(f"{path}: row {k} has no {', '.join(missing)}")
        for key, types in ROW_FIELDS.items():
            # bool is an int to isinstance: a count or N given as true is not one.
            value = row[key]
            if not isinstance(value, types) or (isinstance(value, bool) and bool not in types):
                raise ResultsError(f"{path}: row {k}: {key} is {value!r}")
    return rows


def load(path: Path) -> tuple[dict[str, object], list[dict[str, object]]]:
    """The meta and the rows of a results file that ``save`` wrote; ResultsError, naming the
    file and what is wrong with it, if it cannot be read or is not such a file."""
    try:
        text = path.read_text()
    except IsADirectoryError:
        raise ResultsError(f"{path} is a directory") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ResultsError(f"{path} cannot be read: {exc}") from None
    if not text.strip():
        raise ResultsError(f"{path} is empty")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ResultsError(f"{path} is not JSON: {exc}") from None
    if not isinstance(data, dict) or not isinstance(data.get("meta"), dict) or "rows" not in data:
        raise ResultsError(f"{path} is not a study's results: no 'meta' object and 'rows' list")
    meta: dict[str, object] = data["meta"]
    commands = meta.get("commands")
    if commands is not None and not (
        isinstance(commands, list) and all(isinstance(c, str) for c in commands)
    ):
        raise ResultsError(f"{path}: meta 'commands' is not a list of strings")
    if not isinstance(meta.get("command", ""), str):
        raise ResultsError(f"{path}: meta 'command' is not a string")
    return meta, _check_rows(path, data["rows"])


ROW_KEY = ("law", "n", "sizing", "start", "disturbed")
"""What names a cell's rows (one per formation of its timeline): its law, N, sizing, start
and disturbance (lab/study.py ``Cell.row_key``)."""


def row_key(row: dict[str, object]) -> tuple[object, ...]:
    """The values of ``row``'s ``ROW_KEY``: the cell it is of."""
    return tuple(row[k] for k in ROW_KEY)


def _seconds(d: dict[str, object], key: str) -> float:
    v = d.get(key, 0.0)
    return float(v) if isinstance(v, int | float) else 0.0


def merge(
    old_meta: dict[str, object],
    old_rows: list[dict[str, object]],
    meta: dict[str, object],
    rows: list[dict[str, object]],
) -> tuple[dict[str, object], list[dict[str, object]]]:
    """An earlier sweep's results with a new one's: the new rows replace the old ones of
    the same cells, the commands are listed in turn, and the wall time is the new run's
    plus the earlier one's share for the rows kept (in proportion to the rows' own
    ``wall_s``, or to their count where the rows have none): a cell flown again counts
    once, not twice.  The earlier commands are listed only if a row of theirs is kept."""
    done = {row_key(r) for r in rows}
    kept = [r for r in old_rows if row_key(r) not in done]
    old_cells = sum(_seconds(r, "wall_s") for r in old_rows)
    kept_cells = sum(_seconds(r, "wall_s") for r in kept)
    share = kept_cells / old_cells if old_cells > 0.0 else len(kept) / len(old_rows) if old_rows else 0.0
    old_wall = _seconds(old_meta, "wall_s")
    earlier = old_meta.get("commands") or [old_meta.get("command", "operator study")]
    merged = {
        **meta,
        "wall_s": round(_seconds(meta, "wall_s") + old_wall * share, 1),
        "commands": [*(earlier if kept else []), meta["command"]],  # type: ignore[misc]
    }
    return merged, kept + rows


__all__ = ["ROW_FIELDS", "ROW_KEY", "ResultsError", "load", "merge", "row_key", "save"]
