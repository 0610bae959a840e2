"""``operator record`` beside ``operator up --scenario paper-1 --out``: one lockstep flight of
four agents in three MCAP files (the live recording until Ctrl-C, a second one of a few
seconds by ``--duration``, the run's flight.mcap), each checked as ``mcap doctor`` does and
read back with mcap-ros2-support and rosbags against what the flight really was."""

from __future__ import annotations

import json
import signal
import subprocess
import threading
from pathlib import Path

import pytest

from uavswarm.common.keys import Keys
from uavswarm.common.session import NetworkOptions, open_session
from uavswarm.core.types import AgentState, Truth
from uavswarm.operator.observer import SwarmObserver
from uavswarm.record.flightlog import FlightLog
from uavswarm.record.mcap import nanoseconds

from .conftest import BIN, logs_on_failure, up_scenario, wait_for

pytestmark = pytest.mark.system

pytest.importorskip("mcap_ros2", reason="the dev extra's MCAP readers are not installed")

from ..mcapcheck import doctor, mcap_ros2_messages, rosbags_messages  # noqa: E402

N = 4
PER_VEHICLE = ("pose", "odom", "reference", "phase", "tracking_error")


def recorder(swarm: str, path: Path, log: Path, *flags: str) -> subprocess.Popen[bytes]:
    with log.open("w") as out:
        return subprocess.Popen(
            [str(BIN / "operator"), "record", "--swarm", swarm, "--mcap", str(path), *flags],
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
        )


def test_record_and_up_out_write_the_flight_as_ros2_mcap(swarm_name: str, tmp_path: Path) -> None:
    live, short, out = tmp_path / "live.mcap", tmp_path / "short.mcap", tmp_path / "run"
    logs = {name: tmp_path / f"{name}.log" for name in ("live", "short")}
    with (
        open_session(NetworkOptions(swarm=swarm_name)) as session,
        SwarmObserver(session, Keys(swarm_name), record=True) as obs,
    ):
        # The live file is compared with what the test's observer heard: at the normal
        # priority, as the lockstep run keeps both cores busy. The short one runs at the
        # default, under SCHED_IDLE.
        rec = recorder(swarm_name, live, logs["live"], "--normal-priority")
        timed: list[subprocess.Popen[bytes]] = []

        def record_a_while() -> None:
            # While the swarm flies: --duration is wall seconds.
            if obs.wait_until(lambda o: o.truth is not None, 120.0):
                timed.append(recorder(swarm_name, short, logs["short"], "--duration", "4"))

        later = threading.Thread(target=record_a_while, daemon=True)
        try:
            wait_for(lambda: "recording swarm" in logs["live"].read_text(), 30.0, "the recorder subscribed")
            later.start()
            # The paper's events, closer together: the recording is under test, not the law.
            proc = up_scenario(
                "paper-1", N, swarm_name, out, "--clock", "lockstep", "--start", "5", "--hold", "10"
            )
            rec.send_signal(signal.SIGINT)
            assert rec.wait(timeout=60) == 0
            later.join(timeout=10)
            assert timed and timed[0].wait(timeout=60) == 0  # it stopped by itself
        except AssertionError:
            for name, log in logs.items():
                print(f"--- operator record ({name})\n" + (log.read_text()[-3000:] if log.exists() else ""))
            raise
        finally:
            for p in [rec, *timed]:
                if p.poll() is None:
                    p.kill()
                    p.wait()
        truths = {s.truth.t: s.truth for s in obs.truth_log}
        states = {(s.id, s.t): s for _, s in obs.state_log}
    with logs_on_failure(proc, out):
        assert proc.returncode == 0, proc.stderr[-3000:]
        check_run_file(out)
        check_live_file(live, truths, states)
        assert sum(doctor(short).messages.values()) > 0
        short_log = logs["short"].read_text()
        assert "under SCHED_IDLE" in short_log and "agent states missed" in short_log, short_log
        assert "under SCHED_IDLE" not in logs["live"].read_text()


def check_run_file(out: Path) -> None:
    """flight.mcap holds flight.json.gz: every row from the start, the truth to 1e-6."""
    flight = FlightLog.load(out / "flight.json.gz")
    found = doctor(out / "flight.mcap")
    assert found.ordered
    rows = [r for r in flight.truth if r.t >= 0]
    assert found.messages["/tf"] == len(rows) and found.messages["/events"] == len(flight.events)
    for i in range(1, N + 1):
        assert found.messages[f"/uav{i}/pose"] == len(rows)
        assert found.messages[f"/uav{i}/odom"] == sum(s.id == i and s.t >= 0 for s in flight.states)
    by_mcap_ros2, by_rosbags = mcap_ros2_messages(out / "flight.mcap"), rosbags_messages(out / "flight.mcap")
    for got in (by_mcap_ros2, by_rosbags):
        for i in range(1, N + 1):
            expected = [next(v[1:4] for v in r.vehicles if v[0] == i) for r in rows]
            poses = [m.msg.pose.position for m in got[f"/uav{i}/pose"]]
            worst = max(
                abs(a - b)
                for p, e in zip(poses, expected, strict=True)
                for a, b in zip((p.x, p.y, p.z), e, strict=True)
            )
            assert worst <= 1e-6, (i, worst)
    kinds = [json.loads(m.msg.data)["kind"] for m in by_mcap_ros2["/events"]]
    assert kinds == ["formation", "fault", "fault"]  # the circle, UAV 1 fails, it recovers


def check_live_file(
    path: Path, truths: dict[float, Truth], states: dict[tuple[int, float], AgentState]
) -> None:
    """The live recording: every topic, consecutive sequence numbers, and the truth and the
    states the test's own observer heard, exactly."""
    found = doctor(path)
    expected = {"/tf", "/events", "/markers/formation", "/markers/radio_links", "/markers/rho_c"}
    expected |= {f"/uav{i}/{name}" for i in range(1, N + 1) for name in PER_VEHICLE}
    assert set(found.messages) == expected
    for topic, sequence in found.sequences.items():
        assert sequence == list(range(1, len(sequence) + 1)), topic
    # Decoded: the topics compared below (doctor has read every record).
    got = mcap_ros2_messages(path, ("/uav1/pose", "/uav2/odom", "/events", "/tf"))
    heard = {nanoseconds(t): tr for t, tr in truths.items()}
    matched = 0
    for m in got["/uav1/pose"]:
        truth = heard.get(m.log_time)
        if truth is not None:
            matched += 1
            p = m.msg.pose.position
            assert (p.x, p.y, p.z) == next(v.pos for v in truth.vehicles if v.id == 1)
    assert matched >= 0.9 * len(heard), (matched, len(heard))
    odoms = {m.log_time: m.msg for m in got["/uav2/odom"]}
    compared = 0
    for (i, t), s in states.items():
        odom = odoms.get(nanoseconds(t))
        if i == 2 and odom is not None:
            compared += 1
            p, v = odom.pose.pose.position, odom.twist.twist.linear
            assert ((p.x, p.y, p.z), (v.x, v.y, v.z)) == (s.pos, s.vel)
    assert compared >= 0.9 * sum(i == 2 for i, _ in states)
    events = [json.loads(m.msg.data) for m in got["/events"]]
    assert [(e["kind"], e.get("action")) for e in events] == [
        ("formation", None),
        ("fault", "fail"),
        ("fault", "recover"),
    ]
    first, last = got["/tf"][0].log_time, got["/tf"][-1].log_time
    minutes = (last - first) * 1e-9 / 60
    print(f"live recording of {N} agents: {path.stat().st_size / minutes / 1e6:.2f} MB per simulated minute")
