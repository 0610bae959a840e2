"""docs/performance.md's section on the floor (lab/benchfloor.py: the skeleton of this
runtime's messages beside the runtime at the same N), from ``operator bench``'s JSON
(lab/benchdoc.py renders the rest)."""

from __future__ import annotations

from typing import Any


def _ratio(x: float, y: float) -> str:
    return f"{x / y:.1f}" if y > 0 else "-"


def floor_section(floor: dict[str, Any], defaults: list[dict[str, Any]]) -> list[str]:
    """One row per N of the skeleton, beside ``defaults``' run of the same N (the real-time
    runs at the runtime's defaults)."""
    idle = floor.get("idle", {})
    lines = [
        "",
        "## The floor: a skeleton of this runtime's messages",
        "",
        "lab/skeleton.py, in the same run: a relay puts a 300-byte message to each of N agent",
        "processes every 10 ms (as the world puts the measurements), each agent does 100 us of",
        "busy work and puts a 300-byte reply (its state); the same zenoh configuration and",
        "topology as the runtime's at that N (from 32 agents every process a client of a router",
        "of the run's own; a record made before the skeleton did so ran it in the peer mesh), no",
        "control maths. Router CPU: over the relay's measurement. Ratio: this runtime at its defaults",
        "over the skeleton at the same N (agent CPU; world over relay CPU).",
        "One zenoh process with nothing to do: "
        + (f"{idle['cpu_percent']:.2f} % of a core." if "cpu_percent" in idle else "not measured."),
        "",
        "| N | topology | skeleton: late ticks | relay CPU % | router CPU % | CPU % per agent (mean / max)"
        " | runtime: late ticks | world CPU % | CPU % per agent (mean) | agent CPU ratio"
        " | world / relay CPU |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for sk in floor.get("skeleton", []):
        n, topology = sk["agents"], sk.get("topology", "mesh")
        if "error" in sk:
            lines.append(f"| {n} | {topology} | did not run: {sk['error']} |  |  |  |  |  |  |  |  |")
            continue
        cpu, relay_cpu = sk["agent_cpu_percent"], sk["relay"]["cpu_percent"]
        router = sk.get("router_cpu_percent")
        base = next((r for r in defaults if r["agents"] == n), None)
        head = (
            f"| {n} | {topology} | {100 * sk['late_fraction']:.2f} % | {relay_cpu:.1f}"
            f" | {'-' if router is None else f'{router:.1f}'} | {cpu['mean']:.2f} / {cpu['max']:.2f} |"
        )
        if base is None:
            lines.append(head + " not measured |  |  |  |  |")
            continue
        a, w = base["agent_cpu_percent"]["mean"], base["world"]["cpu_percent"]
        lines.append(
            head + f" {100 * base['agent_ticks']['late_fraction']:.2f} % | {w:.1f} | {a:.1f} | "
            f"{_ratio(a, cpu['mean'])} | {_ratio(w, relay_cpu)} |"
        )
    return lines


__all__ = ["floor_section"]
