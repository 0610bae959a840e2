"""operator bench's document (docs/performance.md), rendered from synthetic results (no
processes)."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

from uavswarm.common.diagnostics import Diagnostics
from uavswarm.lab import bench, benchcollect, benchdoc, procstat

from .benchsamples import realtime_result


def test_document_names_the_largest_n_held_and_the_failures(tmp_path: Path) -> None:
    doc: dict[str, Any] = {
        "machine": procstat.machine(),
        "options": {"measure": 15.0, "traffic": 2.0, "agent_step": "compiled"},
        "wall_s": 300.0,
        "realtime": [
            realtime_result(4, 0.0, True),
            realtime_result(16, 0.005, True),
            # Its ticks on time by the agents' clocks, but the world at 0.58x real time.
            realtime_result(24, 0.004, True, pace=0.58),
            realtime_result(32, 0.2, True),
            {"agents": 64, "error": "the swarm of 64 did not come up"},
            realtime_result(16, 0.02, True)
            | {"radio_delivery": "period", "rt_priority": 20, "cpu_steal_percent": 31.5}
            | {"core_probe_ms": [35.5, 70.0]},
        ],
        "simulator": [
            {"agents": 4, "engine": "compiled", "simulated_s": 20.0, "wall_s": 0.004, "x_real_time": 5000.0}
            | {"jit_s": 0.41},
            {"agents": 4, "runs": 50, "simulated_s": 20.0, "wall_s": 1.0, "x_real_time": 1000.0}
            | {"cpu_steal_percent": 2.5, "jit_s": 0.3, "x_real_time_runs": [1100.0, 800.0, 1000.0]}
            | {"core_probe_ms_runs": [[95.0, 97.0], [180.5, 96.0], [97.2, 99.0]]},
        ],
        "lockstep": {
            "agents": 4,
            "core_probe_ms": [96.5, 180.0],
            "wall_s": 20.0,
            "simulated_s": 100.0,
            "x_real_time": 5.0,
            "formed": True,
            "formed_after_simulated_s": 6.4,
            "cpu_ms_per_tick": {"world": 1.0, "agent_mean": 0.5, "all": 3.0},
            "wall_ms_per_tick": 2.0,
            "floor": {"agents": 4, "relay": {"cpu_percent": 40.0}, "x_real_time": 12.5}
            | {"agent_cpu_percent": {"mean": 20.0, "max": 21.0}},
        },
        "lockstep_scale": [
            {"agents": 32, "wall_s": 20.0, "simulated_s": 10.0, "x_real_time": 0.5, "formed": False}
            | {"formed_after_simulated_s": None, "wall_ms_per_tick": 20.0, "cpu_steal_percent": 1.0}
            | {"cpu_ms_per_tick": {"world": 4.0, "agent_mean": 1.0, "all": 36.0}},
            {"agents": 64, "error": "the swarm of 64 did not come up"},
        ],
        "startup": [
            {"agents": 64, "topology": "peer", "all_alive_s": 9.5, "all_hovering_s": 14.2}
            | {"agent_cpu_s": 0.36, "world_cpu_s": 2.1, "cpu_steal_percent": 0.0},
            {"agents": 64, "topology": "client", "error": "60 of 64 agents seen alive"},
        ],
        "paced": [
            {"agents": 32, "real_time_factor": 1.0, "all_alive_s": 8.4, "all_airborne_s": 9.3}
            | {"all_hovering_s": 17.4, "formed": True, "formed_after_wall_s": 86.4}
            | {"formed_after_simulated_s": 39.5, "x_real_time": 0.452, "closest_approach_m": 0.439}
            | {"cpu_steal_percent": 0.0, "exit_codes_ok": True, "topology": "mesh"},
            {"agents": 64, "real_time_factor": 1.0, "all_alive_s": 24.2, "all_airborne_s": 26.1}
            | {"all_hovering_s": 44.6, "formed": False, "formed_after_wall_s": None}
            | {"formed_after_simulated_s": None, "x_real_time": 0.069, "closest_approach_m": 0.43}
            | {"cpu_steal_percent": 15.2, "exit_codes_ok": False, "topology": "router"},
            {"agents": 128, "error": "all alive not reached within 60 s"},
        ],
        "course": [
            {"agents": 64, "clock": "realtime", "all_alive_s": 22.6, "all_airborne_s": 27.0}
            | {"all_hovering_s": 41.4, "formed": True, "formed_after_wall_s": 329.9}
            | {"formed_after_simulated_s": 79.8, "x_real_time": 0.242, "closest_approach_m": 0.392}
            | {"cpu_steal_percent": 0.0, "exit_codes_ok": True}
            | {
                "controls": {"fresh_fraction": 0.4627, "late_fraction": 0.537, "stale_fraction": 0.0004}
                | {"waits": 3186, "waited_s": 161.93, "gave_up": 18}
            },
        ],
    }
    assert benchdoc.largest_held(doc["realtime"]) == 16
    assert [benchdoc.held(r) for r in doc["realtime"]] == [True, True, False, False, False, False]
    text = benchdoc.render(doc)
    assert (
        "Largest N measured in real time (the world at 0.99x real time or more, late ticks <= 1 % "
        "in every agent, the circle formed): 16 (by configuration: default 16, tuned none)."
    ) in text
    assert "N = 64 (default) did not run: the swarm of 64 did not come up." in text
    assert "The agents' control step: compiled (agent/native.py)." in text
    assert f"Every process's interpreter: {os.path.realpath(sys.executable)}." in text
    recorded_before = {k: v for k, v in doc["machine"].items() if k != "interpreter"}
    assert "interpreter:" not in benchdoc.render(doc | {"machine": recorded_before})
    period_row = next(
        line for line in text.splitlines() if line.startswith("| 16 | period radio, FIFO 20 | 10.00")
    )
    assert "| 2.00 % / 2.00 % |" in period_row and period_row.endswith("| 35.5 / 70 | 31.5 % |")
    # RSS per agent and the world's, then PSS per agent and the swarm's (16 x 21 + 120).
    assert "| 52 | 50 | 21 | 456 | 12.0 |" in period_row
    # A run recorded by a bench that timed a circle formed within the window at its end: a bound.
    before = {k: v for k, v in doc["realtime"][0].items() if k != "converge_timed"}
    page = benchdoc.render(doc | {"realtime": [before]})
    row = next(line for line in page.splitlines() if line.startswith("| 4 |"))
    assert "| <= 12.0 |" in row
    assert "**5.0x real time**" in text
    assert "Just before it each core ran 10^6 Python additions in 96.5 / 180 ms" in text
    assert "waits for every reply (100 us of work each) before the next tick: **12.5x real time**" in text
    assert "| 32 | 0.5 | no | 20.0 | 4.0 / 1.0 / 36.0 | 1 % |" in text
    assert "| 64 | failed: the swarm of 64 did not come up | | | | |" in text
    assert "| 64 | peer | 9.5 | 14.2 | 0.36 / 2.1 | 0 % |" in text
    assert "| 64 | client | failed: 60 of 64 agents seen alive | | | |" in text
    assert "| 32 | 8.4 | 9.3 | 17.4 | 39.5 / 86.4 | 0.452 | 0.439 | 0 % |" in text
    assert "| 64 | 24.2 | 26.1 | 44.6 | no | 0.069 | 0.43 | 15.2 % |" in text
    assert "| 128 | failed: all alive not reached within 60 s | | | | | | |" in text
    paced = text.index("## The lockstep clock paced at real time")
    assert (
        "At N = 64 every process a client of a router of the run's own, as `operator up` runs them;"
        " at N = 32 a peer of the full mesh." in text[paced:]
    )
    course = text.index("## Real time at the defaults, from the start to the circle")
    assert "| 64 | 22.6 | 27.0 | 41.4 | 79.8 / 329.9 | 0.242 | 0.392 | 0 % |" in text[course:]
    assert (
        "- N = 64, the vehicle-periods after the command: 46.3 % flown on a control that answered"
        " the period's first measurement, 53.7 % on one a period older, 0.04 % on older ones;"
        " the world waited 3186 times for answers (161.93 s), 18 of them to the bound." in text[course:]
    )
    assert "| 4 | 1 | 20 | 0.00 | 5000.0 | 0.41 | - | - |" in text
    assert "| 4 | 50 | 20 | 1.00 | 1000.0 (800.0-1100.0) | 0.30 | 95-180.5 | 2.5 % |" in text
    assert "Each row is the median of 3 runs, each in a process of its own" in text
    assert "numpy engine" not in text  # no baseline given
    assert "| 1000 (2.00) |" in text
    md, js = bench.write_document(doc, tmp_path / "docs")
    assert (md, js) == (tmp_path / "docs" / "performance.md", tmp_path / "docs" / "performance.json")
    assert md.read_text() == text
    assert js.read_text() == json.dumps(doc, indent=2) + "\n"  # the JSON beside it
    # The recorded baseline beside it, when the folder has one.
    baseline = {
        "machine": {"cpu": "a CPU", "cores": 2},
        "simulator": [
            {"agents": 4, "runs": 1, "simulated_s": 20.0}
            | {"numpy": {"x_real_time": 25.0, "cpu_steal_percent": 0.0}, "compiled": {"x_real_time": 1250.0}}
        ],
    }
    (tmp_path / "docs" / "performance-baseline.json").write_text(json.dumps(baseline))
    md, _ = bench.write_document(doc, tmp_path / "docs")
    text = md.read_text()
    assert "numpy engine" in text and "since deleted" in text and "(2 cores, a CPU)" in text
    assert "| 4 | 1 | 20 | 25.0 | 1250.0 | 50x | 0 % |" in text


def test_the_checked_in_page_renders_from_its_json() -> None:
    """docs/performance.md is what ``make bench`` would write from docs/performance.json and the
    recorded baseline beside it: regenerable, nothing edited by hand."""
    docs = Path(__file__).resolve().parent.parent / "docs"
    assert bench.render_document(docs) == (docs / "performance.md").read_text()
    assert all(
        s.get("engine", "compiled") == "compiled"
        for s in json.loads((docs / "performance.json").read_text())["simulator"]
    )


def test_the_real_time_rows_say_what_the_outside_peer_heard_and_the_topology() -> None:
    """A run through a router shows the states heard outside and the router's CPU, and the
    page says which N ran through one; a run recorded before either shows dashes and
    counts as the mesh it ran in."""
    routed = realtime_result(32, 0.004, True) | {"topology": "router", "router_cpu_percent": 9.46}
    routed |= {"states_heard_outside_hz": {"min": 95.3, "median": 99.1}}
    tuned = routed | {"radio_delivery": "period", "rt_priority": 20}
    text = "\n".join(benchdoc._realtime([realtime_result(16, 0.0, True), routed, tuned], 15.0))
    rows = {line.split(" | ")[0]: line for line in text.splitlines() if line.startswith(("| 16 |", "| 32 |"))}
    assert "| 1.000 | 95.3 / 99.1 | 8.0 / 9.0 | 20.0 | 9.5 | 52 |" in rows["| 32"]  # each N said once, below
    assert "| 1.000 | - | 8.0 / 9.0 | 20.0 | - | 52 |" in rows["| 16"]
    assert (
        "At N = 32 every process a client of a router of the run's own, as `operator up` runs them;"
        " at N = 16 a peer of the full mesh." in text
    )


def test_document_sets_the_recorded_run_beside_the_one_alone() -> None:
    alone = realtime_result(16, 0.002, True)
    recorded = realtime_result(16, 0.0025, True) | {
        "beside": {"cpu_percent": 21.5, "stop_s": 0.4, "mcap_mb_per_min": 19.2, "exit_code": 0}
    }
    doc: dict[str, Any] = {
        "machine": procstat.machine(),
        "options": {"measure": 15.0, "traffic": 2.0},
        "wall_s": 100.0,
        "realtime": [realtime_result(4, 0.0, True), alone],
        "simulator": [],
        "lockstep": None,
        "recording": recorded,
    }
    lines = benchdoc.render(doc).splitlines()
    assert "## Recording a live swarm (`operator record --mcap`)" in lines
    rows = [line for line in lines if line.startswith(("| alone |", "| recorded |"))]
    assert rows[0].startswith("| alone | 0.20 % |") and rows[0].endswith("| - | - | - | - |")
    assert rows[1].startswith("| recorded | 0.25 % |") and "| 21.5 | 0.4 | 19.2 |" in rows[1]
    failed = benchdoc.render(doc | {"recording": {"agents": 16, "error": "no circle"}})
    assert "Did not run: no circle." in failed


def test_cost_model_per_part_median_over_agents_and_its_table() -> None:
    def d(i: int, control: float) -> Diagnostics:
        return Diagnostics("agent", i, (), cost=(("receive", 1e-5), ("control", control)))

    windows = {1: [d(1, 1e-4), d(1, 3e-4), d(1, 2e-4)], 2: [d(2, 4e-4)], 3: [d(3, 5e-4)]}
    summary = benchcollect.cost_summary(windows)
    assert summary == {"receive": 10.0, "control": 400.0}  # medians 200, 400, 500 -> 400
    r = realtime_result(16, 0.0, True) | {
        "cost_us": {"agent": summary | {"encode": 5.0, "put": 35.0}, "world": {"physics": 300.0}}
    }

    def row(r: dict[str, Any]) -> str:
        doc = {
            "machine": procstat.machine(),
            "options": {"measure": 15.0, "traffic": 2.0},
            "wall_s": 1.0,
            "realtime": [r],
            "simulator": [],
            "lockstep": None,
        }
        lines = benchdoc.render(doc).splitlines()
        return next(line for line in lines if line.startswith("| 16 | default | 10 / 400 / 5 / 35 |"))

    # At real time: 100 ticks and periods a second (16 agents x 15 s x 100 Hz).
    r["agent_ticks"] |= {"ticks": 24_000, "agents_reporting": 16}
    r["world"] |= {"real_time_factor": 1.0}
    assert "| 4.5 % | 8.0 % | 300 / 0 / 0 / 0 / 0 | 3.0 % | 20.0 % |" in row(r)
    # A world at 0.4x real time, whose agents tick at 40 Hz: the parts at the rates they ran.
    r["agent_ticks"] |= {"ticks": 9_600}
    r["world"] |= {"real_time_factor": 0.4}
    assert "| 1.8 % | 8.0 % | 300 / 0 / 0 / 0 / 0 | 1.2 % | 20.0 % |" in row(r)


def test_document_sets_the_runtime_against_its_skeleton() -> None:
    skeleton = {
        "agents": 16,
        "relay": {"cpu_percent": 10.0, "ticks": 1500, "late_ticks": 3},
        "late_fraction": 0.002,
        "agent_cpu_percent": {"mean": 2.0, "max": 2.5},
    }
    doc: dict[str, Any] = {
        "machine": procstat.machine(),
        "options": {"measure": 15.0, "traffic": 2.0},
        "wall_s": 1.0,
        "realtime": [realtime_result(16, 0.004, True)],
        "simulator": [],
        "lockstep": None,
        "floor": {
            "idle": {"cpu_percent": 0.12},
            "skeleton": [
                skeleton,
                skeleton | {"agents": 32, "topology": "router", "router_cpu_percent": 12.5},
                {
                    "agents": 64,
                    "topology": "router",
                    "relay": {"error": "x"},
                    "error": "40 of 64 agents alive",
                },
            ],
        },
    }
    text = benchdoc.render(doc)
    assert "One zenoh process with nothing to do: 0.12 % of a core." in text
    # The runtime: 8 % per agent, world 20 % (realtime_result); the skeleton 2 % and 10 %.
    # A skeleton recorded without its topology ran in the mesh, and had no router.
    assert "| 16 | mesh | 0.20 % | 10.0 | - | 2.00 / 2.50 | 0.40 % | 20.0 | 8.0 | 4.0 | 2.0 |" in text
    assert "| 32 | router | 0.20 % | 10.0 | 12.5 | 2.00 / 2.50 | not measured |" in text
    assert "| 64 | router | did not run: 40 of 64 agents alive |" in text


def test_a_run_at_another_scheduling_than_the_default_says_so() -> None:
    """The agents' ``--scheduling`` of a run shows in its configuration when it is not the
    default of its time; a run recorded before the flag was ran at the normal policy, then
    the only one, and counts as the defaults."""
    recorded = {"radio_delivery": "period", "default_radio_delivery": "period"}
    recorded |= {"agent_scheduling": "batch", "default_agent_scheduling": "batch"}
    batch = realtime_result(32, 0.0, True) | recorded
    normal = batch | {"agent_scheduling": "normal"}
    assert not benchdoc.tuned(batch)
    assert benchdoc.tuned(normal)
    assert not benchdoc.tuned(realtime_result(32, 0.0, True))
    text = "\n".join(benchdoc._realtime([batch, normal], 15.0))
    configurations = [line.split(" | ")[1] for line in text.splitlines() if line.startswith("| 32 |")]
    assert configurations == ["default", "period radio, normal scheduling"]


def test_each_swarm_started_by_hand_has_a_row_and_one_not_run_says_why() -> None:
    by_hand = {
        "agents": 32,
        "hover_after_s": 8.1,
        "circle_after_s": 26.4,
        "cpu_steal_percent": 0.0,
        "states_heard_outside_hz": {"min": 99.4, "median": 99.7},
        "agent_ticks": {"late_fraction": 0.00113, "late_fraction_worst_agent": 0.00388},
        "radio_latency": {"p99_ms": 17.953},
        "world": {"real_time_factor": 0.993},
        "clients_of_the_router": 33,
        "status_alive": 32,
        "exit_codes": {"router": 0, "world": 0, "agent-1": 0},
    }
    doc: dict[str, Any] = {
        "machine": procstat.machine(),
        "options": {"measure": 15.0, "traffic": 2.0},
        "wall_s": 60.0,
        "realtime": [],
        "simulator": [],
        "lockstep": None,
        "by_hand": [
            by_hand,
            by_hand
            | {"agents": 16, "circle_after_s": None, "clients_of_the_router": 15, "status_alive": 16}
            | {"exit_codes": {"router": 0, "world": -9}, "status_held": False},
            {"agents": 64, "error": "something listens on 127.0.0.1:7447 already"},
        ],
    }
    text = benchdoc.render(doc)
    section = text[text.index("## Started by hand") :]
    rows = [line for line in section.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert rows == [
        "| 32 | 8.1 | 0.993x | 0.11 / 0.39 % | 99.4 / 99.7 | 18.0 | 26.4 | 33 of 33 | 32 agents | yes"
        " | 0 % |",
        "| 16 | 8.1 | 0.993x | 0.11 / 0.39 % | 99.4 / 99.7 | 18.0 | no | 15 of 17"
        " | 16 agents, real time not held | no | 0 % |",
        "| 64 | not run: something listens on 127.0.0.1:7447 already | | | | | | | | | |",
    ]
    assert "## Started by hand" not in benchdoc.render(doc | {"by_hand": []})
    del doc["by_hand"]  # a run recorded before the section
    assert "## Started by hand" not in benchdoc.render(doc)
