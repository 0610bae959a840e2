"""docs/performance.md's sections on the lockstep clock (its speed, its floor, at larger N)
and on start-up by zenoh topology, from ``operator bench``'s JSON (lab/benchdoc.py renders
the rest)."""

from __future__ import annotations

from typing import Any


def steal(r: dict[str, Any]) -> str:
    """CPU steal of a run, as the tables show it."""
    value = r.get("cpu_steal_percent")
    return "-" if value is None else f"{value:g} %"


def lockstep_section(ls: dict[str, Any], cores: int) -> list[str]:
    """The lockstep clock's speed and CPU per tick."""
    return [
        "",
        "## The lockstep clock (`operator up --clock lockstep`)",
        "",
        f"N = {ls['agents']} agent processes and the world: {ls['simulated_s']:g} s simulated in"
        f" {ls['wall_s']:g} s of wall clock after the command, **{ls['x_real_time']}x real time**;"
        f" circle formed: {'yes, after ' + str(ls['formed_after_simulated_s']) + ' s simulated' if ls['formed'] else 'no'}.",
        f"CPU steal during the run: {steal(ls)}. "
        + _probe(ls)
        + f"Per 10 ms tick: {ls['wall_ms_per_tick']} ms of wall clock; CPU {ls['cpu_ms_per_tick']['world']} ms in the world,"
        f" {ls['cpu_ms_per_tick']['agent_mean']} ms per agent, {ls['cpu_ms_per_tick']['all']} ms in all"
        f" (the tick's critical path is world -> agents -> world, the cores are {cores}).",
        *_lockstep_floor(ls.get("floor")),
    ]


def cores(r: dict[str, Any]) -> str:
    """A run's probe of each core's speed before it (ms per core), as the pages show it."""
    probe = r.get("core_probe_ms")
    return "-" if not probe else " / ".join(f"{v:g}" for v in probe)


def _probe(ls: dict[str, Any]) -> str:
    """The probe of each core's speed taken before the run, where the run has one."""
    if "core_probe_ms" not in ls:
        return ""
    return f"Just before it each core ran 10^6 Python additions in {cores(ls)} ms (lab/procstat.py `core_probe`). "


def lockstep_scale_section(runs: list[dict[str, Any]]) -> list[str]:
    """The lockstep clock at larger N: x real time and CPU per tick."""
    lines = [
        "",
        "At larger N, each run as the one above (the circle of lambda = 1 m, 20 s of wall clock"
        " after the command):",
        "",
        "| N | x real time | circle formed (simulated s) | wall per tick (ms) | CPU per tick: world / agent / all (ms) | steal |",
        "|---|---|---|---|---|---|",
    ]
    for ls in runs:
        if "error" in ls:
            lines.append(f"| {ls['agents']} | failed: {ls['error']} | | | | |")
            continue
        cpu = ls["cpu_ms_per_tick"]
        formed = f"yes, {ls['formed_after_simulated_s']}" if ls["formed"] else "no"
        lines.append(
            f"| {ls['agents']} | {ls['x_real_time']} | {formed} | {ls['wall_ms_per_tick']} "
            f"| {cpu['world']} / {cpu['agent_mean']} / {cpu['all']} | {steal(ls)} |"
        )
    return lines


def paced_section(runs: list[dict[str, Any]]) -> list[str]:
    """The lockstep clock paced at real time."""
    return _course_section(
        "The lockstep clock paced at real time (`--clock lockstep --real-time-factor 1`)",
        "The world opens a tick no sooner than a period after the last was due, and as soon as"
        " the slowest agent has answered when that is later (lab/benchpaced.py `paced_run`):"
        " real time where the machine allows it, slower where it does not. From the start of the"
        " processes: every process alive, every vehicle airborne, every agent hovering [s, wall];"
        " then the circle of lambda = 1 m (a wait of at most 120 s of wall clock), the pace"
        " (simulated over wall seconds after the command) and the closest approach of two"
        " flying vehicles over the run (rho_c = 0.16 m).",
        runs,
    )


def course_section(runs: list[dict[str, Any]]) -> list[str]:
    """The real-time clock at the defaults, from the start to the circle."""
    return _course_section(
        "Real time at the defaults, from the start to the circle",
        "Every process at its defaults, as `operator up --agents N` starts them"
        " (lab/benchpaced.py `paced_run`, `realtime`): where the machine cannot keep the world at"
        " real time, the world falls behind and the agents follow its time, each tick on the"
        " newest measurement, and the world waits (bounded) for the answers to the measurement"
        " before each period it flies (docs/faults.md). The same figures as the paced runs above,"
        " the circle waited for up to 600 s of wall clock.",
        runs,
    ) + _controls_lines(runs)


def _controls_lines(runs: list[dict[str, Any]]) -> list[str]:
    """The controls the world flew after the command (``controls_summary``), where the runs have them."""
    lines = []
    for r in runs:
        c = r.get("controls")
        if not c or "late_fraction" not in c:
            continue
        lines.append(
            f"- N = {r['agents']}, the vehicle-periods after the command: {100 * c['fresh_fraction']:.1f} %"
            f" flown on a control that answered the period's first measurement,"
            f" {100 * c['late_fraction']:.1f} % on one a period older, {100 * c['stale_fraction']:.2f} %"
            f" on older ones; the world waited {c['waits']} times for answers ({c['waited_s']} s),"
            f" {c['gave_up']} of them to the bound."
        )
    return ["", *lines] if lines else []


def topology_note(runs: list[dict[str, Any]]) -> str:
    """Which runs had every process a client of a router (``operator up``'s topology from
    32 agents), when the runs say."""
    routed = list(dict.fromkeys(str(r["agents"]) for r in runs if r.get("topology") == "router"))
    meshed = list(dict.fromkeys(str(r["agents"]) for r in runs if r.get("topology") == "mesh"))
    if not routed:
        return " Every process a peer of the full mesh." if meshed else ""
    through = f" At N = {', '.join(routed)} every process a client of a router of the run's own, as `operator up` runs them"
    return through + (f"; at N = {', '.join(meshed)} a peer of the full mesh." if meshed else ".")


def _course_section(title: str, text: str, runs: list[dict[str, Any]]) -> list[str]:
    """A section of runs from the start to the circle: ``title``, ``text`` with the runs'
    topology, one row per run."""
    lines = [
        "",
        f"## {title}",
        "",
        text + topology_note(runs),
        "",
        "| N | all alive (s) | all airborne (s) | all hovering (s) | circle formed: simulated / wall (s) "
        "| x real time | closest approach (m) | steal |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        if "error" in r:
            lines.append(f"| {r['agents']} | failed: {r['error']} | | | | | | |")
            continue
        formed = f"{r['formed_after_simulated_s']} / {r['formed_after_wall_s']}" if r["formed"] else "no"
        closest = "-" if r["closest_approach_m"] is None else r["closest_approach_m"]
        lines.append(
            f"| {r['agents']} | {r['all_alive_s']} | {r['all_airborne_s']} | {r['all_hovering_s']} "
            f"| {formed} | {r['x_real_time']} | {closest} | {steal(r)} |"
        )
    return lines


WORLD_ROUTER = (
    " world-router: the world's own session is the router, every agent its client, started"
    " once the world listens (the observer too: its opening counts)."
)
"""The start-up section's words on ``world-router``, said when a run of it is on the page."""


def startup_section(runs: list[dict[str, Any]]) -> list[str]:
    """Start-up by zenoh topology."""
    world_router = WORLD_ROUTER if any(r.get("topology") == "world-router" for r in runs) else ""
    lines = [
        "",
        "## Start-up by zenoh topology",
        "",
        "The world and N agent processes started at once (lab/benchstartup.py): seconds until an"
        " observer, whose session is opened as the swarm's, sees every process alive (their"
        " liveliness tokens), and until every agent hovers (take-off included). peer: a full peer"
        " mesh, multicast scouting on the loopback interface (the default); peer-router: peers that"
        " find each other through a router (`uav-router`, multicast off), then talk directly;"
        " client: every process a client of the router, which routes every message."
        + world_router
        + " CPU at start-up: the CPU time the median agent process and the world had used when"
        " all were alive (interpreter, imports, the zenoh session, the controller's design,"
        " discovery).",
        "",
        "| N | topology | all alive (s) | all hovering (s) | CPU at start-up, agent / world (s) | steal |",
        "|---|---|---|---|---|---|",
    ]
    for r in runs:
        if "error" in r:
            lines.append(f"| {r['agents']} | {r['topology']} | failed: {r['error']} | | | |")
            continue
        hover = "-" if r["all_hovering_s"] is None else r["all_hovering_s"]
        cpu = "-" if r.get("agent_cpu_s") is None else f"{r['agent_cpu_s']} / {r.get('world_cpu_s', '-')}"
        lines.append(
            f"| {r['agents']} | {r['topology']} | {r['all_alive_s']} | {hover} | {cpu} | {steal(r)} |"
        )
    return lines


def _lockstep_floor(floor: dict[str, Any] | None) -> list[str]:
    """The skeleton in lockstep beside the lockstep run: the floor of its x real time."""
    if not floor:
        return []
    if "error" in floor:
        return ["", f"The floor in lockstep was not measured: {floor['error']}."]
    return [
        "",
        f"The floor in lockstep, in the same run: the skeleton's relay (lab/skeleton.py `--lockstep`)"
        f" puts a 300-byte message to each of its {floor['agents']} agent processes and waits for"
        f" every reply (100 us of work each) before the next tick: **{floor['x_real_time']}x real time**"
        f" (relay CPU {floor['relay']['cpu_percent']} %, each agent"
        f" {floor['agent_cpu_percent']['mean']} %).",
    ]
