"""docs/performance.md's section on the swarms started by hand (lab/benchhand.py), from
``operator bench``'s JSON (lab/benchdoc.py renders the rest)."""

from __future__ import annotations

from typing import Any

from uavswarm.lab.benchdocclock import steal


def hand_section(runs: list[dict[str, Any]]) -> list[str]:
    """One row per swarm started by hand: what the real-time runs' tables give, and
    whether every process found the router and exited 0."""
    lines = [
        "",
        "## Started by hand",
        "",
        "`uav-router`, then `uav-world --agents N` and N `uav-agent --id i`, none with another"
        " flag, each a client of the router it finds listening on this machine; the circle"
        " commanded by `operator set-formation` with no flag (lab/benchhand.py; alone:"
        " `python -m uavswarm.lab.benchhand --agents N`). The figures are of the window after"
        " the command, as the real-time runs' above; `operator status` is run with no flag after it.",
        "",
        "| N | all hover (s) | world x real time | late ticks, all / worst agent | states heard outside:"
        " slowest / median (Hz) | radio p99 (ms) | circle formed (s) | clients of the router"
        " | `operator status` saw | every process exited 0 | steal |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        if "error" in r:
            lines.append(f"| {r['agents']} | not run: {r['error']} | | | | | | | | | |")
            continue
        t, heard = r["agent_ticks"], r["states_heard_outside_hz"]
        circle = "no" if r["circle_after_s"] is None else r["circle_after_s"]
        exited = all(code == 0 for code in r["exit_codes"].values())
        lines.append(
            f"| {r['agents']} | {r['hover_after_s']} | {r['world']['real_time_factor']:.3f}x"
            f" | {100 * t['late_fraction']:.2f} / {100 * t['late_fraction_worst_agent']:.2f} %"
            f" | {heard['min']} / {heard['median']} | {r['radio_latency']['p99_ms']:.1f} | {circle}"
            f" | {r['clients_of_the_router']} of {r['agents'] + 1} | {r['status_alive']} agents{_said(r)}"
            f" | {'yes' if exited else 'no'} | {steal(r)} |"
        )
    return lines


def _said(r: dict[str, Any]) -> str:
    """What ``operator status`` said of real time, where the run recorded it."""
    said = r.get("status_held")
    return "" if said is None else ", real time held" if said else ", real time not held"


__all__ = ["hand_section"]
