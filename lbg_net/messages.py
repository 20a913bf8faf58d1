"""Every message on the lbg bus: frozen dataclasses in SI units, their msgpack codec,
and the key expressions they travel on.

Wire format: a msgpack array ``[schema, version, field_1, ..., field_n]`` in the
order the dataclass declares its fields. The schema name and version come first
so a receiver can reject a wrong or newer message before looking at its body.
Decoding validates type, finiteness and range of every field and raises one
error type, :class:`lbg_net.errors.DecodeError`, whose ``kind`` is used to count
rejections (``malformed``, ``schema``, ``version``, ``type``, ``nonfinite``,
``range``, ``size``).

Every message carries ``seq`` (per-publisher sequence number) and ``stamp_s``
(the sender's monotonic clock, seconds). Times that must be compared across
processes on one host (``valid_until_s``) use ``time.monotonic()``, which is
system-wide on Linux; across hosts a receiver converts with its own receive
time (see :func:`lbg_net.control.render.ImpedanceRenderer`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar, get_type_hints

import msgpack

from lbg_net.errors import DecodeError

MAX_PAYLOAD_BYTES = 64 * 1024
MAX_PATH_POINTS = 256


def _rng(lo: float | None = None, hi: float | None = None, *, finite: bool = True, n_max: int = 0):
    """Field metadata: allowed range, whether NaN/inf are allowed, max sequence length."""
    return field(metadata={"lo": lo, "hi": hi, "finite": finite, "n_max": n_max})


@dataclass(frozen=True, kw_only=True)
class Message:
    """Base of every bus message. Subclasses set ``SCHEMA`` and ``VERSION``."""

    SCHEMA: ClassVar[str] = ""
    VERSION: ClassVar[int] = 1

    seq: int = _rng(0)
    stamp_s: float = _rng(0.0)


# --------------------------------------------------------------------------- devices


@dataclass(frozen=True, kw_only=True)
class WheelPedalState(Message):
    """Haptic steering wheel and gas pedal, sampled at the device's servo rate.

    Angles in rad (steer: + is left; pedal: + is pressed), rates in rad/s, torques
    in N·m are the guidance torques the device rendered in this sample.
    ``fault`` is a bit field (0 = healthy, see the driver).
    """

    SCHEMA: ClassVar[str] = "lbg.WheelPedalState"
    steer_rad: float = _rng(-10.0, 10.0)
    steer_rate_rad_s: float = _rng(-200.0, 200.0)
    pedal_rad: float = _rng(-3.2, 3.2)
    pedal_rate_rad_s: float = _rng(-200.0, 200.0)
    steer_torque_nm: float = _rng(-100.0, 100.0)
    pedal_torque_nm: float = _rng(-100.0, 100.0)
    fault: int = _rng(0)


@dataclass(frozen=True, kw_only=True)
class ImpedanceCommand(Message):
    """1-D impedance for one device axis, rendered locally at the servo rate.

    torque = clamp(-stiffness·(angle - setpoint) - damping·(rate - setpoint_rate), ±force_limit)
    ``stiffness`` in N·m/rad, ``damping`` in N·m·s/rad, ``setpoint_rad`` in rad,
    ``setpoint_rate_rad_s`` in rad/s, ``force_limit`` in N·m. After
    ``valid_until_s`` (sender's monotonic clock) the device fades the torque to zero.
    ``axis`` is ``steer`` or ``pedal``.
    """

    SCHEMA: ClassVar[str] = "lbg.ImpedanceCommand"
    axis: str = ""
    stiffness: float = _rng(0.0, 1e5)
    damping: float = _rng(0.0, 1e4)
    setpoint_rad: float = _rng(-10.0, 10.0)
    setpoint_rate_rad_s: float = _rng(-200.0, 200.0)
    force_limit: float = _rng(0.0, 100.0)
    valid_until_s: float = _rng(0.0)


@dataclass(frozen=True, kw_only=True)
class StylusState(Message):
    """Haptic stylus (Phantom/Touch) tool tip: position in m, velocity in m/s,
    rendered guidance force in N, all in the device frame; ``buttons`` bit field."""

    SCHEMA: ClassVar[str] = "lbg.StylusState"
    position_m: tuple[float, ...] = _rng(-10.0, 10.0, n_max=3)
    velocity_m_s: tuple[float, ...] = _rng(-100.0, 100.0, n_max=3)
    force_n: tuple[float, ...] = _rng(-100.0, 100.0, n_max=3)
    buttons: int = _rng(0)
    fault: int = _rng(0)


@dataclass(frozen=True, kw_only=True)
class StylusImpedanceCommand(Message):
    """Path guidance for a stylus (eq. 9/16): f = -K (x - x_d) - B ẋ, x_d the closest
    point of ``path_m`` (flattened (n, 3) polyline, the local piece of the reference
    path, m) to the tool tip, computed by the device at its servo rate.
    ``stiffness`` N/m, ``damping`` N·s/m, ``force_limit`` N, ``valid_until_s`` as in
    :class:`ImpedanceCommand`."""

    SCHEMA: ClassVar[str] = "lbg.StylusImpedanceCommand"
    stiffness: float = _rng(0.0, 1e5)
    damping: float = _rng(0.0, 1e4)
    force_limit: float = _rng(0.0, 100.0)
    valid_until_s: float = _rng(0.0)
    path_m: tuple[float, ...] = _rng(-10.0, 10.0, n_max=3 * MAX_PATH_POINTS)


# --------------------------------------------------------------------------- robot


@dataclass(frozen=True, kw_only=True)
class DriveCommand(Message):
    """Teleoperation command for the robot: forward speed in m/s, heading rate in rad/s.

    The robot proxy stops the robot when the newest command is older than its
    timeout, whatever the sender does."""

    SCHEMA: ClassVar[str] = "lbg.DriveCommand"
    linear_m_s: float = _rng(-10.0, 10.0)
    angular_rad_s: float = _rng(-20.0, 20.0)


@dataclass(frozen=True, kw_only=True)
class RobotState(Message):
    """Skid-steer robot: planar pose (m, m, rad), body speed (m/s, rad/s), wheel
    speeds (rad/s), and what the proxy knows: a collision flag, total collisions,
    whether the goal line was crossed, and why it is stopped (empty when driving)."""

    SCHEMA: ClassVar[str] = "lbg.RobotState"
    x_m: float = _rng(-1e4, 1e4)
    y_m: float = _rng(-1e4, 1e4)
    heading_rad: float = _rng(-1e3, 1e3)
    linear_m_s: float = _rng(-10.0, 10.0)
    angular_rad_s: float = _rng(-50.0, 50.0)
    wheel_left_rad_s: float = _rng(-500.0, 500.0)
    wheel_right_rad_s: float = _rng(-500.0, 500.0)
    collision: bool = False
    collisions: int = _rng(0)
    finished: bool = False
    stop_reason: str = ""


@dataclass(frozen=True, kw_only=True)
class UltrasonicReading(Message):
    """Nearest obstacle seen by the ultrasonic sensor: distance in m, bearing in rad
    relative to the robot heading (+ left), the sensor's max range in m; ``valid`` is
    false when nothing is in range or the reading dropped out (distance is then the range)."""

    SCHEMA: ClassVar[str] = "lbg.UltrasonicReading"
    distance_m: float = _rng(0.0, 100.0)
    angle_rad: float = _rng(-math.pi, math.pi)
    range_m: float = _rng(0.0, 100.0)
    valid: bool = False


# --------------------------------------------------------------------------- models / guidance


@dataclass(frozen=True, kw_only=True)
class Similarity(Message):
    """Skill-model similarity of the operator's last window: one log-likelihood per
    model (eq. 7/23, or log P(y|O) for an HCRF, eq. 8/15), and the gains the
    modulation gives (stiffness N/m or N·m/rad, damping N·s/m or N·m·s/rad).
    Scores may be -inf (observation outside every model); gains are always finite."""

    SCHEMA: ClassVar[str] = "lbg.Similarity"
    models: tuple[str, ...] = ()
    scores: tuple[float, ...] = _rng(finite=False, n_max=64)
    stiffness: float = _rng(0.0, 1e5)
    damping: float = _rng(0.0, 1e4)


@dataclass(frozen=True, kw_only=True)
class Setpoints(Message):
    """HMM-GMR set-points (eq. 21/22): steering and pedal angle (rad) and rate (rad/s)."""

    SCHEMA: ClassVar[str] = "lbg.Setpoints"
    steer_rad: float = _rng(-10.0, 10.0)
    steer_rate_rad_s: float = _rng(-200.0, 200.0)
    pedal_rad: float = _rng(-3.2, 3.2)
    pedal_rate_rad_s: float = _rng(-200.0, 200.0)


@dataclass(frozen=True, kw_only=True)
class Health(Message):
    """A service's health, published about twice a second.

    ``state``: starting | running | fault | stopping. Loop figures are over the
    service's life: cycles run, cycles started more than the late threshold after
    their deadline, the worst lateness (s) and the p99 lateness (s) of recent cycles.
    ``rejected`` counts dropped inputs per kind (``<key>:<kind>``)."""

    SCHEMA: ClassVar[str] = "lbg.Health"
    service: str = ""
    state: str = ""
    rate_hz: float = _rng(0.0, 1e5)
    cycles: int = _rng(0)
    late_cycles: int = _rng(0)
    max_late_s: float = _rng(0.0)
    p99_late_s: float = _rng(0.0)
    rejected: dict[str, int] = field(default_factory=dict)
    detail: str = ""


# --------------------------------------------------------------------------- codec


_HEALTH_STATES = ("starting", "running", "fault", "stopping")


class _FieldCheck:
    __slots__ = ("name", "kind", "lo", "hi", "flo", "fhi", "finite", "n_max")

    def __init__(self, name: str, kind: str, meta: dict[str, Any]):
        self.name = name
        self.kind = kind
        self.lo = meta.get("lo")
        self.hi = meta.get("hi")
        self.flo = -math.inf if self.lo is None else self.lo
        self.fhi = math.inf if self.hi is None else self.hi
        self.finite = meta.get("finite", True)
        self.n_max = meta.get("n_max", 0)


_KIND_OF_TYPE = {
    float: "float",
    int: "int",
    bool: "bool",
    str: "str",
    tuple[float, ...]: "floats",
    tuple[str, ...]: "strs",
    dict[str, int]: "counts",
}

REGISTRY: dict[str, type[Message]] = {}
_CHECKS: dict[type[Message], tuple[_FieldCheck, ...]] = {}


def _register(cls: type[Message]) -> type[Message]:
    hints = get_type_hints(cls)
    checks = tuple(
        _FieldCheck(f.name, _KIND_OF_TYPE[hints[f.name]], dict(f.metadata)) for f in fields(cls)
    )
    REGISTRY[cls.SCHEMA] = cls
    _CHECKS[cls] = checks
    return cls


for _cls in (
    WheelPedalState,
    ImpedanceCommand,
    StylusState,
    StylusImpedanceCommand,
    DriveCommand,
    RobotState,
    UltrasonicReading,
    Similarity,
    Setpoints,
    Health,
):
    _register(_cls)


def encode(msg: Message) -> bytes:
    """Serialise ``msg`` (no validation: senders are validated by their receivers)."""
    body = [msg.SCHEMA, msg.VERSION]
    body.extend(getattr(msg, c.name) for c in _CHECKS[type(msg)])
    return msgpack.packb(body, use_bin_type=True)


def decode(payload: bytes, expected: type[Message] | None = None) -> Message:
    """Parse and validate ``payload``; ``expected`` pins the schema.

    Raises :class:`DecodeError` on anything but a valid message of a known schema
    and version (or of ``expected``)."""
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise DecodeError("size", f"{len(payload)} bytes > {MAX_PAYLOAD_BYTES}")
    try:
        body = msgpack.unpackb(payload, raw=False, strict_map_key=True, use_list=False)
    except (ValueError, TypeError, msgpack.ExtraData, msgpack.FormatError,
            msgpack.StackError, UnicodeDecodeError) as exc:
        raise DecodeError("malformed", f"not msgpack: {exc}") from None
    if not isinstance(body, tuple) or len(body) < 2 or not isinstance(body[0], str):
        raise DecodeError("malformed", "expected [schema, version, fields...]")
    schema, version = body[0], body[1]
    cls = REGISTRY.get(schema)
    if cls is None or (expected is not None and cls is not expected):
        want = expected.SCHEMA if expected else "a known schema"
        raise DecodeError("schema", f"got {schema!r}, expected {want}")
    if version != cls.VERSION:
        raise DecodeError("version", f"{schema} version {version!r}, this build knows {cls.VERSION}")
    checks = _CHECKS[cls]
    if len(body) != len(checks) + 2:
        raise DecodeError("malformed", f"{schema}: {len(body) - 2} fields, expected {len(checks)}")
    values = {}
    for c, v in zip(checks, body[2:]):
        # fast path: an in-range float (NaN fails the comparison and takes the slow path)
        if c.kind == "float" and type(v) is float and c.flo <= v <= c.fhi:
            values[c.name] = v
        else:
            values[c.name] = _check(schema, c, v)
    if cls is Health and values["state"] not in _HEALTH_STATES:
        raise DecodeError("range", f"{schema}.state {values['state']!r} not in {_HEALTH_STATES}")
    # every field was validated above; bypass the frozen __init__ (the hot path of every receiver)
    msg = object.__new__(cls)
    msg.__dict__.update(values)
    return msg


def _check_number(schema: str, c: _FieldCheck, v: float) -> None:
    if not math.isfinite(v):
        if c.finite:
            raise DecodeError("nonfinite", f"{schema}.{c.name} is {v}")
        return
    if (c.lo is not None and v < c.lo) or (c.hi is not None and v > c.hi):
        raise DecodeError("range", f"{schema}.{c.name}={v} outside [{c.lo}, {c.hi}]")


def _check(schema: str, c: _FieldCheck, v: Any) -> Any:
    kind = c.kind
    if kind == "float":
        if type(v) not in (float, int):
            raise DecodeError("type", f"{schema}.{c.name} must be a number, got {type(v).__name__}")
        v = float(v)
        _check_number(schema, c, v)
        return v
    if kind == "int":
        if type(v) is not int:
            raise DecodeError("type", f"{schema}.{c.name} must be an integer, got {type(v).__name__}")
        _check_number(schema, c, v)
        return v
    if kind == "bool":
        if type(v) is not bool:
            raise DecodeError("type", f"{schema}.{c.name} must be a bool, got {type(v).__name__}")
        return v
    if kind == "str":
        if type(v) is not str:
            raise DecodeError("type", f"{schema}.{c.name} must be a string, got {type(v).__name__}")
        return v
    if kind in ("floats", "strs"):
        if type(v) is not tuple:
            raise DecodeError("type", f"{schema}.{c.name} must be a list, got {type(v).__name__}")
        if c.n_max and len(v) > c.n_max:
            raise DecodeError("size", f"{schema}.{c.name} has {len(v)} items > {c.n_max}")
        if kind == "strs":
            if not all(type(x) is str for x in v):
                raise DecodeError("type", f"{schema}.{c.name} must be a list of strings")
            return v
        if not all(type(x) in (float, int) for x in v):
            raise DecodeError("type", f"{schema}.{c.name} must be a list of numbers")
        out = tuple(float(x) for x in v)
        for x in out:
            _check_number(schema, c, x)
        return out
    # counts
    if not isinstance(v, dict) or not all(type(k) is str and type(n) is int for k, n in v.items()):
        raise DecodeError("type", f"{schema}.{c.name} must map strings to integers")
    return dict(v)


# --------------------------------------------------------------------------- key expressions


@dataclass(frozen=True)
class Topic:
    """A topic of the bus contract: ``lbg/<rig>/<service>/<name>`` carrying ``message``.

    ``control`` topics are sent express, real-time priority, congestion DROP and read
    through latest-value handlers; the others may queue."""

    service: str
    name: str
    message: type[Message]
    control: bool = True

    def key(self, rig: str) -> str:
        return key(rig, self.service, self.name)


def key(rig: str, service: str, topic: str) -> str:
    """``lbg/<rig>/<service>/<topic>``; rejects empty parts and wildcards."""
    for label, part in (("rig", rig), ("service", service), ("topic", topic)):
        if not part or any(ch in part for ch in "*$?#") or part.startswith("/") or part.endswith("/"):
            raise ValueError(f"bad {label} {part!r} for a key expression")
    return f"lbg/{rig}/{service}/{topic}"


def alive_key(rig: str, service: str) -> str:
    """Liveliness token key of a service: ``lbg/<rig>/@alive/<service>``."""
    key(rig, service, "x")  # same validation
    return f"lbg/{rig}/@alive/{service}"


def health_topic(service: str) -> Topic:
    return Topic(service, "health", Health, control=False)


WHEEL_STATE = Topic("wheel", "state", WheelPedalState)
STYLUS_STATE = Topic("phantom", "state", StylusState)
IMPEDANCE_STEER = Topic("guidance", "impedance/steer", ImpedanceCommand)
IMPEDANCE_PEDAL = Topic("guidance", "impedance/pedal", ImpedanceCommand)
IMPEDANCE_STYLUS = Topic("guidance", "impedance/stylus", StylusImpedanceCommand)
DRIVE = Topic("teleop", "drive", DriveCommand)
ROBOT_STATE = Topic("robot", "state", RobotState)
ULTRASONIC = Topic("robot", "ultrasonic", UltrasonicReading)
SIMILARITY = Topic("inference", "similarity", Similarity)
SETPOINTS = Topic("inference", "setpoints", Setpoints)

TOPICS: tuple[Topic, ...] = (
    WHEEL_STATE,
    STYLUS_STATE,
    IMPEDANCE_STEER,
    IMPEDANCE_PEDAL,
    IMPEDANCE_STYLUS,
    DRIVE,
    ROBOT_STATE,
    ULTRASONIC,
    SIMILARITY,
    SETPOINTS,
)
