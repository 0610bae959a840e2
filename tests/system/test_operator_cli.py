"""The operator CLI against a live swarm of four agent processes."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import threading
from collections.abc import Callable
from pathlib import Path

import pytest
import zenoh

from uavswarm.common.keys import Keys
from uavswarm.common.session import NetworkOptions, open_session
from uavswarm.core.formation import Formation, Shape
from uavswarm.core.metrics import spacing
from uavswarm.core.types import AgentMode, VehicleStatus
from uavswarm.operator.observer import SwarmObserver

from .conftest import BIN, RunningSwarm, operator_cli, running_with, sim_time

pytestmark = pytest.mark.system


def spaced(formation: Formation, n: int, tol: float = 0.05) -> Callable[[SwarmObserver], bool]:
    def check(o: SwarmObserver) -> bool:
        if o.truth is None:
            return False
        flying = [v.pos for v in o.truth.truth.vehicles if v.status is VehicleStatus.FLYING]
        return len(flying) == n and spacing(formation, [(p[0], p[1]) for p in flying]).max_error <= tol

    return check


def held(check: Callable[[SwarmObserver], bool], seconds: float = 1.0) -> Callable[[SwarmObserver], bool]:
    """``check`` true on every update for ``seconds`` of simulated time: a reconfiguration's
    transient can pass within tolerance for an instant (the line -> circle below does, at
    about 4 s)."""
    since: list[float | None] = [None]

    def held_check(o: SwarmObserver) -> bool:
        if not check(o):
            since[0] = None
            return False
        if since[0] is None:
            since[0] = sim_time(o)
        return sim_time(o) - since[0] >= seconds

    return held_check


def test_set_formation_status_and_stop(start_swarm: Callable[..., RunningSwarm], swarm_name: str) -> None:
    swarm = start_swarm(4, swarm_name)
    swarm.wait(
        lambda o: (
            len(o.live_states()) == 4 and all(s.mode is AgentMode.HOVERING for s in o.live_states().values())
        ),
        30.0,
        "four agents hovering",
    )

    # Exactly as the design card writes it, swarm flag after the subcommand.
    r = operator_cli("set-formation", "line", "--alpha", "0.785", "--swarm", swarm_name)
    assert r.returncode == 0, r.stderr
    assert "applied by 4/4 agents [1, 2, 3, 4]" in r.stdout
    epoch_line = int(r.stdout.split()[1].rstrip(":"))
    swarm.wait(spaced(Formation(shape=Shape.LINE, radius=0.8, alpha=0.785), 4), 20.0, "even line")

    # Swarm flag before the subcommand; negative numbers as values.
    r = operator_cli(
        "--swarm",
        swarm_name,
        "set-formation",
        "circle",
        "--radius",
        "0.7",
        "--target",
        "0.5",
        "-0.3",
        "--altitude",
        "1.0",
    )
    assert r.returncode == 0, r.stderr
    epoch_circle = int(r.stdout.split()[1].rstrip(":"))
    assert epoch_circle > epoch_line
    circle = Formation(shape=Shape.CIRCLE, radius=0.7, target=(0.5, -0.3), altitude=1.0)
    swarm.wait(held(spaced(circle, 4)), 20.0, "even circle about (0.5, -0.3), for 1 s")
    swarm.wait(
        lambda o: o.truth is not None and all(abs(v.pos[2] - 1.0) < 0.05 for v in o.truth.truth.vehicles),
        10.0,
        "altitude 1.0 m",
    )

    r = operator_cli("status", "--json", "--swarm", swarm_name)
    assert r.returncode == 0, r.stderr
    table = json.loads(r.stdout)
    assert table["alive"] == [1, 2, 3, 4] and table["world"] is True
    assert {a["mode"] for a in table["agents"]} == {"in_formation"}
    assert table["formation"]["shape"] == "circle" and table["formation"]["epoch"] == epoch_circle
    assert table["formation"]["lambda"] == pytest.approx(2 * 0.7 * math.sin(math.pi / 4), abs=1e-3)
    assert table["formation"]["max_spacing_error"] < 0.05
    for a in table["agents"]:
        assert sorted(a["neighbours"]) == sorted({1, 2, 3, 4} - {a["id"]})
    # How the swarm keeps time, from the diagnostics: on the lockstep clock, the world's
    # pace between its last two windows, every agent's ticks; no real time to judge.
    timing = table["timing"]
    assert (timing["clock"], timing["held"], timing["controls"]) == ("lockstep", None, None)
    assert timing["world"]["real_time_factor"] > 0.0
    assert timing["agents"]["agents_reporting"] == 4 and timing["agents"]["ticks"] > 0
    assert timing["radio"]["deliveries"] > 0

    # SIGTERM: every agent lands and exits 0 (checked by the fixture); the vehicles rest landed.
    for child in swarm.local.agent_children:
        child.process.terminate()
    for child in swarm.local.agent_children:
        assert child.process.wait(20.0) == 0
    swarm.wait(
        lambda o: (
            o.truth is not None
            and all(v.status is VehicleStatus.LANDED and v.pos[2] == 0.0 for v in o.truth.truth.vehicles)
        ),
        10.0,
        "all landed",
    )


def test_refused_formation_puts_nothing(swarm_name: str) -> None:
    seen: list[str] = []
    got = threading.Event()

    def on_sample(sample: zenoh.Sample) -> None:
        seen.append(str(sample.key_expr))
        got.set()

    with open_session(NetworkOptions(swarm=swarm_name)) as session:
        sub = session.declare_subscriber(Keys(swarm_name).all, on_sample)
        for args, needle in [
            (["sector", "--alpha", "-0.6"], "--alpha"),
            (["circle", "--radius", "0"], "--radius"),
            (["circle", "--radius", "nan"], "--radius"),
            (["line", "--alpha", "inf"], "--alpha"),
            (["circle", "--altitude", "50"], "--altitude"),
            (
                ["circle", "--altitude", "3", "--safe-altitude", "0.5", "2"],
                "--altitude must be in [0.5, 2.0] m",
            ),
            (["circle", "--safe-altitude", "2", "1"], "--safe-altitude"),
            (["hexagon"], "invalid choice"),
            (["line", "--radius", "100", "--target", "700", "0"], "references would reach 1014.16 m"),
        ]:
            r = operator_cli("set-formation", *args, "--swarm", swarm_name)
            assert r.returncode == 2, (args, r.stderr)
            assert needle in r.stderr.splitlines()[-1], r.stderr
        # A valid command with no swarm present: exit 1, nothing sent.
        r = operator_cli("set-formation", "circle", "--wait", "1", "--swarm", swarm_name)
        assert r.returncode == 1
        assert "no live agent" in r.stderr and "nothing was sent" in r.stderr
        assert not got.wait(0.5), seen
        sub.undeclare()


def test_agent_rejects_bad_flags() -> None:
    import subprocess

    from .conftest import BIN

    r = subprocess.run([str(BIN / "uav-agent"), "--id", "0"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "agent id must be >= 1" in r.stderr
    r = subprocess.run(
        [str(BIN / "uav-world"), "--agents", "2", "--physics-rate", "100"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "--physics-rate must be in [500, 20000] Hz" in r.stderr


def test_up_into_a_directory_it_cannot_write_starts_nothing(swarm_name: str, tmp_path: Path) -> None:
    """The run's directory is checked before any process starts (a process that cannot be
    started partway is tests/test_launcher.py's)."""
    out = tmp_path / "run"
    (out / "agent-2.log").mkdir(parents=True)  # agent 2's log cannot be written
    r = operator_cli("up", "--agents", "2", "--out", str(out), "--swarm", swarm_name)
    left = running_with(swarm_name)
    for pid in left:  # what the old code left behind, ended here rather than by the next test
        os.kill(pid, signal.SIGKILL)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr, r.stderr
    assert r.stderr.splitlines()[-1] == f"operator: error: --out {out}: agent-2.log is a directory", r.stderr
    assert left == [], f"still running after operator up exited: {left}"


def test_status_into_a_pipe_its_reader_closed_ends_quietly(swarm_name: str) -> None:
    """`operator status | head`: its reader gone, the command ends as a shell's do (128 +
    SIGPIPE), with no traceback."""
    read, write = os.pipe()
    os.close(read)
    try:
        r = subprocess.run(
            [str(BIN / "operator"), "--swarm", swarm_name, "status", "--wait", "0.5"],
            stdout=write, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True, timeout=60,
        )  # fmt: skip
    finally:
        os.close(write)
    assert r.returncode == 141, r.stderr
    assert "Traceback" not in r.stderr, r.stderr
