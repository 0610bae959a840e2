"""``operator up --agents N --scenario paper-2`` over real zenoh, on the lockstep clock:
the same processes and messages as in real time, the timeline and the verdict on the
world's simulated time, so that the machine's load slows the run but cannot fail it."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest

from uavswarm.core.constants import RHO_C
from uavswarm.core.formation import Formation, Shape, expected_spacing

from .conftest import logs_on_failure, up_scenario

pytestmark = pytest.mark.system

CASES = {
    # N: scenario flags (the paper's for N = 4; another radius, target, altitude and
    # line angle for N = 6). N = 3 and 5 fly in one process, through the same controller
    # and world (tests/test_closed_loop.py).
    4: [],
    6: ["--radius", "1.0", "--target", "-0.4", "0.5", "--altitude", "1.2", "--line-alpha", "1.2"],
}


def _flag(flags: list[str], name: str, default: float) -> float:
    return float(flags[flags.index(name) + 1]) if name in flags else default


@pytest.mark.parametrize("n", list(CASES), ids=[f"N{n}" for n in CASES])
def test_up_runs_paper_scenario_2(n: int, swarm_name: str, tmp_path: Path) -> None:
    flags = CASES[n]
    out = tmp_path / "run"
    proc = up_scenario("paper-2", n, swarm_name, out, "--clock", "lockstep", *flags)
    with logs_on_failure(proc, out):
        assert proc.returncode == 0, proc.stderr[-3000:]
        report = json.loads(proc.stdout)
        radius = _flag(flags, "--radius", 0.8)
        alphas = {
            "circle": 0.0,
            "line": _flag(flags, "--line-alpha", math.pi / 4),
            "sector": _flag(flags, "--sector-alpha", 3 * math.pi / 2),
        }
        assert [p["shape"] for p in report["phases"]] == ["circle", "line", "sector"]
        for phase in report["phases"]:
            f = Formation(shape=Shape(phase["shape"]), radius=radius, alpha=alphas[phase["shape"]])
            lam = expected_spacing(f, n)
            assert phase["agents"] == n
            assert phase["expected_spacing"] == pytest.approx(lam)
            assert phase["settle_time"] is not None and phase["settle_time"] <= 15.0, phase
            assert all(abs(d - lam) <= 0.05 * lam for d in phase["adjacent_distances"]), phase
            assert phase["min_distance"] > RHO_C
        if n == 4:
            lams = [p["expected_spacing"] for p in report["phases"]]
            assert lams == pytest.approx([1.131, 1.005, 0.726], abs=5e-4)
        assert report["min_distance"] > RHO_C
        assert report["passed"] is True
        # Every state rode with the tick after it was sent: none came late enough to be
        # superseded by its sender's next one (each lockstep reply carries its state).
        assert re.search(r"states relayed .*, 0 superseded", (out / "world.log").read_text())
        # The timeline ran on the world's time, and the verdict is in the log too.
        assert report["real_time_factor"] > 0.0
        assert "scenario paper-2: PASS" in proc.stderr and "x real time)" in proc.stderr
        assert f"all {n + 1} processes exited 0" in proc.stderr
        assert (out / "report.json").exists()
        check_recording_and_figures(out, n)


def check_recording_and_figures(out: Path, n: int) -> None:
    """``up --out`` writes run.rrd and flight.json.gz; ``report`` makes the four figures and their summary."""
    assert (out / "flight.json.gz").stat().st_size > 1000
    rr = pytest.importorskip("rerun", reason="the viz extra (rerun-sdk) is not installed")
    from .test_viz import EXPECTED, entities, verify

    verify(out / "run.rrd")
    found = entities(out / "run.rrd")
    assert found >= EXPECTED
    assert {f"/plots/phase/{i}" for i in range(1, n + 1)} <= found
    assert len([e for e in found if e.startswith("/plots/pairwise/") and "-" in e]) == n * (n - 1) // 2
    del rr
    from uavswarm.record.figures import FIGURES, make_figures
    from uavswarm.record.flightlog import FlightLog

    figs = make_figures(FlightLog.load(out / "flight.json.gz"), out / "figures")
    assert [p.name for p in figs.paths] == list(FIGURES)
    assert all(p.stat().st_size > 10_000 for p in figs.paths)
    assert figs.series["fig6-8-trajectories.png"] == 3 * n  # every vehicle in each of the 3 phases
    assert figs.series["fig7-adjacent.png"] == n  # the circle's N pairs (line and sector N - 1)
    assert figs.series["fig9-pairwise.png"] == n * (n - 1) // 2
    summary = (out / "figures" / "summary.md").read_text()
    assert summary.count("| circle |") == 1 and "![fig7-adjacent]" in summary
