"""The wheel/pedal CAN frames, described by a DBC file and coded with cantools.

One :class:`DbcCodec` per node (``HOST`` or ``ECU``): it encodes the frames that node
sends, clamping every signal to its DBC range first (so encoding never raises and a
huge torque saturates instead of wrapping), and decodes the frames it receives,
rejecting with a stable ``kind`` anything it should not act on:

``remote`` (remote frame), ``unknown_id`` (id not in the DBC, or standard/extended
mismatch), ``unexpected_id`` (a frame this node sends itself: another host on the
bus?), ``dlc`` (length differs from the DBC), ``decode`` (cantools could not decode,
e.g. an unknown multiplexer page), ``range`` (a signal outside its DBC range).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import can
import cantools

from lbg_net.errors import ConfigError


def default_dbc() -> Path:
    """The DBC shipped with lbg-net: ``configs/can/lbg_wheel_pedal.dbc``."""
    return Path(str(resources.files("lbg_net.configs") / "can" / "lbg_wheel_pedal.dbc"))


class FrameReject(Exception):
    """A received frame that must not be used; ``kind`` is the counter label."""

    def __init__(self, kind: str, detail: str):
        self.kind = kind
        self.detail = detail
        super().__init__(f"{kind}: {detail}")


@dataclass(frozen=True)
class SignalRange:
    name: str
    lo: float
    hi: float
    tol: float  # half a raw step: scaled float values land a rounding error off the bound


@dataclass(frozen=True)
class Decoded:
    name: str
    values: dict[str, float]


def _ranges(message) -> tuple[SignalRange, ...]:
    out = []
    for sig in message.signals:
        lo = sig.minimum if sig.minimum is not None else -math.inf
        hi = sig.maximum if sig.maximum is not None else math.inf
        out.append(SignalRange(sig.name, lo, hi, abs(sig.scale) / 2))
    return tuple(out)


def clamp_to_range(value: float, rng: SignalRange) -> float:
    """Into ``[lo, hi]``; NaN becomes the in-range value nearest 0."""
    if math.isnan(value):
        value = 0.0
    return min(max(value, rng.lo), rng.hi)


class DbcCodec:
    """Encode what ``node`` sends and decode what it receives, per the DBC."""

    def __init__(self, dbc: Path | None, node: str):
        path = dbc or default_dbc()
        try:
            self.db = cantools.database.load_file(str(path), strict=True)
        except FileNotFoundError:
            raise ConfigError("DBC file not found", file=str(path)) from None
        except (cantools.database.UnsupportedDatabaseFormatError, ValueError) as exc:
            raise ConfigError(f"not a valid DBC: {exc}", file=str(path)) from None
        self.path = path
        self.node = node
        if node not in {n.name for n in self.db.nodes}:
            raise ConfigError(f"DBC has no node {node!r}", file=str(path))
        self._ranges = {m.name: {r.name: r for r in _ranges(m)} for m in self.db.messages}
        self._sent = {(m.frame_id, m.is_extended_frame) for m in self.db.messages if node in m.senders}
        self._rx = {(m.frame_id, m.is_extended_frame): m for m in self.db.messages if node not in m.senders}

    def message(self, name: str):
        return self.db.get_message_by_name(name)

    def cycle_time_s(self, name: str) -> float | None:
        ms = self.message(name).cycle_time
        return ms / 1000.0 if ms else None

    def clamp(self, name: str, values: dict[str, float]) -> dict[str, float]:
        ranges = self._ranges[name]
        return {k: clamp_to_range(float(v), ranges[k]) for k, v in values.items()}

    def encode(self, name: str, values: dict[str, float]) -> tuple[can.Message, dict[str, float]]:
        """A frame for message ``name``, and the clamped values that went into it."""
        m = self.message(name)
        clamped = self.clamp(name, values)
        # strict range checking would only repeat the clamp above, at 3x the cost of the encode
        data = m.encode(clamped, scaling=True, padding=False, strict=False)
        return can.Message(arbitration_id=m.frame_id, is_extended_id=m.is_extended_frame, data=data), clamped

    def decode(self, msg: can.Message) -> Decoded:
        """Decode a received frame or raise :class:`FrameReject` (never anything else)."""
        if msg.is_remote_frame:
            raise FrameReject("remote", f"remote frame id 0x{msg.arbitration_id:x}")
        key = (msg.arbitration_id, msg.is_extended_id)
        m = self._rx.get(key)
        if m is None:
            kind = "unexpected_id" if key in self._sent else "unknown_id"
            raise FrameReject(kind, f"id 0x{msg.arbitration_id:x} (extended={msg.is_extended_id})")
        if len(msg.data) != m.length:
            raise FrameReject("dlc", f"{m.name}: {len(msg.data)} bytes, the DBC says {m.length}")
        try:
            values = m.decode(bytes(msg.data), decode_choices=False, scaling=True)
        except (cantools.database.DecodeError, ValueError, KeyError) as exc:
            raise FrameReject("decode", f"{m.name}: {exc}") from None
        ranges = self._ranges[m.name]
        for k, v in values.items():
            r = ranges[k]
            if not (r.lo - r.tol <= v <= r.hi + r.tol):
                raise FrameReject("range", f"{m.name}.{k} = {v} outside [{r.lo}, {r.hi}]")
        return Decoded(m.name, values)
