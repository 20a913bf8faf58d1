"""MCAP channel schemas for lbg messages, and a cheap look at a payload's envelope.

A channel's schema is a JSON Schema (``encoding "jsonschema"``) describing the
msgpack array layout ``[schema, version, field_1, ..., field_n]`` of one message
type, generated from its dataclass; the message encoding is ``"msgpack"``. The
schema name is the message's ``SCHEMA`` and the JSON carries its ``version``, so
a reader knows whether this build can still decode a recorded channel.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass, fields
from typing import NamedTuple

import msgpack

from lbg_net.errors import DecodeError
from lbg_net.bus.messages import MAX_PAYLOAD_BYTES, REGISTRY, Message
from lbg_net.bus.wire import wire_schema

SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "msgpack"
#: channels of payloads the recorder could not attribute to a known message type
REJECTED_PREFIX = "@rejected/"


def message_fields(cls: type[Message]) -> list[str]:
    """Field names in wire order (after schema and version)."""
    return [f.name for f in fields(cls)]


def json_schema(cls: type[Message]) -> dict:
    """JSON Schema of ``cls``'s msgpack array layout (see :func:`lbg_net.bus.wire.wire_schema`)."""
    return wire_schema(cls)


def schema_bytes(cls: type[Message]) -> bytes:
    return json.dumps(json_schema(cls), sort_keys=True).encode()


@dataclass(frozen=True)
class ChannelSchema:
    """What a recorded schema record says: name, version and field names."""

    name: str
    version: int | None
    fields: tuple[str, ...]

    def known_class(self) -> type[Message] | None:
        """The message class of this build with the same name and version, else None."""
        cls = REGISTRY.get(self.name)
        if cls is None or self.version != cls.VERSION:
            return None
        if tuple(message_fields(cls)) != self.fields:
            return None
        return cls

    def why_unknown(self) -> str:
        cls = REGISTRY.get(self.name)
        if cls is None:
            return f"schema {self.name!r} is unknown to this build"
        if self.version != cls.VERSION:
            return f"{self.name} version {self.version} recorded, this build knows version {cls.VERSION}"
        return f"{self.name} fields changed since the recording ({', '.join(self.fields)})"


def parse_schema(name: str, encoding: str, data: bytes) -> ChannelSchema:
    """Read back a schema record written by :func:`schema_bytes` (tolerating others)."""
    if encoding != SCHEMA_ENCODING:
        return ChannelSchema(name, None, ())
    try:
        spec = json.loads(data)
        items = spec["prefixItems"][2:]
        return ChannelSchema(name, spec.get("version"), tuple(it["title"] for it in items))
    except (ValueError, KeyError, TypeError):
        return ChannelSchema(name, None, ())


class Envelope(NamedTuple):
    """A payload's header (a NamedTuple: built for every recorded message)."""

    schema: str
    version: int
    seq: int
    stamp_s: float | None
    cls: type[Message]


_N_FIELDS: dict[type[Message], int] = {}


def envelope(payload: bytes) -> Envelope:
    """Schema, version and stamp of a payload without validating the body.

    Raises :class:`DecodeError` (``size``, ``malformed``, ``schema``, ``version``)
    when the payload is not an lbg message this build knows. Field ranges are not
    checked: the recorder keeps what was on the bus, receivers of a replay
    validate it as they would live."""
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise DecodeError("size", f"{len(payload)} bytes > {MAX_PAYLOAD_BYTES}")
    try:
        body = msgpack.unpackb(payload, raw=False, use_list=False, strict_map_key=False)
    except (
        ValueError,
        TypeError,
        msgpack.ExtraData,
        msgpack.FormatError,
        msgpack.StackError,
        UnicodeDecodeError,
    ) as exc:
        raise DecodeError("malformed", f"not msgpack: {exc}") from None
    if not isinstance(body, tuple) or len(body) < 2 or not isinstance(body[0], str):
        raise DecodeError("malformed", "expected [schema, version, fields...]")
    cls = REGISTRY.get(body[0])
    if cls is None:
        raise DecodeError("schema", f"unknown schema {body[0]!r}")
    if body[1] != cls.VERSION:
        raise DecodeError(
            "version", f"{body[0]} version {body[1]!r}, this build knows {cls.VERSION}"
        )
    n_fields = _N_FIELDS.get(cls)
    if n_fields is None:
        n_fields = _N_FIELDS[cls] = len(fields(cls))
    if len(body) != n_fields + 2:
        raise DecodeError("malformed", f"{body[0]}: {len(body) - 2} fields, expected {n_fields}")
    seq, stamp = body[2], body[3]  # [schema, version, seq, stamp_s, ...]
    return Envelope(
        body[0],
        body[1],
        seq if type(seq) is int and seq >= 0 else 0,
        float(stamp) if type(stamp) in (int, float) else None,
        cls,
    )


# -- the recorder's per-sample fast path ------------------------------------------

_F64 = struct.Struct(">d").unpack_from
_F32 = struct.Struct(">f").unpack_from
#: msgpack unsigned int type byte -> number of big-endian bytes that follow
_UINT_BYTES = {0xCC: 1, 0xCD: 2, 0xCE: 4, 0xCF: 8}


def envelope_prefix(env: Envelope) -> bytes:
    """The bytes every payload of ``env``'s type starts with, as our encoder writes
    them: msgpack array header (2 + number of fields), schema string, version."""
    n = 2 + len(message_fields(env.cls))
    head = bytes((0x90 | n,)) if n <= 15 else b"\xdc" + n.to_bytes(2, "big")
    return head + msgpack.packb(env.schema) + msgpack.packb(env.version)


def seq_and_stamp(payload: bytes, at: int) -> tuple[int, float] | None:
    """``seq`` (a msgpack unsigned int) and ``stamp_s`` (a float) starting at byte
    ``at``, or None if they are encoded any other way (the caller then parses the
    whole payload)."""
    try:
        b = payload[at]
        if b < 0x80:
            seq, at = b, at + 1
        else:
            n = _UINT_BYTES.get(b)
            if n is None:
                return None
            seq, at = int.from_bytes(payload[at + 1 : at + 1 + n], "big"), at + 1 + n
        b = payload[at]
        if b == 0xCB:
            return seq, _F64(payload, at + 1)[0]
        if b == 0xCA:
            return seq, _F32(payload, at + 1)[0]
    except (IndexError, struct.error):
        pass
    return None
