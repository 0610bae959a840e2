"""``operator up --law splay``: a law from outside (examples/splay-law, installed by the
Makefile under the entry point uavswarm.laws) flown by the agent processes through
scenario 2, on the lockstep clock.  The circle is the splay state the law's paper
promises; line and sector are what a law without a fixed node gives (docs/extending.md)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from uavswarm.core.constants import RHO_C

from .conftest import logs_on_failure, up_scenario

pytestmark = pytest.mark.system

R = 0.8
N = 4


def test_splay_law_flies_scenario_2(swarm_name: str, tmp_path: Path) -> None:
    # By its entry-point name, as a user of the installed package names it; a module
    # path (package.module:Name) goes through the same loader (agent/lawspec.py), tested
    # in tests/test_plugin_laws.py.
    out = tmp_path / "run"
    # The paper's formations, each held 15 s (the splay circle settles in about 7 s).
    flags = ("--clock", "lockstep", "--start", "5", "--hold", "15", "--law", "splay")
    proc = up_scenario("paper-2", N, swarm_name, out, *flags)
    with logs_on_failure(proc, out):
        report = json.loads(proc.stdout)
        assert [p["shape"] for p in report["phases"]] == ["circle", "line", "sector"]
        circle, line, sector = report["phases"]
        # The splay state: evenly spaced at lambda = 2 R sin(pi / N), within 5 % in 15 s.
        lam = circle["expected_spacing"]
        assert lam == pytest.approx(2 * R * math.sin(math.pi / N))
        assert circle["settle_time"] is not None and circle["settle_time"] <= 15.0, circle
        assert all(abs(d - lam) <= 0.05 * lam for d in circle["adjacent_distances"]), circle
        # The sector (all robots within range): evenly spaced at the angle alpha / N of N
        # phases 2 pi / N apart, 2 R sin(alpha / (2 N)), not the paper's alpha / (N + 1).
        even = 2 * R * math.sin(3 * math.pi / 2 / (2 * N))
        assert all(abs(d - even) <= 0.05 * even for d in sector["adjacent_distances"]), sector
        assert sector["max_spacing_error"] > 0.15
        # The line is 2 pi R (N - 1) / N = 3.8 m long, its ends out of the radio's 2 m:
        # the coupling is not all-to-all and the spacing is not even.
        assert line["max_spacing_error"] > 0.05, line
        assert not report["passed"] and proc.returncode == 1, proc.stderr[-3000:]
        for phase in report["phases"]:
            assert phase["agents"] == N
            assert phase["min_distance"] > RHO_C
        logs = "".join(p.read_text() for p in sorted(out.glob("agent*.log")))
        assert logs.count("law splay") == N, logs[-2000:]
