"""docs/formation-laws.md from the study's JSON: the tables and the plots, after the page's
prose (``study_text.INTRO``)."""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable
from pathlib import Path

from uavswarm.core.constants import RHO_C
from uavswarm.lab.study_text import INTRO

Row = dict[str, object]


def _num(r: Row, key: str) -> float:
    v = r[key]
    if not isinstance(v, int | float):
        raise TypeError(f"{key} is not a number: {v!r}")
    return float(v)


def _int(r: Row, key: str) -> int:
    v = r[key]
    if not isinstance(v, int):
        raise TypeError(f"{key} is not an integer: {v!r}")
    return v


def _f(v: object, digits: int = 1, scale: float = 1.0) -> str:
    if v is None:
        return "-"
    if not isinstance(v, int | float):
        return str(v)
    x = float(v) * scale
    return "-" if not math.isfinite(x) else f"{x:.{digits}f}"


def _cell_text(r: Row) -> str:
    seeds = _int(r, "seeds")
    t5 = r["converge_5_max"] if _int(r, "converged_5") == seeds else None
    t2 = r["converge_2_max"] if _int(r, "converged_2") == seeds else None
    mark = " **!**" if _num(r, "min_distance") < RHO_C else ""
    return f"{_f(r['spread_max'], 1, 100)} / {_f(t5)} / {_f(t2)} / {_f(r['min_distance'], 2)}{mark}"


def _table(rows: list[Row], ns: list[int]) -> list[str]:
    by: dict[tuple[str, str], dict[int, Row]] = defaultdict(dict)
    for r in rows:
        by[(str(r["start"]), str(r["shape"]))][_int(r, "n")] = r
    out = [
        "| start | shape | " + " | ".join(f"N={n}" for n in ns) + " |",
        "|---|---|" + "---|" * len(ns),
    ]
    order = ["transitions", "random-circle", "random-line", "random-sector"]
    for (start, shape), cells in sorted(by.items(), key=lambda kv: (order.index(kv[0][0]), kv[0][1])):
        out.append(
            f"| {start} | {shape} | "
            + " | ".join(_cell_text(cells[n]) if n in cells else "" for n in ns)
            + " |"
        )
    return out


def _summary(rows: list[Row]) -> dict[str, object]:
    calm = [r for r in rows if not r["disturbed"]]
    windy = [r for r in rows if r["disturbed"]]

    def worst(rs: Iterable[Row], key: str) -> float:
        return max((_num(r, key) for r in rs), default=math.nan)

    flights = sum(_int(r, "seeds") for r in rows if r["shape"] in ("circle",) or r["start"] != "transitions")
    return {
        "spread_calm": worst(calm, "spread_max"),
        "spread_windy": worst(windy, "spread_max"),
        "min_distance": min((_num(r, "min_distance") for r in rows), default=math.nan),
        "below": sum(_int(r, "runs_below_rho_c") for r in rows),
        "flights": flights,
        "cells_calm_over_2": sum(1 for r in calm if _num(r, "spread_max") > 0.02),
        "cells_calm": len(calm),
        "cells_windy_over_5": sum(1 for r in windy if _num(r, "spread_max") > 0.05),
        "cells_windy": len(windy),
    }


def _plots(rows: list[Row], figures: Path) -> list[str]:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return ["(plots need matplotlib: `pip install -e '.[viz]'`)"]
    figures.mkdir(parents=True, exist_ok=True)
    laws = sorted({str(r["law"]) for r in rows})
    names = []
    for key, label, fname, scale, logy in (
        ("spread_max", "worst final spread [% of lambda]", "laws-spread.png", 100.0, True),
        ("min_distance", "closest approach [m]", "laws-min-distance.png", 1.0, False),
    ):
        # Fixed margins rather than tight_layout, which draws the figure once more to fit them.
        fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharey=True)
        fig.subplots_adjust(left=0.06, right=0.99, bottom=0.14, top=0.92, wspace=0.06)
        for ax, shape in zip(axes, ("circle", "line", "sector"), strict=True):
            for law in laws:
                pts: dict[int, float] = {}
                for r in rows:
                    if r["law"] == law and r["shape"] == shape and not r["disturbed"]:
                        n = _int(r, "n")
                        v = _num(r, key) * scale
                        pts[n] = (
                            max(pts.get(n, -math.inf), v)
                            if key == "spread_max"
                            else min(pts.get(n, math.inf), v)
                        )
                ns = sorted(pts)
                ax.plot(ns, [max(pts[n], 1e-3) if logy else pts[n] for n in ns], marker="o", label=law)
            if key == "min_distance":
                ax.axhline(RHO_C, color="red", linestyle="--", linewidth=1, label="rho_c")
            else:
                ax.axhline(2.0, color="grey", linestyle="--", linewidth=1, label="2 %")
            ax.set_title(f"{shape} (no disturbance, all starts and sizings)")
            ax.set_xlabel("N")
            if logy:
                ax.set_yscale("log")
            ax.grid(True, alpha=0.3)
        axes[0].set_ylabel(label)
        axes[-1].legend(fontsize=8)
        fig.savefig(figures / fname, dpi=90)
        plt.close(fig)
        names.append(f"![{label}](figures/{fname})")
    return names


def render(rows: list[Row], meta: dict[str, object], out: Path) -> None:
    from uavswarm.core.constants import RHO_COMM
    from uavswarm.core.metrics import SETTLE_WINDOW

    machine = f"{meta.get('cores')} cores, {meta.get('cpu')}, Python {meta.get('python')}"
    text = [
        INTRO.format(
            command="\n".join(meta.get("commands") or [meta.get("command", "operator study")]),  # type: ignore[arg-type]
            date=meta.get("date", "?"),
            machine=machine,
            wall=meta.get("wall_s", "?"),
            rho_comm=RHO_COMM,
            settle=SETTLE_WINDOW,
        )
    ]
    laws = sorted({str(r["law"]) for r in rows}, key=lambda s: (s != "ring-unrolled", s))
    text.append("## Results in brief\n")
    text.append(
        "| law | cells | worst spread, no disturbance | cells > 2 % | worst spread, disturbed | cells > 5 % "
        "| closest approach | formations below rho_c | flights |"
    )
    text.append("|---|---|---|---|---|---|---|---|---|")
    # The large swarms (lab/study.py LARGE_N) on lines of their own: their verdicts are
    # not the small swarms'.
    groups = [(law, [r for r in rows if r["law"] == law and _int(r, "n") <= 16]) for law in laws] + [
        (law, [r for r in rows if r["law"] == law and _int(r, "n") > 16]) for law in laws
    ]
    for law, lr in groups:
        if not lr:
            continue
        s = _summary(lr)
        ns = sorted({_int(r, "n") for r in lr})
        windy = (
            f"| {_f(s['spread_windy'], 2, 100)} % | {s['cells_windy_over_5']} of {s['cells_windy']} "
            if s["cells_windy"]
            else "| not run | - "
        )
        text.append(
            f"| `{law}` | N in {ns} | {_f(s['spread_calm'], 2, 100)} % "
            f"| {s['cells_calm_over_2']} of {s['cells_calm']} "
            + windy
            + f"| {_f(s['min_distance'], 3)} m | {s['below']} | {s['flights']} |"
        )
    text.append("")
    text.append(
        "A cell is one (law, N, sizing, start, disturbance) with its seeds; a transitions flight "
        'counts once for its three formations; "formations below rho_c" counts each (flight, formation) in '
        'which two vehicles came closer than rho_c = 0.16 m. "not run": no disturbed cells for that law.\n'
    )
    text.extend(p + "\n" for p in _plots(rows, out.parent / "figures"))
    text.append(
        "Both plots are drawn by `operator study` into docs/figures/ (`operator study --render-only` "
        "redraws them from formation-laws.json); they show the cells without disturbance.\n"
    )
    for law in laws:
        lr = [r for r in rows if r["law"] == law]
        ns = sorted({_int(r, "n") for r in lr})
        text.append(f"## `{law}`\n")
        text.append(
            "Each entry: worst spread [%] / worst t5 [s] / worst t2 [s] / closest approach [m] "
            "(**!** below rho_c).\n"
        )
        for sizing in ("R=0.8", "lambda=1"):
            for disturbed in (False, True):
                cell_rows = [r for r in lr if r["sizing"] == sizing and bool(r["disturbed"]) is disturbed]
                if not cell_rows:
                    continue
                seeds = sorted({_int(r, "seeds") for r in cell_rows})
                kind = "disturbed" if disturbed else "no disturbance"
                text.append(f"### {sizing}, {kind} ({seeds[0]} seeds per cell)\n")
                text.extend(_table(cell_rows, [n for n in ns if any(_int(r, "n") == n for r in cell_rows)]))
                text.append("")
    out.write_text("\n".join(text).rstrip() + "\n")
