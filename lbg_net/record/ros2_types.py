"""lbg messages as ROS 2 messages: which type each becomes, field by field, in which
frame, and their CDR. One module for the exporter and the ROS 2 bridge.

| lbg message | ROS 2 topic(s) (``/`` + the lbg key) | type |
|---|---|---|
| WheelPedalState | ``<key>``, ``<key>/extras`` | sensor_msgs/msg/JointState (joints ``steer``, ``pedal``), lbg_msgs/msg/WheelPedalStateExtras |
| StylusState | ``<key>``, ``<key>/extras`` | sensor_msgs/msg/JointState (joints ``x``, ``y``, ``z`` of the tool tip), lbg_msgs/msg/StylusStateExtras |
| RobotState | ``<key>``, ``<key>/extras`` | nav_msgs/msg/Odometry (``odom`` -> ``base_link``), lbg_msgs/msg/RobotStateExtras |
| UltrasonicReading | ``<key>``, ``<key>/extras`` | sensor_msgs/msg/Range, lbg_msgs/msg/UltrasonicReadingExtras |
| DriveCommand | ``<key>``, ``<key>/extras`` | geometry_msgs/msg/Twist, lbg_msgs/msg/DriveCommandExtras |
| ImpedanceCommand, StylusImpedanceCommand, Similarity, Setpoints, Health | ``<key>`` | lbg_msgs/msg/<same name> |
| ParamChange, EstopEngage, EstopRelease, EstopState, StudyTrial | ``<key>`` | lbg_msgs/msg/<same name>: a header, then every field in order (:data:`MIRRORED`) |
| any other (a type without a mapping yet) | ``<key>`` | lbg_msgs/msg/LbgMessage: schema, version, seq, stamp_s and every field as JSON (:data:`FALLBACK`) |

Every header's ``stamp`` is the message's publish time on the wall clock (the
recording's publish time, see docs/recording.md); the sender's own ``stamp_s``
(monotonic) and ``seq`` are fields of the lbg_msgs types. A standard type's
``extras`` topic carries the same header, ``seq``, ``stamp_s`` and every lbg field
the standard type has no slot for, so nothing is lost. Frames (REP 103/105): the
robot's pose in ``odom`` (x forward at the start, y left, z up; heading + is
counter-clockwise), its twist in ``base_link``; the ultrasonic reading in
``ultrasonic``; the wheel/pedal joints in ``wheel``; the stylus in its device frame
``phantom``. Covariances are not known: all zero. The lbg_msgs definitions are the
``.msg`` files beside this module (``lbg_net/record/msg``).

Every message type of the catalog (``lbg_net.bus.messages.REGISTRY``) has a mapping of
its own (:func:`has_mapping`; tests/record/test_catalog_export.py checks each one,
field by field, through mcap-ros2-support and rosbags). A type added later without
one is not an error: it is exported as ``lbg_msgs/msg/LbgMessage`` (the generic
fallback, docs/recording.md), lossless but opaque to ROS tools that do not parse JSON.

CDR: :func:`typestore` is rosbags' ROS 2 (Jazzy) typestore with lbg_msgs registered,
:func:`to_ros` builds its message objects, and :func:`ros2msg` gives the schema text
MCAP's ``ros2msg`` encoding wants. Serialising through the typestore costs ~50 µs a
message in pure Python, a third of the exporter's budget at the full setup's
1.9 kHz, so :func:`cdr_encoder` packs the same bytes straight from the lbg message
with ``struct``; the tests check both give identical bytes for every type.
"""

from __future__ import annotations

import math
import struct
import threading
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources

from lbg_net.bus import messages as m
from lbg_net.bus.wire import field_specs, json_fields

PACKAGE = "lbg_msgs"
EXTRAS = "/extras"
#: REP 105 frames and the devices' own
ODOM_FRAME, BASE_FRAME = "odom", "base_link"
WHEEL_FRAME, STYLUS_FRAME, ULTRASONIC_FRAME = "wheel", "phantom", "ultrasonic"
ULTRASOUND = 0  # sensor_msgs/Range.radiation_type

_LOCK = threading.Lock()
_STORE = None


def custom_definitions() -> dict[str, str]:
    """``lbg_msgs/msg/<Name>`` -> the text of its shipped .msg file."""
    folder = resources.files("lbg_net.record") / "msg"
    return {f"{PACKAGE}/msg/{p.name[:-4]}": p.read_text() for p in folder.iterdir() if p.name.endswith(".msg")}


def typestore():
    """rosbags' ROS 2 Jazzy typestore (shared with :mod:`lbg_net.ros2`) with lbg_msgs added."""
    global _STORE
    with _LOCK:
        if _STORE is None:
            from rosbags.typesys import get_types_from_msg

            from lbg_net.ros2.node import typestore as ros2_typestore

            store = ros2_typestore()
            types = {}
            for name, text in custom_definitions().items():
                types.update(get_types_from_msg(text, name))
            store.register(types)
            _STORE = store
        return _STORE


def ros2msg(typename: str) -> str:
    """The ``ros2msg`` schema text of ``typename``: its definition, then each type it uses."""
    return typestore().generate_msgdef(typename, ros_version=2)[0]


def topic_name(key: str) -> str:
    """The ROS 2 topic of an lbg key: ``lbg/rig1/wheel/state`` -> ``/lbg/rig1/wheel/state``."""
    return "/" + key


@dataclass(frozen=True)
class RosChannel:
    """One ROS 2 topic an lbg message becomes: ``suffix`` after the topic name of its key."""

    suffix: str
    typename: str


def channels(cls: type[m.Message]) -> tuple[RosChannel, ...]:
    """The ROS 2 topics (in order) a message of ``cls`` becomes (the generic fallback's
    one ``lbg_msgs/msg/LbgMessage`` topic for a type without a mapping)."""
    return _CHANNELS.get(cls, _FALLBACK_CHANNELS)


def has_mapping(cls: type[m.Message]) -> bool:
    """True if ``cls`` has a ROS 2 mapping of its own (not the generic fallback)."""
    return cls in _CHANNELS


def _split_ns(ns: int) -> tuple[int, int]:
    return ns // 1_000_000_000, ns % 1_000_000_000


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``yaw`` about z."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def range_of(msg: m.UltrasonicReading) -> float:
    """``Range.range``: the distance, or +inf when nothing is in range (REP 117)."""
    return msg.distance_m if msg.valid else math.inf


# --------------------------------------------------------------------------- message objects


def to_ros(msg: m.Message, stamp_ns: int) -> list:
    """The rosbags message objects of ``msg`` (one per :func:`channels` entry), headers
    stamped ``stamp_ns`` (wall clock, ns)."""
    return _BUILDERS.get(type(msg), _fallback)(typestore().types, msg, stamp_ns)


def _header(T, stamp_ns: int, frame: str):
    sec, nsec = _split_ns(stamp_ns)
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame)


def _f64(values) -> object:
    import numpy as np

    return np.array(values, dtype=np.float64)


def _joint_state(T, h, names, pos, vel, eff):
    return T["sensor_msgs/msg/JointState"](header=h, name=list(names), position=_f64(pos), velocity=_f64(vel),
                                           effort=_f64(eff))


def _wheel(T, msg: m.WheelPedalState, ns: int):
    h = _header(T, ns, WHEEL_FRAME)
    return [_joint_state(T, h, ("steer", "pedal"), (msg.steer_rad, msg.pedal_rad),
                         (msg.steer_rate_rad_s, msg.pedal_rate_rad_s), (msg.steer_torque_nm, msg.pedal_torque_nm)),
            T[f"{PACKAGE}/msg/WheelPedalStateExtras"](header=h, seq=msg.seq, stamp_s=msg.stamp_s, fault=msg.fault,
                                                      steer_tank_j=msg.steer_tank_j, pedal_tank_j=msg.pedal_tank_j)]


def _stylus(T, msg: m.StylusState, ns: int):
    h = _header(T, ns, STYLUS_FRAME)
    names = ("x", "y", "z")[: len(msg.position_m)]
    return [_joint_state(T, h, names, msg.position_m, msg.velocity_m_s, msg.force_n),
            T[f"{PACKAGE}/msg/StylusStateExtras"](header=h, seq=msg.seq, stamp_s=msg.stamp_s, buttons=msg.buttons,
                                                  fault=msg.fault, tank_j=msg.tank_j)]


def _robot(T, msg: m.RobotState, ns: int):
    import numpy as np

    g = "geometry_msgs/msg/"
    h = _header(T, ns, ODOM_FRAME)
    qx, qy, qz, qw = yaw_quaternion(msg.heading_rad)
    pose = T[g + "Pose"](position=T[g + "Point"](x=msg.x_m, y=msg.y_m, z=0.0),
                         orientation=T[g + "Quaternion"](x=qx, y=qy, z=qz, w=qw))
    twist = T[g + "Twist"](linear=T[g + "Vector3"](x=msg.linear_m_s, y=0.0, z=0.0),
                           angular=T[g + "Vector3"](x=0.0, y=0.0, z=msg.angular_rad_s))
    odom = T["nav_msgs/msg/Odometry"](
        header=h, child_frame_id=BASE_FRAME,
        pose=T[g + "PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=T[g + "TwistWithCovariance"](twist=twist, covariance=np.zeros(36)))
    extras = T[f"{PACKAGE}/msg/RobotStateExtras"](
        header=h, seq=msg.seq, stamp_s=msg.stamp_s, heading_rad=msg.heading_rad,
        wheel_left_rad_s=msg.wheel_left_rad_s, wheel_right_rad_s=msg.wheel_right_rad_s, collision=msg.collision,
        collisions=msg.collisions, finished=msg.finished, stop_reason=msg.stop_reason)
    return [odom, extras]


def _ultrasonic(T, msg: m.UltrasonicReading, ns: int):
    h = _header(T, ns, ULTRASONIC_FRAME)
    rng = T["sensor_msgs/msg/Range"](header=h, radiation_type=ULTRASOUND, field_of_view=0.0, min_range=0.0,
                                     max_range=msg.range_m, range=range_of(msg), variance=0.0)
    extras = T[f"{PACKAGE}/msg/UltrasonicReadingExtras"](header=h, seq=msg.seq, stamp_s=msg.stamp_s,
                                                         distance_m=msg.distance_m, angle_rad=msg.angle_rad,
                                                         valid=msg.valid)
    return [rng, extras]


def _drive(T, msg: m.DriveCommand, ns: int):
    g = "geometry_msgs/msg/"
    twist = T[g + "Twist"](linear=T[g + "Vector3"](x=msg.linear_m_s, y=0.0, z=0.0),
                           angular=T[g + "Vector3"](x=0.0, y=0.0, z=msg.angular_rad_s))
    return [twist, T[f"{PACKAGE}/msg/DriveCommandExtras"](header=_header(T, ns, BASE_FRAME), seq=msg.seq,
                                                          stamp_s=msg.stamp_s)]


def _impedance(T, msg: m.ImpedanceCommand, ns: int):
    return [T[f"{PACKAGE}/msg/ImpedanceCommand"](
        header=_header(T, ns, WHEEL_FRAME), seq=msg.seq, stamp_s=msg.stamp_s, axis=msg.axis, stiffness=msg.stiffness,
        damping=msg.damping, setpoint_rad=msg.setpoint_rad, setpoint_rate_rad_s=msg.setpoint_rate_rad_s,
        force_limit=msg.force_limit, valid_until_s=msg.valid_until_s)]


def _stylus_impedance(T, msg: m.StylusImpedanceCommand, ns: int):
    p = msg.path_m
    path = [T["geometry_msgs/msg/Point"](x=p[i], y=p[i + 1], z=p[i + 2]) for i in range(0, len(p) - 2, 3)]
    return [T[f"{PACKAGE}/msg/StylusImpedanceCommand"](
        header=_header(T, ns, STYLUS_FRAME), seq=msg.seq, stamp_s=msg.stamp_s, stiffness=msg.stiffness,
        damping=msg.damping, force_limit=msg.force_limit, valid_until_s=msg.valid_until_s, path=path)]


def _similarity(T, msg: m.Similarity, ns: int):
    return [T[f"{PACKAGE}/msg/Similarity"](header=_header(T, ns, ""), seq=msg.seq, stamp_s=msg.stamp_s,
                                           models=list(msg.models), scores=_f64(msg.scores),
                                           stiffness=msg.stiffness, damping=msg.damping)]


def _setpoints(T, msg: m.Setpoints, ns: int):
    return [T[f"{PACKAGE}/msg/Setpoints"](header=_header(T, ns, ""), seq=msg.seq, stamp_s=msg.stamp_s,
                                          steer_rad=msg.steer_rad, steer_rate_rad_s=msg.steer_rate_rad_s,
                                          pedal_rad=msg.pedal_rad, pedal_rate_rad_s=msg.pedal_rate_rad_s)]


def _health(T, msg: m.Health, ns: int):
    import numpy as np

    keys = sorted(msg.rejected)
    return [T[f"{PACKAGE}/msg/Health"](
        header=_header(T, ns, ""), seq=msg.seq, stamp_s=msg.stamp_s, service=msg.service, state=msg.state,
        rate_hz=msg.rate_hz, cycles=msg.cycles, late_cycles=msg.late_cycles, max_late_s=msg.max_late_s,
        p99_late_s=msg.p99_late_s, rejected_keys=keys,
        rejected_counts=np.array([msg.rejected[k] for k in keys], dtype=np.uint64), detail=msg.detail)]


#: types whose lbg_msgs type is a header, then every field in order (uint64 ints, float64
#: floats, float64[] / string[] tuples): built and packed from their field specs
MIRRORED: tuple[type[m.Message], ...] = (m.ParamChange, m.EstopEngage, m.EstopRelease, m.EstopState, m.StudyTrial)
#: the generic fallback's type, for an lbg type without a mapping of its own
FALLBACK = f"{PACKAGE}/msg/LbgMessage"


def _ros_value(tp, v):
    return _f64(v) if tp == tuple[float, ...] else list(v) if tp == tuple[str, ...] else v


def _mirror(T, msg: m.Message, ns: int):
    cls = type(msg)
    d = msg.__dict__
    return [T[f"{PACKAGE}/msg/{cls.__name__}"](header=_header(T, ns, ""),
                                               **{s.name: _ros_value(s.type, d[s.name]) for s in field_specs(cls)})]


def _fields_json(msg: m.Message) -> str:
    import json

    return json.dumps(json_fields(msg), allow_nan=False, separators=(",", ":"))


def _fallback(T, msg: m.Message, ns: int):
    return [T[FALLBACK](header=_header(T, ns, ""), schema=msg.SCHEMA, version=msg.VERSION, seq=msg.seq,
                        stamp_s=msg.stamp_s, fields_json=_fields_json(msg))]


_BUILDERS: dict[type[m.Message], Callable] = {
    m.WheelPedalState: _wheel, m.StylusState: _stylus, m.RobotState: _robot, m.UltrasonicReading: _ultrasonic,
    m.DriveCommand: _drive, m.ImpedanceCommand: _impedance, m.StylusImpedanceCommand: _stylus_impedance,
    m.Similarity: _similarity, m.Setpoints: _setpoints, m.Health: _health,
    **{cls: _mirror for cls in MIRRORED},
}


def _standard(cls: type[m.Message], typename: str) -> tuple[RosChannel, ...]:
    return RosChannel("", typename), RosChannel(EXTRAS, f"{PACKAGE}/msg/{cls.__name__}Extras")


_CHANNELS: dict[type[m.Message], tuple[RosChannel, ...]] = {
    m.WheelPedalState: _standard(m.WheelPedalState, "sensor_msgs/msg/JointState"),
    m.StylusState: _standard(m.StylusState, "sensor_msgs/msg/JointState"),
    m.RobotState: _standard(m.RobotState, "nav_msgs/msg/Odometry"),
    m.UltrasonicReading: _standard(m.UltrasonicReading, "sensor_msgs/msg/Range"),
    m.DriveCommand: _standard(m.DriveCommand, "geometry_msgs/msg/Twist"),
    **{cls: (RosChannel("", f"{PACKAGE}/msg/{cls.__name__}"),)
       for cls in (m.ImpedanceCommand, m.StylusImpedanceCommand, m.Similarity, m.Setpoints, m.Health, *MIRRORED)},
}
_FALLBACK_CHANNELS = (RosChannel("", FALLBACK),)


# --------------------------------------------------------------------------- CDR, packed directly

_CDR_LE = b"\x00\x01\x00\x00"  # encapsulation: CDR, little endian
_U32 = struct.Struct("<I").pack
_U64 = struct.Struct("<Q").pack
_F32 = struct.Struct("<f").pack


class _Cdr:
    """A CDR (XCDR1, little-endian) buffer: primitives aligned to their size, counted
    from the end of the 4-byte encapsulation header."""

    __slots__ = ("b",)

    def __init__(self) -> None:
        self.b = bytearray(_CDR_LE)

    def pad(self, n: int) -> None:
        r = (len(self.b) - 4) % n
        if r:
            self.b += bytes(n - r)

    def header(self, stamp_ns: int, frame: str) -> None:
        self.pad(4)
        sec, nsec = _split_ns(stamp_ns)
        self.b += struct.pack("<iI", sec, nsec)
        self.string(frame)

    def string(self, s: str) -> None:
        raw = s.encode()
        self.pad(4)
        self.b += _U32(len(raw) + 1)
        self.b += raw
        self.b += b"\x00"

    def strings(self, items) -> None:
        self.pad(4)
        self.b += _U32(len(items))
        for s in items:
            self.string(s)

    def f64s(self, fmt: str, *values: float) -> None:
        """Consecutive float64 fields (``fmt`` is ``"<" + "d" * n``)."""
        self.pad(8)
        self.b += struct.pack(fmt, *values)

    def seq8(self, code: str, values) -> None:
        """A sequence of 8-byte items (``d`` float64, ``Q`` uint64): count, then items aligned."""
        self.pad(4)
        self.b += _U32(len(values))
        if values:
            self.pad(8)
            self.b += struct.pack(f"<{len(values)}{code}", *values)

    def f64seq(self, values) -> None:
        self.seq8("d", values)

    def u32(self, v: int) -> None:
        self.pad(4)
        self.b += _U32(v)

    def bool(self, v: bool) -> None:
        self.b += b"\x01" if v else b"\x00"

    def u64(self, v: int) -> None:
        self.pad(8)
        self.b += _U64(v)

    def envelope(self, msg: m.Message) -> None:
        """``uint64 seq`` and ``float64 stamp_s`` after a header."""
        self.pad(8)
        self.b += struct.pack("<Qd", msg.seq, msg.stamp_s)

    def done(self) -> bytes:
        return bytes(self.b)


class _Layout:
    """A CDR message whose layout is fixed (constant strings, fixed-length arrays), compiled
    into one ``struct`` call: ``pack(*values)`` with the constants and padding built in."""

    def __init__(self) -> None:
        self.fmt: list[str] = ["<"]
        self.params: list[str] = []
        self.args: list[str] = []
        self.env: dict[str, object] = {}
        self.at = 0  # offset after the encapsulation header

    def _pad(self, n: int) -> None:
        r = self.at % n
        if r:
            self.fmt.append(f"{n - r}x")
            self.at += n - r

    def const(self, raw: bytes) -> _Layout:
        name = f"_c{len(self.env)}"
        self.env[name] = raw
        self.fmt.append(f"{len(raw)}s")
        self.args.append(name)
        self.at += len(raw)
        return self

    def values(self, code: str, size: int, n: int = 1) -> _Layout:
        self._pad(size)
        self.fmt.append(f"{n}{code}")
        for _ in range(n):
            name = f"v{len(self.params)}"
            self.params.append(name)
            self.args.append(name)
        self.at += n * size
        return self

    def string(self, s: str) -> _Layout:
        self._pad(4)
        raw = s.encode()
        return self.const(_U32(len(raw) + 1) + raw + b"\x00")

    def header(self, frame: str) -> _Layout:
        return self.values("i", 4).values("I", 4).string(frame)

    def strings(self, items) -> _Layout:
        self._pad(4)
        self.const(_U32(len(items)))
        for s in items:
            self.string(s)
        return self

    def f64seq(self, n: int) -> _Layout:
        self._pad(4)
        self.const(_U32(n))
        return self.values("d", 8, n) if n else self

    def align(self, n: int) -> _Layout:
        self._pad(n)
        return self

    def compile(self) -> Callable[..., bytes]:
        """``pack(v0, v1, ...)`` -> the CDR bytes (encapsulation header included)."""
        self.env["_pack"] = struct.Struct("".join(self.fmt)).pack
        self.env["_head"] = _CDR_LE
        src = f"def pack({', '.join(self.params)}):\n    return _head + _pack({', '.join(self.args)})"
        exec(src, self.env)  # noqa: S102 - source built above from our own names
        return self.env["pack"]


def _joint_state_layout(frame: str, names: tuple[str, ...]):
    n = len(names)
    return _Layout().header(frame).strings(names).f64seq(n).f64seq(n).f64seq(n).compile()


_WHEEL_JS = _joint_state_layout(WHEEL_FRAME, ("steer", "pedal"))
_WHEEL_EXTRAS = (_Layout().header(WHEEL_FRAME).values("Q", 8).values("d", 8).values("Q", 8).values("d", 8, 2)
                 .compile())
_STYLUS_JS = _joint_state_layout(STYLUS_FRAME, ("x", "y", "z"))
_STYLUS_EXTRAS = (_Layout().header(STYLUS_FRAME).values("Q", 8).values("d", 8).values("Q", 8, 2).values("d", 8)
                  .compile())
_ZERO36 = bytes(36 * 8)
_ODOMETRY = (_Layout().header(ODOM_FRAME).string(BASE_FRAME).values("d", 8, 7).const(_ZERO36)
             .values("d", 8, 6).const(_ZERO36).compile())
#: up to the stop_reason string, whose length varies: aligned for its length field
_ROBOT_EXTRAS_HEAD = (_Layout().header(ODOM_FRAME).values("Q", 8).values("d", 8, 4).values("?", 1)
                      .values("Q", 8).values("?", 1).align(4).compile())
_RANGE = _Layout().header(ULTRASONIC_FRAME).const(bytes((ULTRASOUND,))).values("f", 4, 5).compile()
_ULTRASONIC_EXTRAS = (_Layout().header(ULTRASONIC_FRAME).values("Q", 8).values("d", 8, 3).values("?", 1)
                      .compile())
_TWIST = _Layout().values("d", 8, 6).compile()
_DRIVE_EXTRAS = _Layout().header(BASE_FRAME).values("Q", 8).values("d", 8).compile()
_SETPOINTS = _Layout().header("").values("Q", 8).values("d", 8, 5).compile()


def _cdr_wheel(msg: m.WheelPedalState, ns: int) -> list[bytes]:
    sec, nsec = divmod(ns, 1_000_000_000)
    return [_WHEEL_JS(sec, nsec, msg.steer_rad, msg.pedal_rad, msg.steer_rate_rad_s, msg.pedal_rate_rad_s,
                      msg.steer_torque_nm, msg.pedal_torque_nm),
            _WHEEL_EXTRAS(sec, nsec, msg.seq, msg.stamp_s, msg.fault, msg.steer_tank_j, msg.pedal_tank_j)]


def _cdr_stylus(msg: m.StylusState, ns: int) -> list[bytes]:
    sec, nsec = divmod(ns, 1_000_000_000)
    p, v, f = msg.position_m, msg.velocity_m_s, msg.force_n
    if len(p) == len(v) == len(f) == 3:
        js = _STYLUS_JS(sec, nsec, *p, *v, *f)
    else:  # not the usual three axes: the general writer
        c = _Cdr()
        c.header(ns, STYLUS_FRAME)
        c.strings(("x", "y", "z")[: len(p)])
        c.f64seq(p)
        c.f64seq(v)
        c.f64seq(f)
        js = c.done()
    return [js, _STYLUS_EXTRAS(sec, nsec, msg.seq, msg.stamp_s, msg.buttons, msg.fault, msg.tank_j)]


def _cdr_robot(msg: m.RobotState, ns: int) -> list[bytes]:
    sec, nsec = divmod(ns, 1_000_000_000)
    odom = _ODOMETRY(sec, nsec, msg.x_m, msg.y_m, 0.0, *yaw_quaternion(msg.heading_rad), msg.linear_m_s, 0.0, 0.0,
                     0.0, 0.0, msg.angular_rad_s)
    reason = msg.stop_reason.encode()
    extras = (_ROBOT_EXTRAS_HEAD(sec, nsec, msg.seq, msg.stamp_s, msg.heading_rad, msg.wheel_left_rad_s,
                                 msg.wheel_right_rad_s, msg.collision, msg.collisions, msg.finished)
              + _U32(len(reason) + 1) + reason + b"\x00")
    return [odom, extras]


def _cdr_ultrasonic(msg: m.UltrasonicReading, ns: int) -> list[bytes]:
    sec, nsec = divmod(ns, 1_000_000_000)
    return [_RANGE(sec, nsec, 0.0, 0.0, msg.range_m, range_of(msg), 0.0),
            _ULTRASONIC_EXTRAS(sec, nsec, msg.seq, msg.stamp_s, msg.distance_m, msg.angle_rad, msg.valid)]


def _cdr_drive(msg: m.DriveCommand, ns: int) -> list[bytes]:
    sec, nsec = divmod(ns, 1_000_000_000)
    return [_TWIST(msg.linear_m_s, 0.0, 0.0, 0.0, 0.0, msg.angular_rad_s),
            _DRIVE_EXTRAS(sec, nsec, msg.seq, msg.stamp_s)]


def _cdr_impedance(msg: m.ImpedanceCommand, ns: int) -> list[bytes]:
    c = _Cdr()
    c.header(ns, WHEEL_FRAME)
    c.envelope(msg)
    c.string(msg.axis)
    c.f64s("<6d", msg.stiffness, msg.damping, msg.setpoint_rad, msg.setpoint_rate_rad_s, msg.force_limit,
           msg.valid_until_s)
    return [c.done()]


def _cdr_stylus_impedance(msg: m.StylusImpedanceCommand, ns: int) -> list[bytes]:
    c = _Cdr()
    c.header(ns, STYLUS_FRAME)
    c.envelope(msg)
    c.f64s("<4d", msg.stiffness, msg.damping, msg.force_limit, msg.valid_until_s)
    n = len(msg.path_m) // 3
    c.pad(4)
    c.b += _U32(n)
    if n:
        c.pad(8)
        c.b += struct.pack(f"<{3 * n}d", *msg.path_m[: 3 * n])
    return [c.done()]


def _cdr_similarity(msg: m.Similarity, ns: int) -> list[bytes]:
    c = _Cdr()
    c.header(ns, "")
    c.envelope(msg)
    c.strings(msg.models)
    c.f64seq(msg.scores)
    c.f64s("<2d", msg.stiffness, msg.damping)
    return [c.done()]


def _cdr_setpoints(msg: m.Setpoints, ns: int) -> list[bytes]:
    sec, nsec = divmod(ns, 1_000_000_000)
    return [_SETPOINTS(sec, nsec, msg.seq, msg.stamp_s, msg.steer_rad, msg.steer_rate_rad_s, msg.pedal_rad,
                       msg.pedal_rate_rad_s)]


def _cdr_health(msg: m.Health, ns: int) -> list[bytes]:
    c = _Cdr()
    c.header(ns, "")
    c.envelope(msg)
    c.string(msg.service)
    c.string(msg.state)
    c.f64s("<d", msg.rate_hz)
    c.u64(msg.cycles)
    c.u64(msg.late_cycles)
    c.f64s("<2d", msg.max_late_s, msg.p99_late_s)
    keys = sorted(msg.rejected)
    c.strings(keys)
    c.seq8("Q", [msg.rejected[k] for k in keys])
    c.string(msg.detail)
    return [c.done()]


#: field type -> how :func:`_cdr_mirror` packs it
_CDR_FIELD = {float: lambda c, v: c.f64s("<d", v), int: _Cdr.u64, bool: _Cdr.bool, str: _Cdr.string,
              tuple[float, ...]: _Cdr.f64seq, tuple[str, ...]: _Cdr.strings}


def _cdr_mirror(msg: m.Message, ns: int) -> list[bytes]:
    c = _Cdr()
    c.header(ns, "")
    d = msg.__dict__
    for s in field_specs(type(msg)):
        _CDR_FIELD[s.type](c, d[s.name])
    return [c.done()]


def _cdr_fallback(msg: m.Message, ns: int) -> list[bytes]:
    c = _Cdr()
    c.header(ns, "")
    c.string(msg.SCHEMA)
    c.u32(msg.VERSION)
    c.envelope(msg)
    c.string(_fields_json(msg))
    return [c.done()]


_CDR: dict[type[m.Message], Callable[[m.Message, int], list[bytes]]] = {
    m.WheelPedalState: _cdr_wheel, m.StylusState: _cdr_stylus, m.RobotState: _cdr_robot,
    m.UltrasonicReading: _cdr_ultrasonic, m.DriveCommand: _cdr_drive, m.ImpedanceCommand: _cdr_impedance,
    m.StylusImpedanceCommand: _cdr_stylus_impedance, m.Similarity: _cdr_similarity, m.Setpoints: _cdr_setpoints,
    m.Health: _cdr_health, **{cls: _cdr_mirror for cls in MIRRORED},
}


def cdr_encoder(cls: type[m.Message]) -> Callable[[m.Message, int], list[bytes]]:
    """``encode(msg, stamp_ns)`` -> the CDR of each :func:`channels` entry, packed directly."""
    return _CDR.get(cls, _cdr_fallback)


def typestore_encoder(cls: type[m.Message]) -> Callable[[m.Message, int], list[bytes]]:
    """The same through rosbags' typestore (:func:`to_ros` + ``serialize_cdr``): the reference."""
    store = typestore()
    names = [c.typename for c in channels(cls)]

    def encode(msg: m.Message, stamp_ns: int) -> list[bytes]:
        return [bytes(store.serialize_cdr(obj, t)) for obj, t in zip(to_ros(msg, stamp_ns), names)]

    return encode
