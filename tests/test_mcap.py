"""The ROS 2 MCAP logs: the definitions are ROS 2's, and a flight log written as MCAP
reads back, with mcap-ros2-support's decoder and with rosbags, as the flight log."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

pytest.importorskip("mcap_ros2", reason="the dev extra's MCAP readers are not installed")

from rosbags.typesys import Stores, get_typestore

from uavswarm.core.constants import RHO_C
from uavswarm.core.formation import Formation, Shape
from uavswarm.record import ros2
from uavswarm.record.drawing import outline
from uavswarm.record.flightlog import FlightLog, PhaseRow, StateRow, TruthRow
from uavswarm.record.mcap import RosMapping, flight_messages, nanoseconds, write_flight

from .mcapcheck import Decoded, doctor, mcap_ros2_messages, rosbags_messages

Reader = Callable[[Path], dict[str, list[Decoded]]]

IDS = (1, 2, 3)
CIRCLE = Formation(shape=Shape.CIRCLE, radius=0.8, altitude=0.9)
LINE = Formation(shape=Shape.LINE, radius=0.8, alpha=0.5, target=(0.3, -0.2), altitude=0.9)
TYPES = [
    ros2.TF_MESSAGE,
    ros2.POSE_STAMPED,
    ros2.POINT_STAMPED,
    ros2.ODOMETRY,
    ros2.FLOAT64,
    ros2.STRING,
    ros2.MARKER_ARRAY,
]


def position(i: int, t: float) -> tuple[float, float, float]:
    return (round(0.8 * math.cos(i + 0.3 * t), 4), round(0.8 * math.sin(i + 0.3 * t), 4), 0.9)


def flight() -> FlightLog:
    """3 s of three vehicles: a circle, UAV 2 failing at 1 s, a line at 2 s; truth at 50 Hz
    (no links in the last second), states at 20 Hz, one state from before the start."""
    log = FlightLog(scenario="synthetic")
    log.phases = [
        PhaseRow(0.0, 1.0, "circle", CIRCLE, 7),
        PhaseRow(1.0, 2.0, "fail 2", CIRCLE, 7),
        PhaseRow(2.0, 3.0, "line", LINE, 9),
    ]
    log.events = [(0.0, "formation circle R=0.8 (epoch 7)"), (1.0, "UAV 2: fail"), (2.0, "formation line")]
    for k in range(150):
        t = round(0.02 * k, 4)
        status = {i: "failed" if i == 2 and t >= 1.0 else "flying" for i in IDS}
        vehicles = tuple((i, *position(i, t), status[i]) for i in IDS)
        log.truth.append(TruthRow(t, vehicles, ((1, 2), (2, 3)) if t < 2.0 else ()))
    log.states.append(StateRow(-0.01, 1, 0.0, "hovering", position(1, 0.0), (0.0, 0.0, 0.9), 0))
    for k in range(60):
        t = round(0.05 * k, 4)
        log.states += [
            StateRow(t, i, round(0.1 * i + t, 5), "in_formation", position(i, t), (0.1 * i, 0.0, 0.9), 7)
            for i in IDS
        ]
    return log


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("mcap") / "flight.mcap"
    write_flight(flight(), path)
    return path


def expected_counts(log: FlightLog) -> dict[str, int]:
    truths, states = len(log.truth), sum(s.t >= 0 for s in log.states) // len(IDS)
    counts = {"/tf": truths, "/events": 3, "/markers/formation": 2}
    counts |= {"/markers/radio_links": 30, "/markers/rho_c": 30}  # every 0.1 s of 3 s
    for i in IDS:
        counts[f"/uav{i}/pose"] = truths
        counts |= {f"/uav{i}/{name}": states for name in ("odom", "reference", "phase", "tracking_error")}
    return counts


def test_definitions_are_ros2_jazzys() -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    for name in TYPES:
        assert ros2.definition(name) == store.generate_msgdef(name, ros_version=2)[0], name


def test_definitions_but_markers_are_humbles_too() -> None:
    store = get_typestore(Stores.ROS2_HUMBLE)
    for name in TYPES:
        same = ros2.definition(name) == store.generate_msgdef(name, ros_version=2)[0]
        assert same == (name != ros2.MARKER_ARRAY), name
    with pytest.raises(KeyError, match="no definition"):
        ros2.definition("std_msgs/msg/Int8")


def test_the_file_is_valid_and_holds_every_row(written: Path) -> None:
    log = flight()
    found = doctor(written)
    assert dict(found.messages) == expected_counts(log)
    assert found.ordered
    assert {t: found.types[t] for t in ("/tf", "/events", "/markers/rho_c")} == {
        "/tf": ros2.TF_MESSAGE,
        "/events": ros2.STRING,
        "/markers/rho_c": ros2.MARKER_ARRAY,
    }
    assert found.types["/uav2/odom"] == ros2.ODOMETRY and found.types["/uav3/phase"] == ros2.FLOAT64
    for topic, sequence in found.sequences.items():
        assert sequence == list(range(1, len(sequence) + 1)), topic


@pytest.mark.parametrize("read", [mcap_ros2_messages, rosbags_messages], ids=["mcap_ros2", "rosbags"])
def test_readers_see_the_ground_truth(written: Path, read: Reader) -> None:
    log = flight()
    got = read(written)
    assert {topic: len(ms) for topic, ms in got.items()} == expected_counts(log)
    poses = got["/uav2/pose"]
    assert {m.type for m in poses} == {ros2.POSE_STAMPED}
    for row, m in zip(log.truth, poses, strict=True):
        truth = next(v for v in row.vehicles if v[0] == 2)
        p = m.msg.pose.position
        assert m.log_time == nanoseconds(row.t)
        assert m.msg.header.stamp.sec + m.msg.header.stamp.nanosec * 1e-9 == pytest.approx(row.t, abs=1e-9)
        assert m.msg.header.frame_id == "world"
        assert (p.x, p.y, p.z) == pytest.approx(truth[1:4], abs=1e-6)
        q = m.msg.pose.orientation
        assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)
    for row, m in zip(log.truth, got["/tf"], strict=True):
        transforms = m.msg.transforms
        assert [(tf.header.frame_id, tf.child_frame_id) for tf in transforms] == [
            ("world", f"uav{i}") for i in IDS
        ]
        tr = transforms[2].transform.translation
        assert (tr.x, tr.y, tr.z) == pytest.approx(row.vehicles[2][1:4], abs=1e-6)


@pytest.mark.parametrize("read", [mcap_ros2_messages, rosbags_messages], ids=["mcap_ros2", "rosbags"])
def test_readers_see_the_agents_states(written: Path, read: Reader) -> None:
    log = flight()
    got = read(written)
    rows = [s for s in log.states if s.id == 3 and s.t >= 0]
    for row, odom, ref, phase, err in zip(
        rows, *(got[f"/uav3/{n}"] for n in ("odom", "reference", "phase", "tracking_error")), strict=True
    ):
        assert {odom.log_time, ref.log_time, phase.log_time, err.log_time} == {nanoseconds(row.t)}
        assert (odom.msg.header.frame_id, odom.msg.child_frame_id) == ("world", "uav3")
        p = odom.msg.pose.pose.position
        assert (p.x, p.y, p.z) == pytest.approx(row.pos, abs=1e-6)
        v = odom.msg.twist.twist.linear
        assert all(math.isnan(c) for c in (v.x, v.y, v.z))  # a flight log keeps no velocity
        assert list(odom.msg.pose.covariance) == [0.0] * 36
        assert ref.msg.header.frame_id == "world"
        assert (ref.msg.point.x, ref.msg.point.y, ref.msg.point.z) == pytest.approx(row.ref, abs=1e-9)
        assert phase.msg.data == row.phase
        assert err.msg.data == pytest.approx(math.dist(row.pos, row.ref), abs=1e-12)


def test_events_say_what_happened(written: Path) -> None:
    got = mcap_ros2_messages(written)["/events"]
    events = [json.loads(m.msg.data) for m in got]
    assert [m.log_time for m in got] == [0, 1_000_000_000, 2_000_000_000]
    assert events[0] == {
        "kind": "formation",
        "text": "formation circle R=0.8 (epoch 7)",
        "epoch": 7,
        "shape": "circle",
        "radius": 0.8,
        "alpha": 0.0,
        "target": [0.0, 0.0],
        "altitude": 0.9,
    }
    assert events[1] == {"kind": "fault", "text": "UAV 2: fail", "action": "fail", "id": 2}
    assert events[2]["kind"] == "formation" and events[2]["shape"] == "line" and events[2]["epoch"] == 9


def test_markers_draw_the_formation_links_and_rho_c(written: Path) -> None:
    got = rosbags_messages(written)
    shapes = [m.msg.markers for m in got["/markers/formation"]]
    assert [[(k.ns, k.type) for k in ms] for ms in shapes] == [[("formation", 4), ("target", 2)]] * 2
    line = [(p.x, p.y, p.z) for p in shapes[1][0].points]
    assert line == outline(LINE)
    target = shapes[1][1].pose.position
    assert (target.x, target.y, target.z) == (0.3, -0.2, 0.0)
    links = [m.msg.markers[0] for m in got["/markers/radio_links"]]
    assert all(k.header.frame_id == "world" and k.ns == "radio_links" for k in links)
    assert [len(k.points) for k in links[:20]] == [4] * 20  # two links, two ends each
    assert [k.action for k in links[20:]] == [2] * 10  # none: the marker deleted
    circles = got["/markers/rho_c"][0].msg.markers
    assert [k.id for k in circles] == list(IDS)
    centre = position(1, 0.0)
    assert all(
        math.dist((p.x, p.y, p.z), centre) == pytest.approx(RHO_C, abs=1e-9) for p in circles[0].points
    )


def test_the_rho_c_circle_reddens_when_another_is_inside() -> None:
    mapping = RosMapping()
    row = TruthRow(
        0.0, ((1, 0.0, 0.0, 1.0, "flying"), (2, 0.1, 0.0, 1.0, "flying"), (3, 5.0, 0.0, 1.0, "flying")), ()
    )
    rho_c = next(m for m in mapping.truth(row) if m.topic == "/markers/rho_c")
    store = get_typestore(Stores.ROS2_JAZZY)
    colours = [
        (k.color.r, k.color.g, k.color.b)
        for k in store.deserialize_cdr(rho_c.data, ros2.MARKER_ARRAY).markers
    ]
    red = pytest.approx((0.86, 0.0, 0.0))
    assert colours[0] == red and colours[1] == red and colours[2] != red


def test_a_live_state_carries_its_velocity_and_a_formation_is_drawn_once() -> None:
    mapping = RosMapping()
    row = StateRow(12.5, 4, 0.3, "in_formation", (1.0, 2.0, 0.9), (1.0, 2.1, 0.9), 5)
    odom = mapping.state(row, (0.1, -0.2, 0.0))[0]
    msg = get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(odom.data, ros2.ODOMETRY)
    assert (odom.topic, odom.t) == ("/uav4/odom", 12.5)
    assert (msg.twist.twist.linear.x, msg.twist.twist.linear.y, msg.twist.twist.linear.z) == (0.1, -0.2, 0.0)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 500_000_000)
    assert len(mapping.formation(1.0, CIRCLE, 5)) == 1
    assert mapping.formation(2.0, CIRCLE, 5) == [] and mapping.formation(2.0, LINE, 4) == []


def test_times_before_the_start_are_left_out() -> None:
    assert min(m.t for m in flight_messages(flight())) == 0.0
    with pytest.raises(ValueError, match=r"within 0 \.\. 2147483647 s"):
        nanoseconds(-0.5)
    with pytest.raises(ValueError):
        nanoseconds(math.nan)
    with pytest.raises(ValueError, match=r"got 3000000000\.0"):  # beyond a ROS 2 stamp's int32 seconds
        nanoseconds(3e9)
    assert nanoseconds(2.0**31 - 1) == (2**31 - 1) * 10**9


def test_the_mapping_imports_without_zenoh_or_rerun() -> None:
    blocked = {"zenoh", "rerun"}
    code = (
        "import sys\n"
        f"BLOCKED = {blocked!r}\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in BLOCKED:\n"
        "            raise ImportError(name)\n"
        "sys.meta_path.insert(0, Block())\n"
        "import uavswarm.record.mcap, uavswarm.record.ros2, uavswarm.record.drawing\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
