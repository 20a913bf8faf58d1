"""DaNI UDP protocol v1 between the robot proxy and the robot (see docs/dani_protocol.md).

Every datagram is ``header (20 B) | payload | CRC-32 (4 B)``, all fields big-endian
(network order, which is also LabVIEW's Flatten To String default):

    offset size field
    0      4    magic  b"DANI"
    4      1    version (1)
    5      1    type   (1 command, 2 feedback, 3 heartbeat)
    6      2    payload length in bytes
    8      4    session id (random per sender start)
    12     4    sequence number (per sender and session, +1 per datagram)
    16     4    sender's monotonic clock, ms mod 2**32 (informational)
    20     n    payload
    20+n   4    CRC-32/ISO-HDLC (zlib.crc32) of bytes 0 .. 20+n-1

:func:`unpack` checks, in this order, size, magic, version, declared length,
checksum, type, the payload length for the type and the field values, and raises
:class:`ProtocolError` with the first failing ``kind``. :class:`SequenceGuard`
adds the per-session sequence rules (``stale``, ``replay``, ``session``).
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass
from enum import IntEnum

from lbg_net.errors import DecodeError

MAGIC = b"DANI"
VERSION = 1
DEFAULT_PORT = 9750

HEADER = struct.Struct(">4sBBHIII")
CRC = struct.Struct(">I")
COMMAND_BODY = struct.Struct(">ffHH")
FEEDBACK_BODY = struct.Struct(">Iffffffff4H")
HEADER_SIZE = HEADER.size  # 20
MIN_DATAGRAM = HEADER_SIZE + CRC.size  # 24: a heartbeat
MAX_DATAGRAM = 512  # larger datagrams are rejected before parsing

#: Command deadman timeouts the robot accepts (ms); 0 in a command means its default.
DEADMAN_DEFAULT_MS = 250
DEADMAN_MIN_MS = 50
DEADMAN_MAX_MS = 1000

# plausibility limits: values outside are rejected as ``value`` (they could not be a DaNI)
MAX_WHEEL_RAD_S = 500.0
MAX_POSITION_M = 1e4
MAX_DISTANCE_M = 100.0
ANGLE_LIMIT_RAD = math.pi + 1e-3  # π as f32 rounds up


class MsgType(IntEnum):
    COMMAND = 1    # proxy -> robot
    FEEDBACK = 2   # robot -> proxy
    HEARTBEAT = 3  # either way: "I am here"; never moves or holds the motors


class Flag:
    """Feedback flag bits (u16 at offset 56). Bits 6-15 are reserved: senders set 0,
    receivers ignore them."""

    POSE_VALID = 1 << 0   # x, y, heading are meaningful (else the proxy dead-reckons)
    ECHO_VALID = 1 << 1   # the ultrasonic saw something within range
    DEADMAN = 1 << 2      # the robot stopped its motors itself: no command for > timeout
    SIM = 1 << 3          # sim-only: the collision/finished extension below is meaningful
    COLLISION = 1 << 4    # sim-only: the robot body overlaps an obstacle now
    FINISHED = 1 << 5     # sim-only: the robot has crossed the world's goal line


class CommandFlag:
    """Command flag bits (u16 at offset 30). Bits 1-15 are reserved (0, ignored)."""

    RELEASE = 1 << 0  # last command of this session: stop now, let another session take over at once


class ProtocolError(DecodeError):
    """A datagram was rejected. ``kind`` is one of :data:`REJECT_KINDS`."""


REJECT_KINDS = ("short", "magic", "version", "length", "checksum", "type", "value",
                "stale", "replay", "session", "source")


@dataclass(frozen=True)
class Command:
    """Wheel speed set-points (rad/s at the wheel, + drives the robot forward) and the
    deadman timeout the robot should apply (ms, 0 = robot default)."""

    left_rad_s: float
    right_rad_s: float
    deadman_ms: int = 0
    flags: int = 0


@dataclass(frozen=True)
class Feedback:
    """What the robot measured. Heading is wrapped into [-π, π]; sim-only fields are 0
    on the real robot (flag ``SIM`` clear)."""

    ack_seq: int            # sequence number of the newest command applied (0: none yet)
    wheel_left_rad_s: float  # encoder
    wheel_right_rad_s: float
    x_m: float = 0.0
    y_m: float = 0.0
    heading_rad: float = 0.0
    distance_m: float = 0.0      # ultrasonic echo distance
    servo_angle_rad: float = 0.0  # ultrasonic bearing relative to the heading, + left
    range_m: float = 3.0          # ultrasonic max range
    flags: int = 0
    collisions: int = 0           # sim-only
    rx_rejects: int = 0           # datagrams the robot rejected (saturates at 65535)
    reserved: int = 0

    def has(self, flag: int) -> bool:
        return bool(self.flags & flag)


@dataclass(frozen=True)
class Heartbeat:
    pass


Body = Command | Feedback | Heartbeat


@dataclass(frozen=True)
class Datagram:
    type: MsgType
    session: int
    seq: int
    stamp_ms: int
    body: Body


_TYPE_OF = {Command: MsgType.COMMAND, Feedback: MsgType.FEEDBACK, Heartbeat: MsgType.HEARTBEAT}
_PAYLOAD_SIZE = {MsgType.COMMAND: COMMAND_BODY.size, MsgType.FEEDBACK: FEEDBACK_BODY.size,
                 MsgType.HEARTBEAT: 0}


def crc32(data: bytes) -> int:
    """CRC-32/ISO-HDLC: poly 0x04C11DB7 reflected (0xEDB88320), init 0xFFFFFFFF,
    reflected in and out, final XOR 0xFFFFFFFF; check("123456789") = 0xCBF43926."""
    return zlib.crc32(data) & 0xFFFFFFFF


def _u16(v: int) -> int:
    return min(max(int(v), 0), 0xFFFF)


def pack(body: Body, *, session: int, seq: int, stamp_ms: int = 0) -> bytes:
    """Encode one datagram. Integer fields saturate to their width; floats are f32."""
    mtype = _TYPE_OF[type(body)]
    if isinstance(body, Command):
        payload = COMMAND_BODY.pack(body.left_rad_s, body.right_rad_s, _u16(body.deadman_ms), _u16(body.flags))
    elif isinstance(body, Feedback):
        payload = FEEDBACK_BODY.pack(
            body.ack_seq & 0xFFFFFFFF, body.wheel_left_rad_s, body.wheel_right_rad_s, body.x_m, body.y_m,
            body.heading_rad, body.distance_m, body.servo_angle_rad, body.range_m, _u16(body.flags),
            _u16(body.collisions), _u16(body.rx_rejects), _u16(body.reserved),
        )
    else:
        payload = b""
    head = HEADER.pack(MAGIC, VERSION, mtype, len(payload), session & 0xFFFFFFFF, seq & 0xFFFFFFFF,
                       stamp_ms & 0xFFFFFFFF)
    frame = head + payload
    return frame + CRC.pack(crc32(frame))


def unpack(data: bytes) -> Datagram:
    """Decode and validate one datagram; raises :class:`ProtocolError` (kind) on the first fault."""
    n = len(data)
    if n < MIN_DATAGRAM:
        raise ProtocolError("short", f"{n} bytes < {MIN_DATAGRAM}")
    if n > MAX_DATAGRAM:
        raise ProtocolError("length", f"{n} bytes > {MAX_DATAGRAM}")
    magic, version, mtype, length, session, seq, stamp = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ProtocolError("magic", f"magic {magic!r}, expected {MAGIC!r}")
    if version != VERSION:
        raise ProtocolError("version", f"protocol version {version}, this end speaks {VERSION}")
    if n != HEADER_SIZE + length + CRC.size:
        raise ProtocolError("length" if n > HEADER_SIZE + length + CRC.size else "short",
                            f"datagram {n} bytes, header says payload {length} (+24)")
    (crc,) = CRC.unpack_from(data, n - CRC.size)
    if crc != crc32(data[: n - CRC.size]):
        raise ProtocolError("checksum", f"CRC-32 {crc:#010x} does not match the content")
    try:
        mtype = MsgType(mtype)
    except ValueError:
        raise ProtocolError("type", f"unknown message type {mtype}") from None
    if length != _PAYLOAD_SIZE[mtype]:
        raise ProtocolError("length", f"{mtype.name} payload {length} bytes, expected {_PAYLOAD_SIZE[mtype]}")
    if mtype is MsgType.COMMAND:
        body: Body = _command(COMMAND_BODY.unpack_from(data, HEADER_SIZE))
    elif mtype is MsgType.FEEDBACK:
        body = _feedback(FEEDBACK_BODY.unpack_from(data, HEADER_SIZE))
    else:
        body = Heartbeat()
    return Datagram(mtype, session, seq, stamp, body)


def _finite_within(name: str, v: float, lo: float, hi: float) -> None:
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ProtocolError("value", f"{name}={v} outside [{lo}, {hi}]")


def _command(fields: tuple) -> Command:
    left, right, deadman_ms, flags = fields
    _finite_within("left_rad_s", left, -MAX_WHEEL_RAD_S, MAX_WHEEL_RAD_S)
    _finite_within("right_rad_s", right, -MAX_WHEEL_RAD_S, MAX_WHEEL_RAD_S)
    return Command(left, right, deadman_ms, flags)


def _feedback(fields: tuple) -> Feedback:
    fb = Feedback(*fields)
    _finite_within("wheel_left_rad_s", fb.wheel_left_rad_s, -MAX_WHEEL_RAD_S, MAX_WHEEL_RAD_S)
    _finite_within("wheel_right_rad_s", fb.wheel_right_rad_s, -MAX_WHEEL_RAD_S, MAX_WHEEL_RAD_S)
    _finite_within("x_m", fb.x_m, -MAX_POSITION_M, MAX_POSITION_M)
    _finite_within("y_m", fb.y_m, -MAX_POSITION_M, MAX_POSITION_M)
    _finite_within("heading_rad", fb.heading_rad, -2 * math.pi, 2 * math.pi)
    _finite_within("distance_m", fb.distance_m, 0.0, MAX_DISTANCE_M)
    _finite_within("servo_angle_rad", fb.servo_angle_rad, -ANGLE_LIMIT_RAD, ANGLE_LIMIT_RAD)
    _finite_within("range_m", fb.range_m, 0.0, MAX_DISTANCE_M)
    return fb


def deadman_s(command: Command) -> float:
    """The deadman timeout the robot applies for ``command`` (s): default for 0, clamped."""
    ms = command.deadman_ms or DEADMAN_DEFAULT_MS
    return min(max(ms, DEADMAN_MIN_MS), DEADMAN_MAX_MS) / 1000.0


class SequenceGuard:
    """Per-peer session and sequence rules, the same at both ends.

    Within the current session a sequence number must grow: an equal one is a
    ``replay`` (duplicated datagram), a smaller one ``stale`` (reordered or delayed).
    A datagram of another session is refused (``session``) while the current session
    is live; once the current session has been silent for ``takeover_s`` (the robot
    or the proxy restarted, and by then the motors are stopped), the next valid
    datagram starts a new session whatever its numbers are."""

    def __init__(self, takeover_s: float):
        self.takeover_s = takeover_s
        self.session: int | None = None
        self.last_seq = 0
        self.last_seen = -math.inf

    def release(self) -> None:
        """Forget the current session (its sender said goodbye): any session may start."""
        self.session = None

    def check(self, dg: Datagram, now: float) -> bool:
        """Accept ``dg`` (True if it started a new session) or raise :class:`ProtocolError`."""
        if self.session is None or (dg.session != self.session and now - self.last_seen > self.takeover_s):
            self.session, self.last_seq, self.last_seen = dg.session, dg.seq, now
            return True
        if dg.session != self.session:
            raise ProtocolError("session", f"session {dg.session:#010x} while {self.session:#010x} is live")
        if dg.seq == self.last_seq:
            raise ProtocolError("replay", f"sequence {dg.seq} already seen")
        if dg.seq < self.last_seq:
            raise ProtocolError("stale", f"sequence {dg.seq} older than {self.last_seq}")
        self.last_seq, self.last_seen = dg.seq, now
        return False
