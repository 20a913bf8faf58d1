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
import sys
from collections.abc import Callable
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, ClassVar, get_type_hints

import msgpack

from lbg_net.errors import DecodeError

MAX_PAYLOAD_BYTES = 64 * 1024
MAX_PATH_POINTS = 256
#: a device state's tank level when its renderer runs without an energy tank (J)
NO_TANK_J = -1.0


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
    ``fault`` is a bit field (0 = healthy, see the driver). ``steer_tank_j`` /
    ``pedal_tank_j``: energy left in each axis's passivity tank, J (``NO_TANK_J`` = −1:
    no tank, passivity ``none``; docs/passivity.md). Version 2 added them.
    """

    SCHEMA: ClassVar[str] = "lbg.WheelPedalState"
    VERSION: ClassVar[int] = 2
    steer_rad: float = _rng(-10.0, 10.0)
    steer_rate_rad_s: float = _rng(-200.0, 200.0)
    pedal_rad: float = _rng(-3.2, 3.2)
    pedal_rate_rad_s: float = _rng(-200.0, 200.0)
    steer_torque_nm: float = _rng(-100.0, 100.0)
    pedal_torque_nm: float = _rng(-100.0, 100.0)
    fault: int = _rng(0)
    steer_tank_j: float = field(default=NO_TANK_J, metadata=_rng(NO_TANK_J, 1e6).metadata)
    pedal_tank_j: float = field(default=NO_TANK_J, metadata=_rng(NO_TANK_J, 1e6).metadata)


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
    rendered guidance force in N, all in the device frame; ``buttons`` bit field;
    ``tank_j``: energy left in the renderer's passivity tank, J (``NO_TANK_J`` = −1: no
    tank, passivity ``none``; docs/passivity.md). Version 2 added it."""

    SCHEMA: ClassVar[str] = "lbg.StylusState"
    VERSION: ClassVar[int] = 2
    position_m: tuple[float, ...] = _rng(-10.0, 10.0, n_max=3)
    velocity_m_s: tuple[float, ...] = _rng(-100.0, 100.0, n_max=3)
    force_n: tuple[float, ...] = _rng(-100.0, 100.0, n_max=3)
    buttons: int = _rng(0)
    fault: int = _rng(0)
    tank_j: float = field(default=NO_TANK_J, metadata=_rng(NO_TANK_J, 1e6).metadata)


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

    ``state``: starting | running | estop (outputs latched to zero, see ``detail``) |
    fault | stopping. Loop figures are over the
    service's life: cycles run, cycles started more than the late threshold after
    their deadline, the worst lateness (s) and the p99 lateness (s) of recent cycles.
    ``rejected`` counts dropped inputs per kind (``<key>:<kind>``)."""

    SCHEMA: ClassVar[str] = "lbg.Health"
    service: str = ""
    state: str = field(default="", metadata={"choices": ("starting", "running", "estop", "fault", "stopping")})
    rate_hz: float = _rng(0.0, 1e5)
    cycles: int = _rng(0)
    late_cycles: int = _rng(0)
    max_late_s: float = _rng(0.0)
    p99_late_s: float = _rng(0.0)
    rejected: dict[str, int] = field(default_factory=dict)
    detail: str = ""


@dataclass(frozen=True, kw_only=True)
class ParamChange(Message):
    """A live parameter change a service accepted and applied (see docs/parameters.md):
    ``service`` is its name in the setup, ``path`` the dotted key within its params
    (empty: all of them), ``value_json`` / ``previous_json`` that sub-tree after and
    before, as JSON (SI units as in the params). ``source`` is who asked, as the client
    declared itself: not authenticated (the router's ACL decides who may set)."""

    SCHEMA: ClassVar[str] = "lbg.ParamChange"
    service: str = ""
    path: str = ""
    value_json: str = ""
    previous_json: str = ""
    source: str = ""


# --------------------------------------------------------------------------- e-stop


@dataclass(frozen=True, kw_only=True)
class EstopEngage(Message):
    """Emergency stop of the whole rig: every output service latches its outputs to zero
    (robot wheel speeds, wheel/pedal torque, stylus force; teleop stops sending) and
    holds them there until a valid :class:`EstopRelease`. Needs no authentication:
    anyone on the rig may stop it. ``issuer`` (who says so) and ``reason`` are for the
    log only; repeats are harmless."""

    SCHEMA: ClassVar[str] = "lbg.EstopEngage"
    issuer: str = ""
    reason: str = ""


@dataclass(frozen=True, kw_only=True)
class EstopRelease(Message):
    """Lifts an e-stop latch, if a device accepts it on its own (lbg_net.bus.estop_auth):
    ``certificate_pem`` is the issuer's leaf of the rig PKI (signed by the rig CA, common
    name ``issuer`` in the device's allowed list), ``signature_hex`` its ECDSA-SHA256
    signature over (rig, issuer, ``wall_time_s``, ``nonce``); ``wall_time_s`` is the
    issuer's UTC clock (s since the epoch) and ``nonce`` a random hex string, so an old
    release replayed is refused (outside the freshness window, or nonce seen)."""

    SCHEMA: ClassVar[str] = "lbg.EstopRelease"
    issuer: str = ""
    wall_time_s: float = _rng(0.0)
    nonce: str = ""
    certificate_pem: str = ""
    signature_hex: str = ""


@dataclass(frozen=True, kw_only=True)
class EstopState(Message):
    """One output service's e-stop latch, published when it changes and about twice a
    second, and answered to queries on the same key: ``latched``, since when (the
    service's monotonic clock, s; 0 when not latched), by whom (the engage's issuer),
    releases refused over the service's life and the reason of the last refusal."""

    SCHEMA: ClassVar[str] = "lbg.EstopState"
    service: str = ""
    latched: bool = False
    since_s: float = _rng(0.0)
    engaged_by: str = ""
    releases_refused: int = _rng(0)
    last_refusal: str = ""


# --------------------------------------------------------------------------- studies


@dataclass(frozen=True, kw_only=True)
class StudyTrial(Message):
    """A study trial's marker, published by `lbg-net study run` (the live executor) on
    ``lbg/<rig>/study/trial`` and recorded with the session (docs/studies.md): ``phase`` is
    ``start`` once the condition is switched and the trial begins, ``end`` when it ended
    (``end_reason``: goal_line, time_limit, key_press) or ``aborted`` (the reason in
    ``end_reason``). ``index`` is the trial's place in the subject's schedule,
    ``repetition`` its count within (task, condition); ``study_phase`` practice or test."""

    SCHEMA: ClassVar[str] = "lbg.StudyTrial"
    study: str = ""
    subject: str = ""
    condition: str = ""
    guidance: str = ""
    task: str = ""
    study_phase: str = ""
    index: int = field(default=0, metadata=_rng(0).metadata)
    repetition: int = field(default=0, metadata=_rng(0).metadata)
    phase: str = ""
    end_reason: str = ""


# --------------------------------------------------------------------------- codec


_FLOAT_MAX = sys.float_info.max


class _FieldCheck:
    __slots__ = ("name", "kind", "lo", "hi", "flo", "fhi", "finite", "n_max", "choices")

    def __init__(self, name: str, kind: str, meta: dict[str, Any]):
        self.name = name
        self.kind = kind
        self.lo = meta.get("lo")
        self.hi = meta.get("hi")
        self.finite = meta.get("finite", True)
        # bounds of the float fast path; a finite field's open end stops short of inf
        edge = _FLOAT_MAX if self.finite else math.inf
        self.flo = -edge if self.lo is None else self.lo
        self.fhi = edge if self.hi is None else self.hi
        self.n_max = meta.get("n_max", 0)
        self.choices = meta.get("choices")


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
_ENCODERS: dict[type[Message], Any] = {}
_DECODERS: dict[type[Message], Any] = {}
_BODY_DECODERS: dict[type[Message], Any] = {}
# One packer for every encoder: pack() runs in C under the GIL with no Python callbacks,
# so threads cannot interleave inside it; autoreset hands back a fresh bytes each call.
_PACKER = msgpack.Packer(use_bin_type=True, autoreset=True)


def _register(cls: type[Message]) -> type[Message]:
    hints = get_type_hints(cls)
    checks = tuple(
        _FieldCheck(f.name, _KIND_OF_TYPE[hints[f.name]], dict(f.metadata)) for f in fields(cls)
    )
    REGISTRY[cls.SCHEMA] = cls
    _CHECKS[cls] = checks
    cls.__init__ = _compile_init(cls)
    _ENCODERS[cls] = _compile_encoder(cls, checks)
    _DECODERS[cls], _BODY_DECODERS[cls] = _compile_decoder(cls, checks)
    return cls


# The codec runs on every hop of the haptic loop, so each message type gets an encoder and
# a decoder generated from its field checks: straight-line code with no per-field loop or
# dict of checks. Python code that runs after the CPU idled (every sample) is several times
# slower than in a hot loop, so instructions saved here are worth more than they look.


_UNPACK_ERRORS = (ValueError, TypeError, msgpack.ExtraData, msgpack.FormatError,
                  msgpack.StackError, UnicodeDecodeError)


def _fast_test(c: _FieldCheck, v: str) -> str | None:
    """Source of a cheap test that accepts ``v`` as valid as it is, or None (always check).
    Bounds are literals, so the test reads constants rather than globals."""
    if c.kind == "float":  # NaN fails the comparison and takes the checking path
        lo = repr(c.flo) if math.isfinite(c.flo) else "-_inf"
        hi = repr(c.fhi) if math.isfinite(c.fhi) else "_inf"
        return f"type({v}) is float and {lo} <= {v} <= {hi}"
    if c.kind == "int":
        lo = f" and {v} >= {c.lo!r}" if c.lo is not None else ""
        hi = f" and {v} <= {c.hi!r}" if c.hi is not None else ""
        return f"type({v}) is int{lo}{hi}"
    if c.kind == "str" and c.choices:
        return f"type({v}) is str and {v} in {tuple(c.choices)!r}"
    if c.kind in ("bool", "str"):
        return f"type({v}) is {c.kind}"
    if c.kind == "floats":  # every item a float in bounds (C-level map/min/max), no NaN if finite
        lo = repr(c.flo) if math.isfinite(c.flo) else "-_inf"
        hi = repr(c.fhi) if math.isfinite(c.fhi) else "_inf"
        size = f" and len({v}) <= {c.n_max}" if c.n_max else ""
        nan = f" and not any(map(_isnan, {v}))" if c.finite else ""
        return (f"type({v}) is tuple{size} and _floats.issuperset(map(type, {v})) and (not {v} or "
                f"({lo} <= min({v}) and max({v}) <= {hi})){nan}")
    return None


def _compile_decoder(cls: type[Message], checks: tuple[_FieldCheck, ...]):
    """``(decode_payload, decode_body)`` for ``cls``: the first parses and validates a whole
    payload and hands anything unusual in its envelope to :func:`_decode_any`, which names the
    error; the second validates the fields of an already-checked body."""
    names = [f"v{i}" for i in range(len(checks))]
    env: dict[str, Any] = {
        "_check": _check, "_new": object.__new__, "_cls": cls, "_schema": cls.SCHEMA, "_inf": math.inf,
        "_unpackb": msgpack.unpackb, "_errors": _UNPACK_ERRORS, "_any": _decode_any,
        "_floats": frozenset((float,)), "_isnan": math.isnan,
    }
    fields_src = [f"    _s, _v, {', '.join(names)}, = body"]
    for i, (c, v) in enumerate(zip(checks, names)):
        env[f"_c{i}"] = c
        test = _fast_test(c, v)
        slow = f"{v} = _check(_schema, _c{i}, {v})"
        fields_src.append(f"    if not ({test}): {slow}" if test else f"    {slow}")
    fields_dict = ", ".join(f"{c.name!r}: {v}" for c, v in zip(checks, names))
    fields_src += ["    msg = _new(_cls)", f"    msg.__dict__.update({{{fields_dict}}})", "    return msg"]
    envelope = [
        "def decode_payload(payload):",
        "    try:",
        f"        body = _unpackb(payload, raw=False, strict_map_key=True, use_list=False)"
        f" if len(payload) <= {MAX_PAYLOAD_BYTES} else None",
        "    except _errors:",
        "        body = None",
        f"    if not (type(body) is tuple and len(body) == {len(checks) + 2} and body[0] == {cls.SCHEMA!r}"
        f" and body[1] == {cls.VERSION!r}):",
        "        return _any(payload, _cls)  # raises the DecodeError that says what is wrong",
    ]
    src = "\n".join([*envelope, *fields_src, "", "def decode_body(body):", *fields_src])
    exec(src, env)  # noqa: S102 - source built above from our own field names and bounds
    return env["decode_payload"], env["decode_body"]


def _compile_init(cls: type[Message]):
    """The dataclass ``__init__`` (same keyword-only signature, defaults and factories) in one
    dict update instead of one ``object.__setattr__`` per field, which frozen dataclasses use."""
    env: dict[str, Any] = {"_MISSING": MISSING}
    params, factories = [], []
    for i, f in enumerate(fields(cls)):
        if f.default is not MISSING:
            env[f"_d{i}"] = f.default
            params.append(f"{f.name}=_d{i}")
        elif f.default_factory is not MISSING:
            env[f"_f{i}"] = f.default_factory
            params.append(f"{f.name}=_MISSING")
            factories.append(f"    if {f.name} is _MISSING: {f.name} = _f{i}()")
        else:
            params.append(f.name)
    values = ", ".join(f"{f.name!r}: {f.name}" for f in fields(cls))
    src = "\n".join(
        [f"def __init__(self, *, {', '.join(params)}):", *factories, f"    self.__dict__.update({{{values}}})"]
    )
    exec(src, env)  # noqa: S102 - source built above from the dataclass's own fields
    init = env["__init__"]
    init.__qualname__ = f"{cls.__qualname__}.__init__"
    return init


def _compile_encoder(cls: type[Message], checks: tuple[_FieldCheck, ...]):
    env: dict[str, Any] = {"_pack": _PACKER.pack, "_schema": cls.SCHEMA, "_version": cls.VERSION, "_cls": cls}
    values = ", ".join(f"msg.{c.name}" for c in checks)
    # the type test keeps a publisher bound to one type from labelling another type's fields
    src = (f"def encode_{cls.__name__}(msg):\n"
           f"    if type(msg) is not _cls: raise TypeError(f'expected {cls.__name__}, got {{type(msg).__name__}}')\n"
           f"    return _pack((_schema, _version, {values}))")
    exec(src, env)  # noqa: S102 - source built above from our own field names
    return env[f"encode_{cls.__name__}"]


def encoder_for(cls: type[Message]) -> Callable[[Message], bytes]:
    """``encode`` for one type, bound: what a publisher calls per message (raises TypeError
    for a message of another type)."""
    return _ENCODERS[cls]


def encode(msg: Message) -> bytes:
    """Serialise ``msg`` (no validation: senders are validated by their receivers)."""
    return _ENCODERS[type(msg)](msg)


def decode(payload: bytes, expected: type[Message] | None = None) -> Message:
    """Parse and validate ``payload``; ``expected`` pins the schema.

    Raises :class:`DecodeError` on anything but a valid message of a known schema
    and version (or of ``expected``)."""
    if expected is not None:
        return _DECODERS[expected](payload)
    return _decode_any(payload, None)


def decoder_for(cls: type[Message]) -> Callable[[bytes], Message]:
    """``decode`` with ``expected=cls`` bound: what a subscriber calls per sample."""
    return _DECODERS[cls]


def _decode_any(payload: bytes, expected: type[Message] | None) -> Message:
    """The general path: any schema, and the one that names what is wrong with a payload."""
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise DecodeError("size", f"{len(payload)} bytes > {MAX_PAYLOAD_BYTES}")
    try:
        body = msgpack.unpackb(payload, raw=False, strict_map_key=True, use_list=False)
    except _UNPACK_ERRORS as exc:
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
    n_fields = len(_CHECKS[cls])
    if len(body) != n_fields + 2:
        raise DecodeError("malformed", f"{schema}: {len(body) - 2} fields, expected {n_fields}")
    return _BODY_DECODERS[cls](body)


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
        if c.choices and v not in c.choices:
            raise DecodeError("range", f"{schema}.{c.name} {v!r} not in {tuple(c.choices)}")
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
    ParamChange,
    EstopEngage,
    EstopRelease,
    EstopState,
    StudyTrial,
):
    _register(_cls)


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


def param_topic(segment: str) -> Topic:
    """Where a service of bus segment ``segment`` announces its accepted live parameter changes."""
    return Topic(segment, "param", ParamChange, control=False)


WHEEL_STATE = Topic("wheel", "state", WheelPedalState)
STYLUS_STATE = Topic("phantom", "state", StylusState)
IMPEDANCE_STEER = Topic("guidance", "impedance/steer", ImpedanceCommand)
IMPEDANCE_PEDAL = Topic("guidance", "impedance/pedal", ImpedanceCommand)
IMPEDANCE_STYLUS = Topic("guidance", "impedance/stylus", StylusImpedanceCommand)
DRIVE = Topic("teleop", "drive", DriveCommand)
ROBOT_STATE = Topic("robot", "state", RobotState)
#: the simulator's true body (pose, velocity, contact), published beside ``robot/state`` by a
#: simulated robot only: what a person or an experimenter sees of the robot, which the
#: robot itself does not know (its state carries dead-reckoned odometry). No guidance,
#: model or teleop service subscribes it (lbg_net/bus/catalog.py; tests/test_robot_truth.py).
ROBOT_TRUTH = Topic("robot", "truth", RobotState)
ULTRASONIC = Topic("robot", "ultrasonic", UltrasonicReading)
SIMILARITY = Topic("inference", "similarity", Similarity)
SETPOINTS = Topic("inference", "setpoints", Setpoints)
#: e-stop: engage and release on keys of their own, so an ACL can let everyone stop the
#: rig and only the experimenter release it; each output service's latch on its segment
ESTOP_ENGAGE = Topic("estop", "engage", EstopEngage, control=False)
ESTOP_RELEASE = Topic("estop", "release", EstopRelease, control=False)
ROBOT_ESTOP = Topic("robot", "estop", EstopState, control=False)
WHEEL_ESTOP = Topic("wheel", "estop", EstopState, control=False)
PHANTOM_ESTOP = Topic("phantom", "estop", EstopState, control=False)
TELEOP_ESTOP = Topic("teleop", "estop", EstopState, control=False)
#: study trial markers (lbg-net study run); the recorder keeps them with the session
STUDY_TRIAL = Topic("study", "trial", StudyTrial, control=False)

TOPICS: tuple[Topic, ...] = (
    WHEEL_STATE,
    STYLUS_STATE,
    IMPEDANCE_STEER,
    IMPEDANCE_PEDAL,
    IMPEDANCE_STYLUS,
    DRIVE,
    ROBOT_STATE,
    ROBOT_TRUTH,
    ULTRASONIC,
    SIMILARITY,
    SETPOINTS,
    ESTOP_ENGAGE,
    ESTOP_RELEASE,
    ROBOT_ESTOP,
    WHEEL_ESTOP,
    PHANTOM_ESTOP,
    TELEOP_ESTOP,
    STUDY_TRIAL,
)
