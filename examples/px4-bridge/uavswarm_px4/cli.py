"""``uav-px4-bridge``: one PX4 vehicle as ``vehicle/<id>/measured`` and ``/control``.

Keys from common/keys.py, payloads from common/messages.py: the project's own
modules, so the bridge speaks exactly what uav-world speaks.  Threads: zenoh's
callback applies each control at once; one thread reads MAVLink; the main thread
sends the heartbeat and runs the failsafe.  NOT FLOWN ON A VEHICLE (README.md).
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import threading
import time

import zenoh
from pymavlink import mavutil

from uavswarm.common import messages as msg
from uavswarm.common.keys import Keys
from uavswarm.common.runtime import install_stop_handlers, setup_logging
from uavswarm.common.session import add_network_arguments, open_session, options_from_args
from uavswarm.core.vehicles import load_profile
from uavswarm_px4 import mavlink as mav
from uavswarm_px4.bridge import Bridge, BridgeParams, Request
from uavswarm_px4.frames import ThrustMap

LOG = logging.getLogger("uav-px4-bridge")
TICK = 0.02
"""Period of the failsafe check and of the measurements' publication [s]."""
HEARTBEAT_TIMEOUT = 30.0
"""The longest wait for the autopilot's first heartbeat [s]."""
HEARTBEAT_SLICE = 0.25
"""The heartbeat is waited for in slices this long [s], so that SIGINT or SIGTERM stops the
wait at once: pymavlink's own wait does not look at the stop event."""


class LinkError(Exception):
    """A ``--mavlink`` connection string that pymavlink cannot open: one line for the user."""


def open_link(text: str) -> mavutil.mavfile:
    """The MAVLink connection of ``--mavlink`` ``text``; LinkError naming the flag when it cannot
    be opened (a port out of range, an unknown host, a serial device that does not exist)."""
    try:
        return mavutil.mavlink_connection(text, source_system=255, source_component=191, dialect="common")
    except ImportError as exc:  # pymavlink imports pyserial only for a serial device
        raise LinkError(
            f"--mavlink {text!r}: a serial device, and {exc.name or 'pyserial'} is not installed "
            "(pip install pyserial)"
        ) from None
    except (OSError, ValueError, OverflowError) as exc:  # pyserial's SerialException is an OSError
        raise LinkError(f"--mavlink {text!r}: {exc}") from None


def wait_heartbeat(
    conn: mavutil.mavfile,
    stop: threading.Event,
    timeout: float = HEARTBEAT_TIMEOUT,
    slice_: float = HEARTBEAT_SLICE,
) -> object | None:
    """The autopilot's first heartbeat, or None after ``timeout`` [s] or once ``stop`` is set."""
    deadline = time.monotonic() + timeout
    while not stop.is_set():
        left = deadline - time.monotonic()
        if left <= 0.0:
            return None
        heartbeat: object | None = conn.wait_heartbeat(timeout=min(slice_, left))
        if heartbeat is not None:
            return heartbeat
    return None


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="uav-px4-bridge",
        description="A PX4 vehicle (MAVLink offboard attitude setpoints) as a uav-world vehicle. "
        "Not flown on a vehicle.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--id", type=int, required=True, help="the vehicle's and its agent's id, 1-based")
    p.add_argument("--mavlink", default="udpin:0.0.0.0:14540", help="pymavlink connection string")
    p.add_argument("--hover-thrust", type=float, help="PX4's MPC_THR_HOVER, normalised hover thrust")
    p.add_argument("--mass", type=float, help="mass of the vehicle [kg] (with --max-thrust)")
    p.add_argument("--max-thrust", type=float, help="total thrust at full throttle [N] (with --mass)")
    p.add_argument(
        "--agent-vehicle",
        default="mambo",
        metavar="PROFILE",
        help="the vehicle profile the agent was started with (its --vehicle): the mass it "
        "computes its thrust for",
    )
    p.add_argument(
        "--auto-arm",
        action="store_true",
        help="arm and select OFFBOARD when the agent commands a landed vehicle to take off "
        "(default: the pilot arms and selects OFFBOARD)",
    )
    p.add_argument("--log-level", default="INFO", help="logging level")
    add_network_arguments(p)
    return p


def thrust_map(args: argparse.Namespace) -> ThrustMap:
    """ProfileError (a ValueError) for a bad --agent-vehicle."""
    agent_mass = load_profile(args.agent_vehicle).mass
    if args.hover_thrust is not None:
        return ThrustMap.from_hover_fraction(args.hover_thrust, agent_mass=agent_mass)
    if args.mass is None or args.max_thrust is None:
        raise ValueError("give --hover-thrust, or --mass and --max-thrust")
    return ThrustMap(vehicle_mass=args.mass, max_thrust=args.max_thrust, agent_mass=agent_mass)


class BridgeNode:
    def __init__(self, session: zenoh.Session, keys: Keys, conn: mavutil.mavfile, bridge: Bridge) -> None:
        self.session, self.keys, self.conn, self.bridge = session, keys, conn, bridge
        self._lock = threading.Lock()
        """Guards the bridge and the MAVLink encoder (zenoh's, the reader's and the main thread)."""
        self._start = time.monotonic()
        self._target = (conn.target_system, conn.target_component)
        self._last_heartbeat = 0.0

    def _send(self, m: mav.Message) -> None:
        self.conn.mav.send(m)

    def _send_requests(self, requests: list[Request]) -> None:
        for r in requests:
            LOG.info("asking the autopilot: %s", r.value)
            self._send(mav.request(self.conn.mav, *self._target, r))

    def _on_control(self, sample: zenoh.Sample) -> None:
        try:
            c = msg.decode_control_input(sample.payload.to_bytes())
            msg.check_sender(c.id, self.bridge.params.id)
            if c.u is None or c.tick is not None:
                raise msg.MessageError("a lockstep reply: a real vehicle runs in real time")
        except msg.MessageError as exc:
            LOG.warning("control dropped: %s", exc)
            return
        now = time.monotonic()
        with self._lock:
            sp, requests = self.bridge.on_control(now, c.u)
            ms = int((now - self._start) * 1000.0)
            self._send(mav.attitude_target(self.conn.mav, sp, ms, *self._target))
            self._send_requests(requests)

    def _read(self, stop: threading.Event) -> None:
        while not stop.is_set():
            m = self.conn.recv_match(blocking=True, timeout=0.1)
            if m is None or m.get_srcSystem() != self._target[0]:
                continue
            with self._lock:
                mav.observe(self.bridge.vehicle, m, time.monotonic())

    def run(self, stop: threading.Event) -> int:
        k, s = self.keys, self.session
        vid = self.bridge.params.id
        with self._lock:
            for msg_id, rate in mav.STREAMS.items():
                self._send(mav.message_interval(self.conn.mav, *self._target, msg_id, rate))
        reader = threading.Thread(target=self._read, args=(stop,), name="mavlink", daemon=True)
        reader.start()
        pub = s.declare_publisher(k.vehicle_measured(vid), express=True)
        sub = s.declare_subscriber(k.vehicle_control(vid), self._on_control)
        LOG.info("vehicle %d bridged: swarm %s, autopilot %d/%d", vid, k.swarm, *self._target)
        last_status = None
        try:
            while not stop.wait(TICK):
                now = time.monotonic()
                with self._lock:
                    if now - self._last_heartbeat >= 1.0:
                        self._last_heartbeat = now
                        self._send(mav.heartbeat(self.conn.mav))
                    self._send_requests(self.bridge.tick(now))
                    # t on the swarm's shared clock: every vehicle's must be the same clock.
                    m = self.bridge.measurement(now, time.time())
                if m is not None:
                    pub.put(msg.encode_vehicle_measurement(m))
                    if m.status is not last_status:
                        LOG.info("status %s (autopilot %s)", m.status.value, self.bridge.vehicle.mode)
                        last_status = m.status
        finally:
            sub.undeclare()
            reader.join(timeout=1.0)
        return 0


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    os.environ.setdefault("MAVLINK20", "1")  # MAVLink 2, read when the dialect is set
    try:
        net = options_from_args(args)
        params = BridgeParams(id=args.id, thrust=thrust_map(args), auto_arm=args.auto_arm)
        conn = open_link(args.mavlink)
    except (ValueError, LinkError) as exc:
        parser.error(str(exc))
    setup_logging(f"px4-bridge{args.id}", args.log_level)
    stop = threading.Event()
    install_stop_handlers(stop)
    LOG.info("waiting for the autopilot's heartbeat on %s", args.mavlink)
    if wait_heartbeat(conn, stop) is None:
        conn.close()
        if stop.is_set():
            LOG.info("stopped before the autopilot's heartbeat came")
            return 0
        LOG.error("no heartbeat on %s in %g s", args.mavlink, HEARTBEAT_TIMEOUT)
        return 1
    with open_session(net) as session:
        return BridgeNode(session, Keys(net.swarm), conn, Bridge(params)).run(stop)


if __name__ == "__main__":
    sys.exit(main())
