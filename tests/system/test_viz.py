"""The live rerun view, recordings of runs, and the paper's figures from them."""

from __future__ import annotations

import signal
import subprocess
import sys
import urllib.request
from collections.abc import Callable
from pathlib import Path

import pytest

from uavswarm.operator.launcher import free_port

from .conftest import BIN, RunningSwarm, operator_cli, wait_for

pytestmark = pytest.mark.system

rr = pytest.importorskip("rerun", reason="the viz extra (rerun-sdk) is not installed")

EXPECTED = {
    "/world/vehicles",
    "/world/trails",
    "/world/references",
    "/world/links",
    "/world/target",
    "/world/formation",
    "/events",
    "/plots/adjacent/lambda",
    "/plots/pairwise/rho_c",
}


def entities(path: Path) -> set[str]:
    schema = rr.chunk.RrdReader(str(path)).store().schema()
    return {c.entity_path for c in schema.component_columns()}


def verify(path: Path) -> None:
    out = subprocess.run(
        [str(BIN / "rerun"), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "verified without error" in out.stdout + out.stderr


def test_watch_serves_the_web_viewer_and_records(
    start_swarm: Callable[..., RunningSwarm], swarm_name: str, tmp_path: Path
) -> None:
    swarm = start_swarm(3, swarm_name)
    rrd = tmp_path / "watch.rrd"
    web, grpc = free_port(), free_port()
    log = (tmp_path / "watch.log").open("w")
    watch = subprocess.Popen(
        [
            str(BIN / "operator"),
            "watch",
            "--swarm",
            swarm_name,
            "--serve-web",
            "--web-port",
            str(web),
            "--grpc-port",
            str(grpc),
            "--save",
            str(rrd),
            "--duration",
            "120",
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
    )
    try:

        def answers() -> bool:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=2) as r:
                    return bool(r.status == 200)
            except OSError:
                return False

        wait_for(answers, 30.0, "the web viewer answers HTTP 200 on localhost")
        # The viewer answers before the watch subscribes to the commands: a command put
        # in between would never reach its /events.
        wait_for(
            lambda: "watching swarm" in (tmp_path / "watch.log").read_text(),
            30.0,
            "the watch subscribed to the swarm",
        )
        out = operator_cli("set-formation", "circle", "--swarm", swarm_name)
        assert out.returncode == 0, out.stderr
        swarm.wait(
            lambda o: (
                len(o.live_states()) == 3
                and all(s.mode.value == "in_formation" for s in o.live_states().values())
            ),
            30.0,
            "in formation",
        )
        # Ctrl-C ends the watch before its --duration: it closes the recording and exits 0.
        watch.send_signal(signal.SIGINT)
        assert watch.wait(timeout=60) == 0
    finally:
        if watch.poll() is None:
            watch.kill()
            watch.wait()
        log.close()
        if sys.exc_info()[0] is not None:
            print((tmp_path / "watch.log").read_text()[-3000:])
    verify(rrd)
    assert entities(rrd) >= EXPECTED
