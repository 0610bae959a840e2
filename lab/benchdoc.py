"""docs/performance.md from what ``operator bench`` measured (lab/bench.py)."""

from __future__ import annotations

from typing import Any

from uavswarm.lab.benchdocclock import (
    cores,
    course_section,
    lockstep_scale_section,
    lockstep_section,
    paced_section,
    startup_section,
    steal,
    topology_note,
)
from uavswarm.lab.benchdocfloor import floor_section
from uavswarm.lab.benchdochand import hand_section
from uavswarm.lab.benchdocsim import simulator_section
from uavswarm.operator.timing import LATE_HELD as LATE_TARGET
from uavswarm.operator.timing import REAL_TIME as PACE_TARGET

SPACING = 1.0
"""The circle's lambda [m] at every N (R = lambda / (2 sin(pi / N))): within radio range."""


def held(r: dict[str, Any]) -> bool:
    """Whether a real-time run held real time: it ran, the world kept ``PACE_TARGET`` of
    real time or more, every agent's late ticks were ``LATE_TARGET`` or fewer, and the
    circle formed."""
    pace = r.get("world", {}).get("real_time_factor")
    ticks = r.get("agent_ticks", {})
    # The worst agent's late ticks where the run has them (an older run: all agents' together).
    late = ticks.get("late_fraction_worst_agent", ticks.get("late_fraction"))
    return (
        "error" not in r
        and bool(r["converged"])
        and late is not None
        and late <= LATE_TARGET
        and pace is not None
        and pace >= PACE_TARGET
    )


def largest_held(realtime: list[dict[str, Any]]) -> int | None:
    return max((r["agents"] for r in realtime if held(r)), default=None)


def tuned(r: dict[str, Any]) -> bool:
    """Whether a real-time run was tuned for scale (not the runtime's defaults: a run
    records the world's default radio delivery of its time, immediate when it does not)."""
    default = r.get("default_radio_delivery", "immediate")
    radio = r.get("radio_delivery", default) != default
    return radio or r.get("rt_priority") is not None or _other_scheduling(r) is not None


def _other_scheduling(r: dict[str, Any]) -> str | None:
    """The agents' ``--scheduling`` of a run unless the default of its time (before: normal)."""
    scheduling = str(r.get("agent_scheduling", "normal"))
    return None if scheduling == r.get("default_agent_scheduling", "normal") else scheduling


def _configuration(r: dict[str, Any]) -> str:
    if not tuned(r):
        return "default"
    parts = [f"{r.get('radio_delivery', 'immediate')} radio"]
    if r.get("rt_priority") is not None:
        parts.append(f"FIFO {r['rt_priority']}")
    if (scheduling := _other_scheduling(r)) is not None:
        parts.append(f"{scheduling} scheduling")
    return ", ".join(parts)


_steal = steal


def _pss(r: dict[str, Any]) -> str:
    """The PSS columns of a real-time run; dashes for a run recorded before PSS was."""
    if "agent_pss_mb" not in r:
        return "- | -"
    return f"{r['agent_pss_mb']['mean']:.0f} | {r['swarm_pss_mb']:.0f}"


def render(doc: dict[str, Any], baseline: dict[str, Any] | None = None) -> str:
    """The page of docs/performance.md for what ``operator bench`` measured, with the
    recorded ``baseline`` of the simulator (docs/performance-baseline.json) if given."""
    lines = _header(doc)
    bad = [r for r in doc["realtime"] if "error" in r]
    rt = [r for r in doc["realtime"] if "error" not in r]
    if bad:
        lines += [*(f"N = {r['agents']} ({_configuration(r)}) did not run: {r['error']}." for r in bad), ""]
    if rt:
        lines += _realtime(rt, doc["options"]["measure"])
        lines += _radio(rt)
        lines += _traffic(rt, doc["options"]["traffic"])
        lines += _cost(rt, doc["options"]["measure"])
    if doc.get("floor"):
        lines += floor_section(doc["floor"], [r for r in rt if not tuned(r)])
    if doc["simulator"]:
        lines += simulator_section(doc["simulator"], baseline)
    if doc.get("recording"):
        lines += _recording(doc["recording"], rt)
    if doc["lockstep"]:
        lines += lockstep_section(doc["lockstep"], doc["machine"]["cores"])
    for key, section in (
        ("lockstep_scale", lockstep_scale_section),
        ("paced", paced_section),
        ("course", course_section),
        ("startup", startup_section),
        ("by_hand", hand_section),
    ):
        if doc.get(key):  # absent from a run recorded before it had the section
            lines += section(doc[key])
    lines.append("")
    return "\n".join(lines)


_SCHEDULING = {  # the agents' scheduling as the page says it (a run recorded before: normal)
    "default": "SCHED_BATCH in real time without `--rt-priority`, else the normal policy "
    "(`--scheduling`'s defaults)",
    "batch": "SCHED_BATCH (`--scheduling batch`)",
    "normal": "the normal policy, SCHED_OTHER (`--scheduling normal`)",
}


def _header(doc: dict[str, Any]) -> list[str]:
    """The title, how the page was made, and the machine."""
    m = doc["machine"]
    pk = m["packages"]
    return [
        "# Performance",
        "",
        "Written by `operator bench` (`make bench`); rerun it to reproduce. Figures are",
        "from one run on the machine below; other load on the machine changes them.",
        "",
        f"Machine: {m['cpu']}, {m['cores']} cores, {m['ram_gb']} GB RAM, {m['os']}; Python {m['python']},",
        f"eclipse-zenoh {pk['eclipse-zenoh']}, numpy {pk['numpy']}, scipy {pk['scipy']}, control {pk['control']};",
        f"load average at start {m['load_average_at_start']}; {m['date']}; the run took {doc['wall_s']:.0f} s;",
        f"CPU steal over the run (the hypervisor's share of this machine's CPU time): {_steal(doc)}.",
        f"The agents' control step: {doc['options'].get('agent_step', 'not recorded')} (agent/native.py).",
        f"The agents' threads: {_SCHEDULING[str(doc['options'].get('agent_scheduling', 'normal'))]}.",
        *([f"Every process's interpreter: {m['interpreter']}."] if "interpreter" in m else []),
        "",
    ]


def _realtime(rt: list[dict[str, Any]], measure: float) -> list[str]:
    """Real-time scale: the runs' ticks, work, CPU and memory, and the largest N held."""
    lines = [
        "## Real time: N agent processes and the world, 100 Hz control",
        "",
        f"From the paper's bunched start (two rows, 0.45 m apart) to a circle of lambda = {SPACING:g} m; statistics over the first"
        f" {measure:g} s after the command.",
        "Tick period: interval between the starts of successive control ticks (median over agents of each",
        "agent's per-second median and p99); late: ticks > 1.5 periods after the previous one. World: work",
        "per 10 ms measurement period (5 physics steps, the measurements, the radio's links, truth) and",
        "simulated / wall time. Configuration: default (the runtime's defaults: the radio delivers a",
        "period's states with the next measurements, one message per agent per period; time-shared",
        "scheduling), or tuned for scale (`--rt-priority P`: the agents' control loops and the callbacks",
        "they wait on under SCHED_FIFO at P, the world's at P - 1), as `operator up --rt-priority P` runs",
        "them; a run with another radio delivery or scheduling than the default says which.",
        "Steal: the share of this virtual machine's CPU time its hypervisor gave to others during the window",
        "(from /proc/stat). Core probe: each core's time for 10^6 Python additions just before the run",
        "(lab/procstat.py `core_probe`); a shared VM's core can run at half speed with no steal at all.",
        "Memory at the window's end (/proc/PID/smaps_rollup): RSS counts every page a process maps, so",
        "each agent's counts its own copy of the pages all share (libpython, zenoh's library); PSS divides",
        "each page among the processes that map it, and the swarm's PSS (the agents' and the world's) is",
        "the memory they take together.",
        "States heard outside: each agent's `agent/<id>/state` as a zenoh peer outside the swarm",
        "(listening on 127.0.0.1, scouting on the loopback interface, nothing else configured)",
        "heard it over the window, the slowest agent's rate and the median. Circle formed: seconds after"
        " the command (`<=`: a bound, timed by a bench that timed a circle formed in the window at its end)."
        # A run that does not say its topology was made in the mesh.
        + topology_note([{"topology": "mesh", **r} for r in rt]),
        "",
        "| N | configuration | tick p50 (ms) | tick p99 (ms), median / worst agent | late ticks, all / worst agent "
        "| agent work p50 / p99 (ms) "
        "| world work p50 / p99 (ms) | world real-time factor | states heard outside, slowest / median (Hz) "
        "| CPU % per agent (mean / max) | world CPU % | router CPU % "
        "| RSS per agent (MB) | world RSS (MB) | PSS per agent (MB) | swarm PSS (MB) | circle formed (s) "
        "| core probe (ms) | steal |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rt:
        a, w = r["agent_ticks"], r["world"]
        bound = "" if r.get("converge_timed") else "<= "
        formed = f"{bound}{r['converge_s']}" if r["converged"] else "no"
        worst = a.get("late_fraction_worst_agent")
        worst_late = "-" if worst is None else f"{100 * worst:.2f} %"
        hz = r.get("states_heard_outside_hz")
        heard = f"{hz['min']} / {hz['median']}" if hz else "-"
        router = r.get("router_cpu_percent")
        lines.append(
            f"| {r['agents']} | {_configuration(r)} | {a['period_p50_ms']:.2f} | {a['period_p99_ms_median_agent']:.2f} / "
            f"{a['period_p99_ms_worst_agent']:.2f} | {100 * a['late_fraction']:.2f} % / {worst_late} | "
            f"{a['work_p50_ms']:.2f} / {a['work_p99_ms']:.2f} | {w['work_p50_ms']:.2f} / {w['work_p99_ms']:.2f} | "
            f"{w['real_time_factor']:.3f} | {heard} | "
            f"{r['agent_cpu_percent']['mean']:.1f} / {r['agent_cpu_percent']['max']:.1f} | {w['cpu_percent']:.1f} | "
            f"{'-' if router is None else f'{router:.1f}'} | {r['agent_rss_mb']['mean']:.0f} | "
            f"{w['rss_mb']:.0f} | {_pss(r)} | {formed} | {cores(r)} | {_steal(r)} |"
        )
    largest = largest_held(rt)
    by_mode = [
        f"{name} {largest_held([r for r in rt if tuned(r) == is_tuned]) or 'none'}"
        for name, is_tuned in (("default", False), ("tuned", True))
        if any(tuned(r) == is_tuned for r in rt)
    ]
    lines += [
        "",
        f"Largest N measured in real time (the world at {PACE_TARGET:g}x real time or more, late ticks "
        f"<= {100 * LATE_TARGET:g} % in every agent, the circle formed): {largest if largest is not None else 'none'} "
        f"(by configuration: {', '.join(by_mode)}).",
    ]
    return lines


def _radio(rt: list[dict[str, Any]]) -> list[str]:
    """Radio latency through the world against raw zenoh."""
    lines = [
        "",
        "## Radio latency: agent publish -> neighbour receive",
        "",
        "Through the world's radio medium (each receiving agent times the states it hears",
        "from their `sent` stamp) against raw zenoh: one process putting the same kind of",
        "state payload at 100 Hz, received and decoded by the benchmark, in the same run.",
        "",
        "| N | configuration | radio p50 (ms) | radio p99 (ms) | raw zenoh p50 (ms) | raw zenoh p99 (ms) | ratio p50 | ratio p99 |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rt:
        ra, raw, q = r["radio_latency"], r["raw_zenoh_latency"], r["radio_over_raw"]
        lines.append(
            f"| {r['agents']} | {_configuration(r)} | {ra['p50_ms']:.3f} | {ra['p99_ms']:.3f} | {raw['p50_ms']:.3f} | "
            f"{raw['p99_ms']:.3f} | {q['p50']} | {q['p99']} |"
        )
    return lines


def _traffic(rt: list[dict[str, Any]], traffic: float) -> list[str]:
    """Message cost: every put on the swarm's keys, by kind."""
    lines = [
        "",
        "## Message cost on the network",
        "",
        f"Every put on the swarm's keys, counted by one more subscriber for {traffic:g} s"
        " after the statistics window; a radio delivery carries one state, or with latency",
        "every state due for its receiver at once (per period: the states ride in `measured`).",
        "",
        "Each agent's states as that subscriber heard them: the slowest agent's rate and the median.",
        "",
        "| N | configuration | messages/s | kB/s | by kind (messages/s) | radio states/s (per delivery) "
        "| states heard per agent, slowest / median (Hz) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rt:
        t = r["traffic_per_s"]
        kinds = ", ".join(f"{k} {v['messages']}" for k, v in t["by_kind"].items())
        states = t.get("radio_states")
        deliveries = t["by_kind"].get("radio", {}).get("messages", 0)
        per = f"{states} ({states / deliveries:.2f})" if states is not None and deliveries else "-"
        hz = t.get("state_hz_per_agent")
        heard = f"{hz['min']} / {hz['median']}" if hz else "-"
        lines.append(
            f"| {r['agents']} | {_configuration(r)} | {t['messages']} | {t['bytes'] / 1e3:.0f} | {kinds} | {per} "
            f"| {heard} |"
        )
    return lines


AGENT_PARTS = ("receive", "control", "encode", "put")
WORLD_PARTS = ("physics", "radio", "measured", "truth", "receive")


def _rates(r: dict[str, Any], measure: float) -> tuple[float, float]:
    """(an agent's ticks, the world's periods) per second in the run's window: 100 each while
    the swarm keeps real time, fewer when the world falls behind and the agents wait for it."""
    ticks, agents = r["agent_ticks"].get("ticks", 0), r["agent_ticks"].get("agents_reporting", 0)
    agent_hz = ticks / (agents * measure) if ticks > 0 and agents > 0 and measure > 0 else 100.0
    factor = r["world"].get("real_time_factor") or 1.0
    return agent_hz, 100.0 * factor


def _cost(rt: list[dict[str, Any]], measure: float) -> list[str]:
    """Where the CPU goes: the parts of an agent's tick and of the world's period."""
    rows = [r for r in rt if r.get("cost_us", {}).get("agent")]
    if not rows:
        return []
    lines = [
        "",
        "## Cost model: where the CPU goes",
        "",
        "Each process times the parts of its work on the CPU clock of the thread doing it",
        "and reports the mean per tick once a second (`cost` of `diag/<role>/<id>`,",
        "common/costmeter.py); below, the median over agents and windows of the statistics",
        "window. Agent, per control tick [us]: receive (zenoh's callbacks: decoding the",
        "measurement and the states heard), control (the controller's step), encode and put",
        "(state and control). World, per 10 ms measurement period [us]: physics (5 steps),",
        "radio (links and the period's deliveries), measured (encoding and putting the",
        "measurements), truth, receive (its callbacks). Parts as CPU: their sum times the",
        "ticks (periods) per second the process made in the window (fewer than 100 when the",
        "world falls behind real time and the agents wait for it), as % of a core, beside",
        "the process's measured CPU; the rest is zenoh's own threads and the interpreter",
        "between the parts.",
        "",
        "| N | configuration | agent: " + " / ".join(AGENT_PARTS) + " | agent parts as CPU | agent CPU "
        "| world: " + " / ".join(WORLD_PARTS) + " | world parts as CPU | world CPU |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        a, w = r["cost_us"]["agent"], r["cost_us"].get("world", {})
        a_sum, w_sum = sum(a.get(p, 0.0) for p in AGENT_PARTS), sum(w.get(p, 0.0) for p in WORLD_PARTS)
        agent_hz, world_hz = _rates(r, measure)
        lines.append(
            f"| {r['agents']} | {_configuration(r)} | "
            + " / ".join(f"{a.get(p, 0.0):.0f}" for p in AGENT_PARTS)
            + f" | {a_sum * agent_hz / 1e4:.1f} % | {r['agent_cpu_percent']['mean']:.1f} % | "
            + " / ".join(f"{w.get(p, 0.0):.0f}" for p in WORLD_PARTS)
            + f" | {w_sum * world_hz / 1e4:.1f} % | {r['world']['cpu_percent']:.1f} % |"
        )
    return lines


def _recording(rec: dict[str, Any], rt: list[dict[str, Any]]) -> list[str]:
    """A run at the defaults with ``operator record --mcap`` beside it, against the run
    of the same N without it in this bench."""
    lines = [
        "",
        "## Recording a live swarm (`operator record --mcap`)",
        "",
        f"N = {rec['agents']} at the defaults, once alone (the row above) and once with the recorder",
        "beside it, writing every state and truth to a ROS 2 MCAP file. Recorder CPU: over its",
        "life, % of one core; its writing thread runs under SCHED_IDLE, on the CPU the swarm",
        "leaves idle. Stop: from Ctrl-C to its exit, the queue written out.",
        "",
    ]
    if "error" in rec:
        return [*lines, f"Did not run: {rec['error']}."]
    base = next((r for r in rt if r["agents"] == rec["agents"] and not tuned(r)), None)
    lines += [
        "| run | late ticks | tick p99 (ms), worst agent | CPU % per agent (mean) | world CPU % | radio p99 (ms) "
        "| recorder CPU % | stop (s) | MB per minute | steal |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in (("alone", base), ("recorded", rec)):
        if r is None:
            lines.append(f"| {name} | not measured in this run |  |  |  |  |  |  |  |  |")
            continue
        a, b = r["agent_ticks"], r.get("beside", {})
        cpu, stop, mb = (b.get(k) for k in ("cpu_percent", "stop_s", "mcap_mb_per_min"))
        lines.append(
            f"| {name} | {100 * a['late_fraction']:.2f} % | {a['period_p99_ms_worst_agent']:.2f} | "
            f"{r['agent_cpu_percent']['mean']:.1f} | {r['world']['cpu_percent']:.1f} | "
            f"{r['radio_latency']['p99_ms']:.1f} | {'-' if cpu is None else cpu} | {'-' if stop is None else stop} "
            f"| {'-' if mb is None else mb} | {_steal(r)} |"
        )
    return lines
