"""The worked PX4 bridge (examples/px4-bridge), without a vehicle: frames, units,
quaternions and messages against pymavlink's own types, and the failsafe."""

from __future__ import annotations

import math
import sys
import threading
import tomllib
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymavlink", reason="the PX4 bridge example needs pymavlink (the dev extra has it)")

try:
    import uavswarm_px4  # noqa: F401
except ImportError:  # not installed with pip install -e examples/px4-bridge: use the source tree
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples" / "px4-bridge"))

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink
from pymavlink.quaternion import QuaternionBase

from uavswarm.common import messages as msg
from uavswarm.core.constants import G
from uavswarm.core.dynamics import rotation_matrices
from uavswarm.core.types import VehicleStatus
from uavswarm.core.vehicles import MAMBO
from uavswarm_px4 import cli as px4_cli
from uavswarm_px4 import mavlink as mav
from uavswarm_px4.bridge import FAILSAFE_TIMEOUT, Bridge, BridgeParams, Ground, Request
from uavswarm_px4.cli import BridgeNode
from uavswarm_px4.frames import (
    ThrustMap,
    enu_to_ned,
    euler_from_frd_ned,
    euler_to_frd_ned,
    ned_to_enu,
    quaternion_zyx,
)

ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
FRD_TO_FLU = np.diag([1.0, -1.0, -1.0])
HOVER = MAMBO.hover_thrust
ANGLES = [(0.0, 0.0, 0.0), (0.2, 0.0, 0.0), (0.0, -0.3, 0.0), (0.1, 0.25, 1.2), (-0.3, 0.2, -2.8)]


def _parse(m: object) -> object:
    """``m`` packed to bytes and parsed back by a fresh pymavlink parser."""
    data = m.pack(mav.encoder())
    out = mavlink.MAVLink(None).parse_buffer(data)
    assert out is not None and len(out) == 1
    return out[0]


def test_enu_and_ned_of_a_known_vector() -> None:
    assert enu_to_ned((1.0, 2.0, 3.0)) == (2.0, 1.0, -3.0)  # east 1, north 2, up 3
    assert ned_to_enu((2.0, 1.0, -3.0)) == (1.0, 2.0, 3.0)


@pytest.mark.parametrize("euler", ANGLES)
def test_attitude_conversion_is_the_frame_change_of_the_projects_rotation(euler: tuple[float, ...]) -> None:
    r_enu_flu = rotation_matrices(np.array([euler]))[0]
    r_ned_frd = rotation_matrices(np.array([euler_to_frd_ned(euler)]))[0]
    np.testing.assert_allclose(r_ned_frd, ENU_TO_NED @ r_enu_flu @ FRD_TO_FLU, atol=1e-12)
    np.testing.assert_allclose(euler_from_frd_ned(euler_to_frd_ned(euler)), euler, atol=1e-12)


@pytest.mark.parametrize("euler", ANGLES)
def test_quaternion_is_pymavlinks(euler: tuple[float, ...]) -> None:
    angles = euler_to_frd_ned(euler)
    ours = np.array(quaternion_zyx(angles))
    theirs = np.array(QuaternionBase(list(angles)).q)
    np.testing.assert_allclose(ours * np.sign(ours[0]), theirs * np.sign(theirs[0]), atol=1e-12)


def test_positive_pitch_thrusts_east_and_positive_roll_south() -> None:
    """The agent's theta > 0 accelerates along +x (east), phi > 0 along -y (south)
    (core/position_control.py's linear model): so must the quaternion sent to PX4."""
    bridge = Bridge(BridgeParams(id=1, thrust=ThrustMap.from_hover_fraction(0.5)))
    up_ned = -QuaternionBase(list(bridge.setpoint((0.0, 0.2, 0.0, HOVER)).q)).dcm[:, 2]
    np.testing.assert_allclose(up_ned, [0.0, math.sin(0.2), -math.cos(0.2)], atol=1e-12)
    up_ned = -QuaternionBase(list(bridge.setpoint((0.2, 0.0, 0.0, HOVER)).q)).dcm[:, 2]
    np.testing.assert_allclose(up_ned, [-math.sin(0.2), 0.0, -math.cos(0.2)], atol=1e-12)
    # Yaw 0 faces the project's +x, east: NED yaw pi/2.
    assert euler_to_frd_ned((0.0, 0.0, 0.0))[2] == pytest.approx(math.pi / 2)


def test_tilt_beyond_the_limit_is_clipped() -> None:
    bridge = Bridge(BridgeParams(id=1, thrust=ThrustMap.from_hover_fraction(0.5)))
    q = bridge.setpoint((0.0, 1.0, 0.0, HOVER)).q
    assert QuaternionBase(list(q)).euler[1] == pytest.approx(-MAMBO.max_tilt)


def test_thrust_is_a_fraction_of_the_vehicles_max_thrust() -> None:
    # A 1.5 kg vehicle with 30 N at full throttle, flown by an agent that assumes the Mambo.
    tm = ThrustMap(vehicle_mass=1.5, max_thrust=30.0)
    assert tm.agent_hover_thrust == pytest.approx(MAMBO.mass * G)
    assert tm.fraction(HOVER) == pytest.approx(1.5 * G / 30.0)  # the agent's hover is the vehicle's
    assert tm.fraction(1.5 * HOVER) == pytest.approx(1.5 * 1.5 * G / 30.0)
    assert tm.fraction(10.0 * HOVER) == 1.0
    assert tm.fraction(-1.0) == 0.0
    assert ThrustMap.from_hover_fraction(0.42).fraction(HOVER) == pytest.approx(0.42)


def test_a_thrust_map_that_cannot_hover_is_refused() -> None:
    with pytest.raises(ValueError, match=r"max_thrust=10\.0 N cannot lift the weight 14\.7"):
        ThrustMap(vehicle_mass=1.5, max_thrust=10.0)
    with pytest.raises(ValueError, match=r"hover thrust fraction must be in \(0, 1\)"):
        ThrustMap.from_hover_fraction(1.2)


def test_attitude_target_round_trips_through_pymavlink() -> None:
    bridge = Bridge(BridgeParams(id=1, thrust=ThrustMap.from_hover_fraction(0.4)))
    sp = bridge.setpoint((0.1, -0.2, 0.0, 1.25 * HOVER))
    m = _parse(mav.attitude_target(mav.encoder(), sp, 1234, 1, 1))
    assert m.get_type() == "SET_ATTITUDE_TARGET"
    assert m.get_msgId() == mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET
    assert m.type_mask == 0b111  # body rates ignored
    assert m.thrust == pytest.approx(0.5, abs=1e-6)
    np.testing.assert_allclose(m.q, sp.q, atol=1e-6)  # float32 on the wire
    roll, pitch, yaw = QuaternionBase(list(m.q)).euler
    assert (roll, pitch, yaw) == pytest.approx((0.1, 0.2, math.pi / 2), abs=1e-6)


def test_mode_commands_are_px4s() -> None:
    m = _parse(mav.set_mode(mav.encoder(), 1, 1, "OFFBOARD"))
    assert m.command == mavlink.MAV_CMD_DO_SET_MODE
    assert (m.param2, m.param3) == (mavutil.PX4_CUSTOM_MAIN_MODE_OFFBOARD, 0)
    m = _parse(mav.request(mav.encoder(), 1, 1, Request.LAND))
    assert (m.param2, m.param3) == (
        mavutil.PX4_CUSTOM_MAIN_MODE_AUTO,
        mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LAND,
    )
    m = _parse(mav.message_interval(mav.encoder(), 1, 1, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 100.0))
    assert m.param2 == pytest.approx(10_000.0)  # microseconds


def _autopilot(mode: str, *, armed: bool) -> object:
    base, main, sub = mavutil.px4_map[mode]
    flags = base | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    px4 = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    return px4.heartbeat_encode(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, flags, (main << 16) | (sub << 24), 4
    )


def _flying_bridge(**kw: object) -> Bridge:
    bridge = Bridge(BridgeParams(id=3, thrust=ThrustMap.from_hover_fraction(0.5), **kw))
    mav.observe(bridge.vehicle, _parse(_autopilot("OFFBOARD", armed=True)), 0.0)
    bridge.vehicle.ground = Ground.IN_AIR
    return bridge


def test_autopilot_messages_become_the_agents_measurement() -> None:
    bridge = Bridge(BridgeParams(id=3, thrust=ThrustMap.from_hover_fraction(0.5)))
    px4 = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    for m in (
        _autopilot("OFFBOARD", armed=True),
        px4.local_position_ned_encode(10, 2.0, 1.0, -0.8, 0.5, -0.25, -0.1),
        px4.attitude_encode(10, 0.1, 0.2, math.pi / 2, 0.0, 0.0, 0.0),
        px4.extended_sys_state_encode(0, mavlink.MAV_LANDED_STATE_IN_AIR),
    ):
        mav.observe(bridge.vehicle, _parse(m), 5.0)
    assert bridge.vehicle.mode == "OFFBOARD" and bridge.vehicle.armed
    m = bridge.measurement(5.05, 1.7e9)
    assert m is not None
    decoded = msg.decode_vehicle_measurement(msg.encode_vehicle_measurement(m))
    assert decoded.pos == pytest.approx((1.0, 2.0, 0.8))  # east 1, north 2, up 0.8
    assert decoded.vel == pytest.approx((-0.25, 0.5, 0.1))
    assert decoded.euler == pytest.approx((0.1, -0.2, 0.0), abs=1e-6)
    assert decoded.status is VehicleStatus.FLYING and decoded.t == 1.7e9
    assert bridge.measurement(5.0 + 0.2, 1.7e9) is None  # position stale
    bridge.vehicle.position_at = 6.5
    assert bridge.measurement(6.5, 1.7e9) is None  # heartbeat stale


def test_no_control_for_the_timeout_lands_and_a_control_resumes() -> None:
    bridge = _flying_bridge()
    _, requests = bridge.on_control(0.0, (0.0, 0.0, 0.0, HOVER))
    assert requests == []
    assert bridge.tick(FAILSAFE_TIMEOUT - 0.01) == []
    assert bridge.status() is VehicleStatus.FLYING
    assert bridge.tick(FAILSAFE_TIMEOUT + 0.01) == [Request.LAND]
    assert bridge.status() is VehicleStatus.LANDING
    assert bridge.tick(FAILSAFE_TIMEOUT + 0.1) == []  # asked already
    assert bridge.tick(FAILSAFE_TIMEOUT + 0.6) == [Request.LAND]  # unanswered: asked again
    mav.observe(bridge.vehicle, _parse(_autopilot("LAND", armed=True)), 1.2)
    assert bridge.tick(1.3) == [] and bridge.status() is VehicleStatus.LANDING
    # A control during the landing resumes flight, as in the world.
    _, requests = bridge.on_control(1.4, (0.0, 0.0, 0.0, HOVER))
    assert requests == [Request.OFFBOARD]
    assert bridge.status() is VehicleStatus.LANDING  # until the autopilot obeys again
    mav.observe(bridge.vehicle, _parse(_autopilot("OFFBOARD", armed=True)), 1.5)
    assert bridge.status() is VehicleStatus.FLYING


def test_on_the_ground_landed_means_thrust_at_most_the_weight() -> None:
    bridge = _flying_bridge()
    bridge.vehicle.ground = Ground.ON_GROUND
    bridge.on_control(0.0, (0.0, 0.0, 0.0, HOVER))
    assert bridge.status() is VehicleStatus.LANDED
    bridge.on_control(0.01, (0.0, 0.0, 0.0, 1.01 * HOVER))
    assert bridge.status() is VehicleStatus.FLYING
    assert bridge.tick(5.0) == []  # on the ground: no failsafe landing to ask for


@pytest.mark.parametrize("auto_arm", [False, True])
def test_take_off_arms_only_when_allowed(auto_arm: bool) -> None:
    bridge = Bridge(BridgeParams(id=2, thrust=ThrustMap.from_hover_fraction(0.5), auto_arm=auto_arm))
    mav.observe(bridge.vehicle, _parse(_autopilot("POSCTL", armed=False)), 0.0)
    _, requests = bridge.on_control(0.0, (0.0, 0.0, 0.0, 0.5 * HOVER))
    assert requests == []
    _, requests = bridge.on_control(0.01, (0.0, 0.0, 0.0, 1.2 * HOVER))
    assert requests == ([Request.ARM, Request.OFFBOARD] if auto_arm else [])
    assert bridge.status() is VehicleStatus.LANDED


class _Sample:
    def __init__(self, key: str, payload: bytes) -> None:
        self.key_expr = key
        self.payload = self
        self._bytes = payload

    def to_bytes(self) -> bytes:
        return self._bytes


class _Connection:
    """A pymavlink connection's surface that the bridge uses: its encoder and target."""

    target_system, target_component = 1, 1

    def __init__(self) -> None:
        self.mav = mav.encoder()
        self.sent: list[object] = []
        self.mav.send = self.sent.append


def test_a_control_on_the_wire_becomes_an_attitude_target() -> None:
    from uavswarm.common.keys import Keys
    from uavswarm.core.types import ControlInput

    conn = _Connection()
    node = BridgeNode(None, Keys("s"), conn, _flying_bridge())
    key = Keys("s").vehicle_control(3)
    node._on_control(_Sample(key, msg.encode_control_input(ControlInput(id=3, u=(0.0, 0.1, 0.0, HOVER)))))
    node._on_control(_Sample(key, msg.encode_control_input(ControlInput(id=4, u=(0.0, 0.0, 0.0, HOVER)))))
    node._on_control(_Sample(key, msg.encode_control_input(ControlInput(id=3, u=None, tick=7))))
    assert len(conn.sent) == 1  # the wrong id and the lockstep reply are dropped
    m = _parse(conn.sent[0])
    assert m.get_type() == "SET_ATTITUDE_TARGET" and m.thrust == pytest.approx(0.5, abs=1e-6)
    assert QuaternionBase(list(m.q)).euler[1] == pytest.approx(-0.1, abs=1e-6)


@pytest.mark.parametrize(
    ("link", "said"),
    [
        ("udpin:127.0.0.1:99999", "port must be 0-65535"),  # was an OverflowError traceback
        ("udpin:127.0.0.1:abc", "invalid literal"),
        ("udpin:nohost.invalid:14540", "--mavlink 'udpin:nohost.invalid:14540': "),
        ("/dev/ttyNOPE", "/dev/ttyNOPE"),  # pyserial's "could not open port", or "not installed"
    ],
)
def test_a_bad_link_is_one_line_and_exit_2(link: str, said: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        px4_cli.main(["--id", "1", "--hover-thrust", "0.45", "--mavlink", link])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith(f"uav-px4-bridge: error: --mavlink {link!r}: ") and said in err[-1]
    assert not any("Traceback" in line for line in err)


def test_pyserial_is_a_dependency_of_the_example() -> None:
    """pymavlink opens a serial device with pyserial, and the README recommends a serial link."""
    project = Path(__file__).resolve().parents[1] / "examples" / "px4-bridge" / "pyproject.toml"
    deps = tomllib.loads(project.read_text())["project"]["dependencies"]
    assert any(d.startswith("pyserial") for d in deps)


class _Silent:
    """A link on which no heartbeat comes; it counts the slices waited."""

    def __init__(self, stop: threading.Event, stop_after: int) -> None:
        self.waits: list[float] = []
        self.stop, self.stop_after = stop, stop_after

    def wait_heartbeat(self, timeout: float) -> None:
        self.waits.append(timeout)
        if len(self.waits) == self.stop_after:
            self.stop.set()  # as SIGINT or SIGTERM's handler does (common/runtime.py)


def test_the_heartbeat_wait_stops_on_the_stop_event() -> None:
    """pymavlink's wait_heartbeat(timeout=30) held SIGINT and SIGTERM off for 30 s."""
    stop = threading.Event()
    link = _Silent(stop, stop_after=3)
    assert px4_cli.wait_heartbeat(link, stop) is None  # type: ignore[arg-type]
    assert len(link.waits) == 3 and max(link.waits) <= px4_cli.HEARTBEAT_SLICE


def test_the_heartbeat_wait_gives_up_after_its_timeout() -> None:
    stop = threading.Event()
    link = _Silent(stop, stop_after=-1)
    assert px4_cli.wait_heartbeat(link, stop, timeout=0.05, slice_=0.01) is None  # type: ignore[arg-type]
    assert link.waits and not stop.is_set()
