"""``operator record``'s recorder fed the messages of a live swarm (no network), and the
``record`` and ``export`` commands' answers to good and bad input."""

from __future__ import annotations

import gzip
import json
import math
import threading
from collections.abc import Callable
from pathlib import Path

import pytest

pytest.importorskip("mcap_ros2", reason="the dev extra's MCAP readers are not installed")

from uavswarm.common import messages as msg
from uavswarm.common.keys import Keys
from uavswarm.core.formation import Formation, Shape
from uavswarm.core.types import (
    AgentMode,
    AgentState,
    FaultAction,
    FaultCommand,
    FormationCommand,
    Truth,
    VehicleStatus,
    VehicleTruth,
)
from uavswarm.operator.cli import main
from uavswarm.record.flightlog import FlightLog
from uavswarm.record.mcap import McapFile, write_flight
from uavswarm.record.mcaplive import Kind, LiveRecorder, SwarmRecorder

from .fakes import FakePayload, FakeSample
from .mcapcheck import doctor, mcap_ros2_messages
from .test_mcap import flight

KEYS = Keys("rec")
CIRCLE = Formation(shape=Shape.CIRCLE, radius=0.8)


def truth(t: float) -> Truth:
    return Truth(
        t=t,
        vehicles=(
            VehicleTruth(1, (0.123456789, -0.5, 0.8), (0.0, 0.1, 0.0), VehicleStatus.FLYING),
            VehicleTruth(2, (0.8, 0.25, 0.8), (0.0, 0.0, 0.0), VehicleStatus.FLYING),
        ),
        links=((1, 2),),
    )


def state(t: float, agent: int = 2) -> AgentState:
    return AgentState(
        id=agent,
        t=t,
        pos=(0.8, 0.25, 0.8),
        vel=(0.05, -0.02, 0.001),
        phase=1.25,
        mode=AgentMode.IN_FORMATION,
        ref=(0.8, 0.3, 0.8),
        command=FormationCommand(epoch=3, formation=CIRCLE),
    )


SAMPLES: list[tuple[Kind, str, bytes]] = [
    (Kind.TRUTH, KEYS.truth, msg.encode_truth(truth(10.0))),
    (Kind.STATE, KEYS.agent_state(2), msg.encode_agent_state(state(10.01))),
    (Kind.FORMATION, KEYS.formation_command, msg.encode_formation_command(FormationCommand(4, CIRCLE))),
    (Kind.TRUTH, KEYS.truth, msg.encode_truth(truth(10.02))),
    (Kind.FAULT, KEYS.fault_command, msg.encode_fault_command(FaultCommand(FaultAction.FAIL, 1))),
    (Kind.STATE, KEYS.agent_state(3), msg.encode_agent_state(state(10.03))),  # agent 2's, on 3's key
    (Kind.TRUTH, KEYS.truth, b"not msgpack"),
]


def check_recording(path: Path) -> None:
    found = doctor(path)
    assert found.messages["/tf"] == 2 and found.messages["/uav2/odom"] == 1
    assert found.messages["/markers/formation"] == 2  # epoch 3 from the state, then the command's 4
    got = mcap_ros2_messages(path)
    pose = got["/uav1/pose"][0].msg.pose.position
    assert (pose.x, pose.y, pose.z) == (0.123456789, -0.5, 0.8)  # not rounded, as a flight log is
    odom = got["/uav2/odom"][0]
    assert odom.log_time == 10_010_000_000
    linear = odom.msg.twist.twist.linear
    assert (linear.x, linear.y, linear.z) == (0.05, -0.02, 0.001)
    assert got["/uav2/phase"][0].msg.data == 1.25
    events = [(m.log_time, json.loads(m.msg.data)) for m in got["/events"]]
    assert [(t, e["kind"]) for t, e in events] == [(10_010_000_000, "formation"), (10_020_000_000, "fault")]
    assert events[0][1]["epoch"] == 4 and events[1][1] == {
        "kind": "fault",
        "text": "UAV 1: fail",
        "action": "fail",
        "id": 1,
    }


def test_the_recorder_writes_what_it_hears_and_drops_the_rest(tmp_path: Path) -> None:
    path = tmp_path / "live.mcap"
    with path.open("wb") as stream, McapFile(stream) as out:
        recorder = SwarmRecorder(KEYS, out)
        for sample in SAMPLES:
            recorder.handle(*sample)
    assert dict(recorder.rejects.counts) == {KEYS.agent_state(3): 1, KEYS.truth: 1}
    check_recording(path)


def test_the_recorder_counts_the_states_it_missed(tmp_path: Path) -> None:
    """States every 10 ms, with 3 and then 1 missing: 4 missed, whatever the agent's rate."""
    times = [10.0, 10.01, 10.02, 10.06, 10.07, 10.09, 10.10]
    with (tmp_path / "gaps.mcap").open("wb") as stream, McapFile(stream) as out:
        recorder = SwarmRecorder(KEYS, out)
        for t in times:
            recorder.handle(Kind.STATE, KEYS.agent_state(2), msg.encode_agent_state(state(t)))
        recorder.handle(Kind.STATE, KEYS.agent_state(2), msg.encode_agent_state(state(10.10)))  # again
    assert recorder.missed == 4


def test_a_state_the_log_cannot_hold_is_counted_and_changes_nothing(tmp_path: Path) -> None:
    """A time past a ROS 2 stamp's int32 seconds is refused; the states around it are
    recorded and their gap counted as if it had not come."""
    key = KEYS.agent_state(2)
    with (tmp_path / "far.mcap").open("wb") as stream, McapFile(stream) as out:
        recorder = SwarmRecorder(KEYS, out)
        for t in (1.0, 1.01, 3e9, 1.02):
            recorder.handle(Kind.STATE, key, msg.encode_agent_state(state(t)))
    assert dict(recorder.rejects.counts) == {key: 1}
    assert recorder.missed == 0 and recorder.now == 1.02


def test_a_shortest_gap_too_short_to_divide_by_counts_no_missed_state(tmp_path: Path) -> None:
    with (tmp_path / "tiny.mcap").open("wb") as stream, McapFile(stream) as out:
        recorder = SwarmRecorder(KEYS, out)
        for t in (0.0, 5e-324, 1000.0):
            recorder.handle(Kind.STATE, KEYS.agent_state(2), msg.encode_agent_state(state(t)))
    assert not recorder.rejects.counts and recorder.missed == 0


class FakeLiveliness:
    def declare_token(self, key: str) -> FakeHandle:
        return FakeHandle()


class FakeHandle:
    def undeclare(self) -> None:
        pass


class SubscribingSession:
    """A session whose subscribers are callbacks a test calls, as zenoh's threads would."""

    def __init__(self) -> None:
        self.callbacks: dict[str, Callable[[FakeSample], None]] = {}

    def declare_subscriber(self, key: str, callback: Callable[[FakeSample], None]) -> FakeHandle:
        self.callbacks[key] = callback
        return FakeHandle()

    def liveliness(self) -> FakeLiveliness:
        return FakeLiveliness()

    def zid(self) -> str:
        return "fake"


def test_the_live_recorder_queues_in_the_callbacks_and_writes_on_its_thread(tmp_path: Path) -> None:
    session = SubscribingSession()
    path = tmp_path / "live.mcap"
    subscribed = {KEYS.truth, KEYS.agent_state_any, KEYS.formation_command, KEYS.fault_command}
    with path.open("wb") as stream, McapFile(stream) as out:
        live = LiveRecorder(session, KEYS, out, threading.Event())  # type: ignore[arg-type]
        with live:
            assert set(session.callbacks) == subscribed  # nothing else: no measurement, no radio
            for kind, key, raw in SAMPLES:
                pattern = KEYS.agent_state_any if kind is Kind.STATE else key
                session.callbacks[pattern](FakeSample(key, FakePayload(raw)))
    assert live.error is None
    check_recording(path)


def test_the_live_recorder_counts_a_message_no_check_foresaw_and_goes_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    session = SubscribingSession()
    path = tmp_path / "live.mcap"
    with path.open("wb") as stream, McapFile(stream) as out:
        live = LiveRecorder(session, KEYS, out, threading.Event())  # type: ignore[arg-type]
        handle = live.recorder.handle
        first = [True]

        def fails_once(kind: Kind, key: str, raw: bytes) -> None:
            if first[0]:
                first[0] = False
                raise RuntimeError("unforeseen")
            handle(kind, key, raw)

        monkeypatch.setattr(live.recorder, "handle", fails_once)
        with live:
            for kind, key, raw in SAMPLES:
                pattern = KEYS.agent_state_any if kind is Kind.STATE else key
                session.callbacks[pattern](FakeSample(key, FakePayload(raw)))
    assert live.error is None and not first[0]
    assert sum(live.recorder.rejects.counts.values()) == 3  # the two bad samples and the one that raised
    assert doctor(path).messages["/tf"] == 1  # the truth after the one that raised, written


def run(*argv: str) -> int:
    return main(list(argv))


def test_export_writes_the_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    flight().save(tmp_path / "flight.json.gz")
    assert run("export", str(tmp_path), "--mcap", str(tmp_path / "out.mcap")) == 0
    assert "out.mcap: " in capsys.readouterr().out
    write_flight(FlightLog.load(tmp_path / "flight.json.gz"), tmp_path / "same.mcap")
    assert doctor(tmp_path / "out.mcap").messages == doctor(tmp_path / "same.mcap").messages


def missing(d: Path) -> Path:
    return d / "missing"


def corrupt_in_a_run(d: Path) -> Path:
    (d / "flight.json.gz").write_bytes(b"\x1f\x8b\x08 cut short")
    return d


def not_gzip(d: Path) -> Path:
    (d / "f.json.gz").write_text("{}")
    return d / "f.json.gz"


def not_a_flight_log(d: Path) -> Path:
    (d / "f.json.gz").write_bytes(gzip.compress(b'{"version": 1, "scenario": "x", "truth": [[0, 1]]}'))
    return d / "f.json.gz"


def a_word_for_a_position(d: Path) -> Path:
    data = {"version": 1, "scenario": "x", "truth": [], "phases": [], "events": []}
    data["states"] = [[0.0, 1, 0.0, "hovering", "a", 0, 0.8, 0, 0, 0.8, 0]]
    (d / "f.json.gz").write_bytes(gzip.compress(json.dumps(data).encode()))
    return d / "f.json.gz"


def an_infinite_id(d: Path) -> Path:
    data = {"version": 1, "scenario": "x", "truth": [], "phases": [], "events": []}
    data["states"] = [[0.0, math.inf, 0.0, "hovering", 0.8, 0, 0.8, 0, 0, 0.8, 0]]
    (d / "f.json.gz").write_bytes(gzip.compress(json.dumps(data).encode()))
    return d / "f.json.gz"


def nested_too_deep(d: Path) -> Path:
    deep = "[" * 100_000 + "]" * 100_000
    text = '{"version": 1, "scenario": "x", "truth": ' + deep + ', "phases": [], "events": [], "states": []}'
    (d / "f.json.gz").write_bytes(gzip.compress(text.encode()))
    return d / "f.json.gz"


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (missing, "missing not found (give a run directory or its flight.json.gz)"),
        (corrupt_in_a_run, "not a gzipped JSON flight log"),
        (not_gzip, "not a gzipped JSON flight log"),
        (not_a_flight_log, "malformed flight log"),
        (a_word_for_a_position, "malformed flight log (ValueError: could not convert string to float: 'a')"),
        (an_infinite_id, "malformed flight log (OverflowError: cannot convert float infinity to integer)"),
        (nested_too_deep, "not a gzipped JSON flight log (maximum recursion depth exceeded"),
    ],
    ids=["missing", "corrupt", "not-gzip", "malformed", "not-a-number", "infinite-id", "too-deep"],
)
def test_export_refuses_bad_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], make: Callable[[Path], Path], match: str
) -> None:
    run_path = make(tmp_path)
    assert run("export", str(run_path), "--mcap", str(tmp_path / "out.mcap")) == 2
    err = capsys.readouterr().err
    assert err.startswith("operator export: ") and match in err and "Traceback" not in err
    assert not (tmp_path / "out.mcap").exists()


def test_unwritable_files_are_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    flight().save(tmp_path / "flight.json.gz")
    nowhere = str(tmp_path / "no-such-dir" / "out.mcap")
    assert run("export", str(tmp_path), "--mcap", nowhere) == 2
    assert f"operator export: cannot write {nowhere}: No such file or directory" in capsys.readouterr().err
    # Refused before any session opens: nothing is recorded into nowhere.
    assert run("record", "--swarm", "rec", "--mcap", nowhere) == 2
    assert f"operator record: cannot write {nowhere}" in capsys.readouterr().err


def test_record_needs_a_positive_duration(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        run("record", "--mcap", "x.mcap", "--duration", "0")
    assert exit_.value.code == 2
    assert "--duration must be > 0 s, got 0.0" in capsys.readouterr().err
