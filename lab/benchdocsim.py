"""docs/performance.md's section on the in-process simulator, with its recorded baseline."""

from __future__ import annotations

from typing import Any

from uavswarm.lab.benchdocclock import steal


def simulator_section(runs: list[dict[str, Any]], baseline: dict[str, Any] | None) -> list[str]:
    """The in-process simulator, one flight and stacked batches; the recorded baseline."""
    lines = [
        "",
        "## The in-process simulator (`operator sim`, circle of lambda = 1 m)",
        "",
        "One flight, and stacked batches (`--runs K`: K flights, one seed each, in one array,",
        "as the law study runs its cells); x real time counts the simulated seconds of all",
        "the flights per wall second, on the compiled engine; first call is the engine's,",
        "loaded from numba's cache (not in wall). Both cores: a batch of 8 flights or more",
        "flies its flights side by side, a smaller one of N >= 32 each flight's robots, a",
        "block of them per core flying each tick at once (sim/engineloop.py `fly_robots`; it",
        "wants the cores to itself: beside another busy process it is slower than one core).",
    ]
    repeated = [len(s["x_real_time_runs"]) for s in runs if "x_real_time_runs" in s]
    if repeated:
        lines += [
            f"Each row is the median of {max(repeated)} runs, each in a process of its own, with the",
            "range of all in brackets: a run lasts 0.01-0.5 s of wall, and one run alone scatters.",
            "Each core's speed is probed just before each run: a loop of 10^6 Python additions, in",
            "ms (lab/procstat.py `core_probe`; the range over the cores and runs). A shared VM's",
            "cores can each run at half speed for seconds or minutes with no CPU steal at all.",
        ]
    lines += [
        "",
        "| N | flights | simulated per flight (s) | wall (s) | x real time | first call (s) | core probe (ms) | steal |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for s in runs:
        jit = "-" if s.get("jit_s") is None else f"{s['jit_s']:.2f}"
        each = s.get("x_real_time_runs")
        spread = f" ({min(each)}-{max(each)})" if each else ""
        probes = [v for run in s.get("core_probe_ms_runs", []) for v in run]
        probe = f"{min(probes):g}-{max(probes):g}" if probes else "-"
        lines.append(
            f"| {s['agents']} | {s.get('runs', 1)} | {s['simulated_s']:g} "
            f"| {s['wall_s']:.2f} | {s['x_real_time']}{spread} | {jit} | {probe} | {steal(s)} |"
        )
    if baseline:
        m = baseline["machine"]
        lines += [
            "",
            "The baseline, recorded: the simulator's numpy engine (the law's array forms, one numpy",
            "call per formula per tick), since deleted, measured by this bench beside the compiled",
            f"engine, one after the other, in one run on its machine ({m['cores']} cores, {m['cpu']});",
            "the ratio is the compiled engine's speed over the numpy engine's in that run",
            "(docs/performance-baseline.json).",
            "",
            "| N | flights | simulated per flight (s) | numpy x real time | compiled x real time | ratio | steal |",
            "|---|---|---|---|---|---|---|",
        ]
        for s in baseline["simulator"]:
            a, b = s["numpy"], s["compiled"]
            lines.append(
                f"| {s['agents']} | {s['runs']} | {s['simulated_s']:g} | {a['x_real_time']} "
                f"| {b['x_real_time']} | {b['x_real_time'] / a['x_real_time']:.0f}x | {steal(a)} |"
            )
    return lines
