"""A run as ROS 2 messages in an MCAP file, which Foxglove, PlotJuggler and rosbag2 open.

``RosMapping`` maps the flight log's rows (record/flightlog.py), or rows made from
the live messages, to ROS 2 messages (record/ros2.py); ``McapFile`` writes them
with their ``ros2msg`` schemas and CDR encoding (profile ``ros2``).  Pure apart
from the file: no zenoh.  docs/recording.md lists the topics:

- ``/tf`` (tf2_msgs/TFMessage): ``world`` -> ``uav<i>`` for every vehicle, ground truth;
- ``/uav<i>/pose`` (geometry_msgs/PoseStamped): ground truth;
- ``/uav<i>/odom`` (nav_msgs/Odometry): the agent's measured position and velocity;
- ``/uav<i>/reference`` (geometry_msgs/PointStamped): the reference it tracks;
- ``/uav<i>/phase``, ``/uav<i>/tracking_error`` (std_msgs/Float64): phi_vi [rad] and
  |xi - xi_ref| [m];
- ``/markers/formation``, ``/markers/radio_links``, ``/markers/rho_c``
  (visualization_msgs/MarkerArray): the commanded outline and target, the radio
  links, a circle of radius rho_c around each vehicle;
- ``/events`` (std_msgs/String): formation commands and faults, one JSON object each.

Log time, publish time and header stamps are the run's time (a flight log's
seconds since the scenario's start, a live swarm's world time); each channel
numbers its messages from 1.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import IO, Any

from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
from mcap.writer import CompressionType, Writer

from uavswarm.core.constants import RHO_C
from uavswarm.core.formation import Formation
from uavswarm.core.types import FaultAction
from uavswarm.record import ros2
from uavswarm.record.drawing import colour, outline
from uavswarm.record.flightlog import FlightLog, PhaseRow, StateRow, TruthRow

WORLD = "world"
"""The fixed frame: the world frame of docs/protocol.md (x, y horizontal, z up)."""
TF = "/tf"
EVENTS = "/events"
FORMATION = "/markers/formation"
RADIO_LINKS = "/markers/radio_links"
RHO_C_CIRCLES = "/markers/rho_c"
MARKER_PERIOD = 0.1
"""The radio links and rho_c circles are drawn every this long [s of the run] (truth comes at 50 Hz)."""
UNKNOWN_VELOCITY = (math.nan, math.nan, math.nan)
"""The twist of an odometry whose source kept no velocity (a flight log's agent states)."""
_GREY = (0.47, 0.47, 0.47, 1.0)
_BLACK = (0.0, 0.0, 0.0, 1.0)
_LINK = (0.24, 0.63, 1.0, 1.0)
_RED = (0.86, 0.0, 0.0, 1.0)


def frame(vehicle_id: int) -> str:
    """The vehicle's TF frame, a child of ``world``."""
    return f"uav{vehicle_id}"


def topic(vehicle_id: int, name: str) -> str:
    """One of the vehicle's topics, in its own namespace."""
    return f"/uav{vehicle_id}/{name}"


MAX_LOG_TIME = float(2**31 - 1)
"""The latest time a ROS 2 stamp holds [s]: builtin_interfaces/Time's seconds are an int32."""


def nanoseconds(t: float) -> int:
    """A time on the run's clock [s] as MCAP's and ROS's nanoseconds (never negative)."""
    if not 0.0 <= t <= MAX_LOG_TIME:
        raise ValueError(f"a log time must be within 0 .. {MAX_LOG_TIME:.0f} s, got {t}")
    return round(t * 1e9)


@dataclass(frozen=True, slots=True)
class RosMessage:
    topic: str
    type: str
    """Its ROS 2 type, "pkg/msg/Name"."""
    t: float
    """Log time [s, the run's clock]."""
    data: bytes
    """CDR."""


def _circle(centre: tuple[float, float, float], radius: float, points: int = 32) -> tuple[ros2.Vec3, ...]:
    x, y, z = centre
    return tuple(
        (x + radius * math.cos(2 * math.pi * k / points), y + radius * math.sin(2 * math.pi * k / points), z)
        for k in range(points + 1)
    )


def _rgba(vehicle_id: int) -> ros2.RGBA:
    r, g, b = colour(vehicle_id)
    return (r / 255, g / 255, b / 255, 1.0)


class RosMapping:
    """Run rows to ROS 2 messages. It keeps what spans rows: the formation shown last and
    when the radio links and rho_c circles were last drawn."""

    def __init__(self) -> None:
        self.epoch = 0
        """The epoch of the formation drawn last; 0: none yet."""
        self._markers_at = -math.inf

    def truth(self, row: TruthRow) -> list[RosMessage]:
        """The vehicles' ground truth: /tf, each /uav<i>/pose and, every MARKER_PERIOD, the markers."""
        ns = nanoseconds(row.t)
        out = [
            RosMessage(
                TF,
                ros2.TF_MESSAGE,
                row.t,
                ros2.tf_message(ns, WORLD, [(frame(v[0]), (v[1], v[2], v[3])) for v in row.vehicles]),
            )
        ]
        out += [
            RosMessage(topic(i, "pose"), ros2.POSE_STAMPED, row.t, ros2.pose_stamped(ns, WORLD, (x, y, z)))
            for i, x, y, z, _ in row.vehicles
        ]
        if row.t - self._markers_at >= MARKER_PERIOD - 1e-9:
            self._markers_at = row.t
            out += [self._links(row, ns), self._rho_c(row, ns)]
        return out

    def _links(self, row: TruthRow, ns: int) -> RosMessage:
        pos = {v[0]: (v[1], v[2], v[3]) for v in row.vehicles}
        points = tuple(p for a, b in row.links if a in pos and b in pos for p in (pos[a], pos[b]))
        # An empty line list is not drawable: no link is a deleted marker.
        action = ros2.MarkerAction.ADD if points else ros2.MarkerAction.DELETE
        marker = ros2.Marker(
            "radio_links",
            0,
            ros2.MarkerType.LINE_LIST,
            _LINK,
            (0.006, 0.0, 0.0),
            points=points,
            action=action,
        )
        return RosMessage(RADIO_LINKS, ros2.MARKER_ARRAY, row.t, ros2.marker_array(ns, WORLD, [marker]))

    def _rho_c(self, row: TruthRow, ns: int) -> RosMessage:
        """A circle of radius rho_c around each vehicle, red while another flying one is inside it."""
        flying = [(v[1], v[2], v[3]) for v in row.vehicles if v[4] == "flying"]
        markers = []
        for i, x, y, z, status in row.vehicles:
            # ``flying`` holds the vehicle itself too: another one inside makes two.
            close = status == "flying" and sum(math.dist((x, y, z), p) < RHO_C for p in flying) > 1
            markers.append(
                ros2.Marker(
                    "rho_c",
                    i,
                    ros2.MarkerType.LINE_STRIP,
                    _RED if close else _rgba(i),
                    (0.004, 0.0, 0.0),
                    points=_circle((x, y, z), RHO_C),
                )
            )
        return RosMessage(RHO_C_CIRCLES, ros2.MARKER_ARRAY, row.t, ros2.marker_array(ns, WORLD, markers))

    def state(self, row: StateRow, velocity: ros2.Vec3 = UNKNOWN_VELOCITY) -> list[RosMessage]:
        """An agent's state: its odometry, reference, phase and tracking error."""
        ns, i = nanoseconds(row.t), row.id
        return [
            RosMessage(
                topic(i, "odom"), ros2.ODOMETRY, row.t, ros2.odometry(ns, WORLD, frame(i), row.pos, velocity)
            ),
            RosMessage(
                topic(i, "reference"), ros2.POINT_STAMPED, row.t, ros2.point_stamped(ns, WORLD, row.ref)
            ),
            RosMessage(topic(i, "phase"), ros2.FLOAT64, row.t, ros2.float64(row.phase)),
            RosMessage(
                topic(i, "tracking_error"), ros2.FLOAT64, row.t, ros2.float64(math.dist(row.pos, row.ref))
            ),
        ]

    def formation(self, t: float, formation: Formation, epoch: int) -> list[RosMessage]:
        """The commanded outline and target, once per epoch newer than the one drawn."""
        if epoch <= self.epoch:
            return []
        self.epoch = epoch
        tx, ty = formation.target
        markers = [
            ros2.Marker(
                "formation",
                0,
                ros2.MarkerType.LINE_STRIP,
                _GREY,
                (0.005, 0.0, 0.0),
                points=tuple(outline(formation)),
            ),
            ros2.Marker(
                "target", 0, ros2.MarkerType.SPHERE, _BLACK, (0.06, 0.06, 0.06), position=(tx, ty, 0.0)
            ),
        ]
        return [
            RosMessage(FORMATION, ros2.MARKER_ARRAY, t, ros2.marker_array(nanoseconds(t), WORLD, markers))
        ]


def event(t: float, kind: str, text: str, **fields: Any) -> RosMessage:
    """An /events message: {"kind": ..., "text": ..., ...fields} as JSON."""
    return RosMessage(EVENTS, ros2.STRING, t, ros2.string(json.dumps({"kind": kind, "text": text, **fields})))


def formation_fields(formation: Formation, epoch: int) -> dict[str, Any]:
    """A formation command as an event's fields (docs/protocol.md's command/formation)."""
    return {
        "epoch": epoch,
        "shape": formation.shape.value,
        "radius": formation.radius,
        "alpha": formation.alpha,
        "target": list(formation.target),
        "altitude": formation.altitude,
    }


def _fault(label: str) -> dict[str, Any] | None:
    """The action and id of a fault phase's label, "fail 2" (operator/scenario.py)."""
    words = label.split()
    actions = {a.value for a in FaultAction}
    if len(words) == 2 and words[0] in actions and words[1].isdigit():
        return {"action": words[0], "id": int(words[1])}
    return None


def _flight_event(t: float, text: str, starts: Mapping[float, tuple[PhaseRow, bool]]) -> RosMessage:
    """An event of the flight log; the phase it opened, if any, says which kind."""
    opened = starts.get(t)
    if opened is not None:
        phase, new_epoch = opened
        if new_epoch:
            return event(t, "formation", text, **formation_fields(phase.formation, phase.epoch))
        fault = _fault(phase.label)
        if fault is not None:
            return event(t, "fault", text, **fault)
    return event(t, "note", text)


def flight_messages(flight: FlightLog) -> list[RosMessage]:
    """Every row of the flight log as ROS 2 messages, in time order. Rows before the
    run's start (t < 0: an agent state measured just before it) are left out: MCAP's
    log times are unsigned."""
    starts: dict[float, tuple[PhaseRow, bool]] = {}
    previous = 0
    for p in flight.phases:
        starts.setdefault(p.start, (p, p.epoch != previous))
        previous = p.epoch
    rows: list[tuple[float, int, Any]] = []
    rows += [(p.start, 0, p) for p in flight.phases]
    rows += [(t, 1, text) for t, text in flight.events]
    rows += [(r.t, 2, r) for r in flight.truth]
    rows += [(s.t, 3, s) for s in flight.states]
    rows.sort(key=lambda e: (e[0], e[1]))
    mapping = RosMapping()
    out: list[RosMessage] = []
    for t, _, row in rows:
        if t < 0.0:
            continue
        if isinstance(row, PhaseRow):
            out += mapping.formation(t, row.formation, row.epoch)
        elif isinstance(row, str):
            out.append(_flight_event(t, row, starts))
        elif isinstance(row, TruthRow):
            out += mapping.truth(row)
        else:
            out += mapping.state(row)
    return out


def _library() -> str:
    try:
        return f"uavswarm {version('uavswarm')}"
    except PackageNotFoundError:  # pragma: no cover - run from a source tree without installing
        return "uavswarm"


class McapFile:
    """ROS 2 messages written to an MCAP stream as they come (zstd chunks, with the
    summary and indexes on ``finish``). Use as a context manager."""

    def __init__(self, stream: IO[bytes], *, metadata: Mapping[str, str] | None = None) -> None:
        self._writer = Writer(stream, compression=CompressionType.ZSTD)
        self._writer.start(profile=Profile.ROS2, library=_library())
        if metadata:
            self._writer.add_metadata("uavswarm", dict(metadata))
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.counts: Counter[str] = Counter()
        """Messages written, by topic (the last one's sequence number)."""
        self.span: tuple[float, float] | None = None
        """The first and last log time written [s]."""
        self._finished = False

    def _channel(self, m: RosMessage) -> int:
        schema = self._schemas.get(m.type)
        if schema is None:
            schema = self._writer.register_schema(
                name=m.type, encoding=SchemaEncoding.ROS2, data=ros2.definition(m.type).encode()
            )
            self._schemas[m.type] = schema
        channel = self._writer.register_channel(
            topic=m.topic, message_encoding=MessageEncoding.CDR, schema_id=schema
        )
        self._channels[m.topic] = channel
        return channel

    def write(self, m: RosMessage) -> None:
        channel = self._channels.get(m.topic)
        if channel is None:
            channel = self._channel(m)
        self.counts[m.topic] += 1
        ns = nanoseconds(m.t)
        self._writer.add_message(
            channel_id=channel, log_time=ns, publish_time=ns, sequence=self.counts[m.topic], data=m.data
        )
        first, last = self.span or (m.t, m.t)
        self.span = (min(first, m.t), max(last, m.t))

    def write_all(self, messages: Iterable[RosMessage]) -> None:
        for m in messages:
            self.write(m)

    def finish(self) -> None:
        if not self._finished:
            self._finished = True
            self._writer.finish()

    def __enter__(self) -> McapFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.finish()


def write_flight(flight: FlightLog, path: Path) -> McapFile:
    """The flight log as an MCAP file at ``path``; raises OSError when it cannot be written,
    ValueError (before writing) when a row's time is not a number."""
    messages = flight_messages(flight)
    with path.open("wb") as stream, McapFile(stream, metadata={"scenario": flight.scenario}) as out:
        out.write_all(messages)
    return out
