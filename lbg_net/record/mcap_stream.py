"""A lean chunked MCAP writer for the recorder's hot path.

mcap's own :class:`mcap.writer.Writer` builds a dataclass and a dozen small
writes per message (about 7 µs each here), which at the full simulated setup's
1.9 kHz was a good part of the recorder's CPU. This writer packs a message record
with one ``struct`` call into the open chunk and keeps the chunk's message index
in flat arrays; every other record (header, schemas, channels, chunks, indexes,
statistics, metadata, summary, footer) is written with mcap's record classes, so
the file layout is the same as that writer's: chunked, one message index per
channel and chunk, a summary with schemas, channels, statistics, chunk and
metadata indexes, summary offsets and CRCs.

The output goes to a file-like ``sink`` with ``write`` and ``tell``
(:class:`lbg_net.record.writer.FileSink`).
"""

from __future__ import annotations

import struct
import sys
import zlib
from array import array
from typing import Literal, Protocol

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import MCAP0_MAGIC

#: opcode, record length, channel id, sequence, log time, publish time
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
_MESSAGE_FIXED = 2 + 4 + 8 + 8
_MESSAGE_INDEX_HEAD = struct.Struct("<BQHI")
_LITTLE = sys.byteorder == "little"

Compression = Literal["zstd", "lz4", "none"]


class Sink(Protocol):
    def write(self, data: bytes) -> int: ...
    def tell(self) -> int: ...


def _compressor(name: Compression):
    if name == "zstd":
        import zstandard

        return "zstd", zstandard.ZstdCompressor().compress
    if name == "lz4":
        import lz4.frame

        return "lz4", lz4.frame.compress
    return "", None


class McapStream:
    """Writes one MCAP file to ``sink``. Not thread-safe."""

    def __init__(self, sink: Sink, *, chunk_size: int, compression: Compression):
        self.sink = sink
        self.chunk_size = chunk_size
        self._compression, self._compress = _compressor(compression)
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self.channel_message_counts: dict[int, int] = {}
        self.message_count = 0
        self._first_ns: int | None = None
        self._last_ns = 0
        # the open chunk
        self._chunk = bytearray()
        self._index: dict[int, array] = {}
        self._chunk_first_ns = 0
        self._chunk_last_ns = 0
        self._chunk_messages = 0

    # -- records outside the hot path ----------------------------------------------
    def _write_records(self, *records) -> int:
        """Write records to the sink; returns the offset of the first one."""
        rb = RecordBuilder()
        for r in records:
            r.write(rb)
        offset = self.sink.tell()
        self.sink.write(rb.end())
        return offset

    def start(self, profile: str, library: str) -> None:
        self.sink.write(MCAP0_MAGIC)
        self._write_records(Header(profile=profile, library=library))

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._add_to_chunk(schema)
        return schema.id

    def add_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str]
    ) -> int:
        channel = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=metadata,
        )
        self._channels.append(channel)
        self.channel_message_counts[channel.id] = 0
        self._add_to_chunk(channel)
        return channel.id

    def _add_to_chunk(self, record) -> None:
        # schemas and channels go into the chunk before their first message, so a
        # file cut after any complete chunk still describes every message in it
        rb = RecordBuilder()
        record.write(rb)
        self._chunk += rb.end()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self.finish_chunk()
        rb = RecordBuilder()
        Metadata(name=name, metadata=data).write(rb)
        raw = rb.end()
        offset = self.sink.tell()
        self.sink.write(raw)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(raw), name=name))

    # -- the hot path ------------------------------------------------------------------
    def add_message(
        self, channel_id: int, sequence: int, log_ns: int, publish_ns: int, data: bytes
    ) -> None:
        chunk = self._chunk
        index = self._index.get(channel_id)
        if index is None:
            index = self._index[channel_id] = array("Q")
        index.append(log_ns)
        index.append(len(chunk))
        chunk += _MESSAGE_HEAD.pack(
            Opcode.MESSAGE, _MESSAGE_FIXED + len(data), channel_id, sequence, log_ns, publish_ns
        )
        chunk += data
        if self._chunk_messages:
            if log_ns < self._chunk_first_ns:
                self._chunk_first_ns = log_ns
            if log_ns > self._chunk_last_ns:
                self._chunk_last_ns = log_ns
        else:
            self._chunk_first_ns = self._chunk_last_ns = log_ns
        self._chunk_messages += 1
        self.channel_message_counts[channel_id] += 1
        if len(chunk) > self.chunk_size:
            self.finish_chunk()

    # -- chunks --------------------------------------------------------------------------
    def finish_chunk(self) -> None:
        """Close the open chunk (if it holds a message) and write it with its indexes."""
        if not self._chunk_messages:
            return
        data = bytes(self._chunk)
        compressed = self._compress(data) if self._compress else data
        chunk = Chunk(
            compression=self._compression,
            data=compressed,
            message_start_time=self._chunk_first_ns,
            message_end_time=self._chunk_last_ns,
            uncompressed_crc=zlib.crc32(data),
            uncompressed_size=len(data),
        )
        rb = RecordBuilder()
        chunk.write(rb)
        chunk_raw = rb.end()
        chunk_start = self.sink.tell()
        self.sink.write(chunk_raw)
        index_start = self.sink.tell()
        offsets: dict[int, int] = {}
        parts = []
        pos = index_start
        for cid, entries in self._index.items():
            if not _LITTLE:
                entries.byteswap()
            body = entries.tobytes()
            part = _MESSAGE_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 2 + 4 + len(body), cid, len(body))
            offsets[cid] = pos
            pos += len(part) + len(body)
            parts += (part, body)
        index_raw = b"".join(parts)
        self.sink.write(index_raw)
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=self._chunk_first_ns,
                message_end_time=self._chunk_last_ns,
                chunk_start_offset=chunk_start,
                chunk_length=len(chunk_raw),
                message_index_offsets=offsets,
                message_index_length=len(index_raw),
                compression=self._compression,
                compressed_size=len(compressed),
                uncompressed_size=len(data),
            )
        )
        if self._first_ns is None or self._chunk_first_ns < self._first_ns:
            self._first_ns = self._chunk_first_ns
        self._last_ns = max(self._last_ns, self._chunk_last_ns)
        self.message_count += self._chunk_messages
        self._chunk = bytearray()
        self._index = {}
        self._chunk_messages = 0

    # -- the end -------------------------------------------------------------------------
    def finish(self) -> None:
        """The last chunk, DataEnd, the summary section, footer and magic."""
        self.finish_chunk()
        self._write_records(DataEnd(data_section_crc=0))
        summary_start = self.sink.tell()
        rb = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: int, records) -> None:
            start = rb.count
            for r in records:
                r.write(rb)
            offsets.append(SummaryOffset(opcode, summary_start + start, rb.count - start))

        stats = Statistics(
            attachment_count=0,
            channel_count=len(self._channels),
            channel_message_counts=dict(self.channel_message_counts),
            chunk_count=len(self._chunk_indexes),
            message_count=self.message_count,
            message_end_time=self._last_ns,
            message_start_time=self._first_ns or 0,
            metadata_count=len(self._metadata_indexes),
            schema_count=len(self._schemas),
        )
        group(Opcode.SCHEMA, self._schemas)
        group(Opcode.CHANNEL, self._channels)
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, [])
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + rb.count
        for off in offsets:
            off.write(rb)
        summary = rb.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(
            struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start),
            crc,
        )
        self.sink.write(summary)
        self._write_records(
            Footer(
                summary_start=summary_start,
                summary_offset_start=summary_offset_start,
                summary_crc=crc,
            )
        )
        self.sink.write(MCAP0_MAGIC)
