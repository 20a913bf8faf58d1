"""Decoding the native recordings with mcap's own reader: a ``DecoderFactory`` for the
``msgpack`` channels, so ``iter_decoded_messages()`` works on lbg recordings.

    from mcap.reader import make_reader
    from lbg_net.record.mcap_decoder import DecoderFactory

    with open("session.mcap", "rb") as f:
        for schema, channel, message, decoded in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            print(channel.topic, decoded)

A channel whose schema (name, version, fields) this build knows decodes to the frozen
message dataclass, validated as a live receiver validates it
(:class:`lbg_net.errors.DecodeError` for an invalid one). A channel of another
version decodes to a dict named by the field names its recorded schema lists, unvalidated.
The recorder's ``@rejected/<key>`` channels (no encoding, no schema: the payloads as
they were on the bus) decode to those bytes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import msgpack
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.records import Schema

from lbg_net.bus.messages import decoder_for
from lbg_net.record.schema import MESSAGE_ENCODING, SCHEMA_ENCODING, parse_schema


class DecoderFactory(McapDecoderFactory):
    def __init__(self) -> None:
        self._decoders: dict[int, Callable[[bytes], Any]] = {}

    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Callable[[bytes], Any] | None:
        if message_encoding == "" and schema is None:
            return bytes  # a rejected channel: the bytes as they came
        if message_encoding != MESSAGE_ENCODING or schema is None or schema.encoding != SCHEMA_ENCODING:
            return None
        dec = self._decoders.get(schema.id)
        if dec is None:
            recorded = parse_schema(schema.name, schema.encoding, schema.data)
            cls = recorded.known_class()
            dec = decoder_for(cls) if cls is not None else _as_dict(("schema", "version", *recorded.fields))
            self._decoders[schema.id] = dec
        return dec


def _as_dict(names: tuple[str, ...]) -> Callable[[bytes], dict]:
    def decode(data: bytes) -> dict:
        return dict(zip(names, msgpack.unpackb(data, raw=False, strict_map_key=False)))

    return decode
