"""Reading recordings record by record, the same way for finalised, truncated and
damaged files.

:class:`RecordingReader` walks the file with mcap's stream reader (CRCs checked,
so a torn chunk is detected rather than decoded as garbage). It yields messages
in file order, which is the order the recorder received them. Damage stops the
walk: :attr:`RecordingReader.damage` then says where and why, and everything
before it has been yielded (chunks are all-or-nothing).
"""

from __future__ import annotations

import heapq
import io
import json
import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, get_chunk_data_stream
from mcap.writer import MCAP0_MAGIC

from lbg_net.errors import LbgError
from lbg_net.record.schema import REJECTED_PREFIX, ChannelSchema, parse_schema

#: a record longer than this is taken as corruption, not allocated
RECORD_SIZE_LIMIT = 256 << 20


class RecordingError(LbgError):
    """A recording is missing, not MCAP, or damaged; the message says which and where."""


@dataclass
class ChannelInfo:
    id: int
    topic: str
    message_encoding: str
    schema: ChannelSchema | None
    metadata: dict[str, str]
    count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None

    @property
    def rejected(self) -> bool:
        return self.topic.startswith(REJECTED_PREFIX)


class RecordedMessage(NamedTuple):
    """One message as recorded (a NamedTuple: one is built per message read)."""

    channel: ChannelInfo
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes


@dataclass
class Damage:
    offset: int
    size: int
    reason: str

    def __str__(self) -> str:
        return f"damaged at byte {self.offset} of {self.size}: {self.reason}"


class RecordingReader:
    """Walk one recording. ``messages()`` can be called once per reader.

    After a walk: ``channels`` (id -> :class:`ChannelInfo` with counts), ``metadata``
    (name -> dict), ``complete`` (reached the end), ``damage`` (or None) and
    ``finalised`` (the file ends with the MCAP magic, i.e. a writer closed it).
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.channels, self.schemas, self.metadata, self.attachments = {}, {}, {}, []
        self.header, self.complete, self.damage = None, False, None
        try:
            self.size = self.path.stat().st_size
            with self.path.open("rb") as f:
                head = f.read(len(MCAP0_MAGIC))
                if self.size >= 2 * len(MCAP0_MAGIC):
                    f.seek(-len(MCAP0_MAGIC), os.SEEK_END)
                    tail = f.read()
                else:
                    tail = b""
        except FileNotFoundError:
            raise RecordingError(f"{self.path}: file not found") from None
        except OSError as exc:
            raise RecordingError(f"{self.path}: cannot read: {exc.strerror}") from None
        if head != MCAP0_MAGIC:
            what = "empty" if self.size == 0 else "not an MCAP file (bad magic)"
            raise RecordingError(f"{self.path}: {what}")
        #: closed by a writer (footer + magic at the end); False after a crash
        self.finalised = tail == MCAP0_MAGIC

    def _record_channel(self, ch: Channel) -> None:
        if ch.id in self.channels:
            return  # the summary section repeats channels
        schema = None
        if ch.schema_id in self.schemas:
            name, enc, data = self.schemas[ch.schema_id]
            schema = parse_schema(name, enc, data)
        self.channels[ch.id] = ChannelInfo(
            ch.id, ch.topic, ch.message_encoding, schema, dict(ch.metadata)
        )

    def records(self, *, emit_messages: bool = True) -> Iterator[object]:
        """Every record in file order (schemas, channels, messages, metadata...),
        stopping at the first damaged one (see :attr:`damage`)."""
        with self.path.open("rb") as f:
            reader = _LeanStreamReader(
                f, validate_crcs=True, emit_chunks=True, record_size_limit=RECORD_SIZE_LIMIT
            )
            it = _unchunked(reader.records)
            while True:
                try:
                    rec = next(it)
                except StopIteration:
                    self.complete = True
                    return
                except Exception as exc:  # noqa: BLE001 - mcap, struct, zstd, lz4 each raise their own types
                    good_end = reader.good_end
                    if good_end == self.size and type(exc).__name__ == "EndOfFile":
                        reason = "file ends after a complete record without a footer (writer did not finish)"
                    else:
                        reason = _describe(exc)
                    self.damage = Damage(good_end, self.size, reason)
                    return
                if type(rec) is Message:  # nearly every record: tested first
                    ch = self.channels.get(rec.channel_id)
                    if ch is None:
                        self.damage = Damage(
                            f.tell(), self.size, f"message on unknown channel {rec.channel_id}"
                        )
                        return
                    ch.count += 1
                    if ch.first_ns is None:
                        ch.first_ns = rec.log_time
                    ch.last_ns = rec.log_time
                    if not emit_messages:
                        continue
                elif isinstance(rec, Schema):
                    self.schemas.setdefault(rec.id, (rec.name, rec.encoding, rec.data))
                elif isinstance(rec, Channel):
                    self._record_channel(rec)
                elif isinstance(rec, Metadata):
                    self.metadata.setdefault(rec.name, dict(rec.metadata))
                elif isinstance(rec, Header):
                    self.header = rec
                elif isinstance(rec, Attachment):
                    self.attachments.append(rec)
                elif isinstance(rec, Footer):
                    pass
                yield rec

    def messages(self) -> Iterator[RecordedMessage]:
        """Messages in file (= arrival) order."""
        channels = self.channels
        for rec in self.records():
            if type(rec) is Message:
                yield RecordedMessage(channels[rec.channel_id], rec.log_time, rec.publish_time, rec.sequence,
                                      rec.data)

    def messages_by_publish_time(self, window_s: float = 1.0) -> Iterator[RecordedMessage]:
        """Messages in publish-time order (see :func:`by_publish_time`): the order they
        were sent in, across hosts, where file order is the order they arrived in."""
        return by_publish_time(self.messages(), window_s)

    def scan(self) -> RecordingReader:
        """Read everything once (counts, metadata, damage) without keeping messages."""
        for _ in self.records(emit_messages=False):
            pass
        return self

    def raise_if_damaged(self) -> None:
        if self.damage is not None:
            raise RecordingError(
                f"{self.path}: {self.damage}; "
                f"`lbg-net recover {self.path}` writes a readable copy of what precedes it"
            )

    @property
    def session(self) -> dict[str, str]:
        return self.metadata.get("lbg.session", {})

    @property
    def session_end(self) -> dict[str, str]:
        return self.metadata.get("lbg.session_end", {})

    def world_spec(self) -> dict | None:
        """The obstacle world stored in the manifest, if any (plain YAML data)."""
        raw = self.session.get("world", "")
        return json.loads(raw) if raw else None

    def span_ns(self) -> tuple[int, int] | None:
        firsts = [c.first_ns for c in self.channels.values() if c.first_ns is not None]
        lasts = [c.last_ns for c in self.channels.values() if c.last_ns is not None]
        return (min(firsts), max(lasts)) if firsts else None


def by_publish_time(messages: Iterable[RecordedMessage], window_s: float = 1.0) -> Iterator[RecordedMessage]:
    """``messages`` (in file order) sorted by publish time, the publisher's HLC
    timestamp, ties in file order. File order is arrival order, and log times never
    decrease in it; a message is held until one logged ``window_s`` after its publish
    time has been read, so the result is exact for messages that reached the recorder
    within ``window_s`` of being published (transport delay plus clock offset between
    hosts; HLCs are NTP-synchronised wall clocks), with at most that much buffered."""
    window_ns = int(window_s * 1e9)
    held: list[tuple[int, int, RecordedMessage]] = []
    for n, m in enumerate(messages):
        heapq.heappush(held, (m.publish_time_ns, n, m))
        horizon = m.log_time_ns - window_ns
        while held[0][0] <= horizon:
            yield heapq.heappop(held)[2]
    while held:
        yield heapq.heappop(held)[2]


class _LeanStreamReader(StreamReader):
    """mcap's stream reader minus the per-chunk message indexes, which list every
    message's offset again and cost more to parse than the messages themselves
    (we read sequentially and never use them). ``good_end`` is the file offset
    after the last record read in full."""

    def __init__(self, f, **kwargs):
        super().__init__(f, **kwargs)
        self._file = f
        self.good_end = 0

    def _read_record(self, opcode: int, length: int):
        end = self._file.tell() + length
        if opcode == Opcode.MESSAGE_INDEX:
            self._stream.read(length)
            rec = None
        else:
            rec = super()._read_record(opcode, length)
        if self._file.tell() < end:
            raise EOFError(f"record of {length} bytes cut short (truncated file)")
        self.good_end = end
        return rec


_RECORD_HEAD = struct.Struct("<BQ")
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time


def _unchunked(records: Iterator[object]) -> Iterator[object]:
    """Records with each chunk's content parsed lazily, one record per ``next``:
    a replay then pays for a chunk message by message instead of in one burst
    at the chunk boundary. The chunk's CRC is checked before its first record.
    Message records (nearly all of them) are unpacked straight from the
    decompressed bytes; the rare schema and channel records go through mcap."""
    for rec in records:
        if not isinstance(rec, Chunk):
            yield rec
            continue
        stream, length = get_chunk_data_stream(rec, validate_crc=True)
        data = stream.read(length) if length else b""
        pos = 0
        while pos < length:
            opcode, size = _RECORD_HEAD.unpack_from(data, pos)
            body = pos + _RECORD_HEAD.size
            pos = body + size
            if pos > length:
                raise ValueError(f"record of {size} bytes overruns its chunk")
            if opcode == Opcode.MESSAGE:
                cid, seq, log_time, publish_time = _MESSAGE_HEAD.unpack_from(data, body)
                yield Message(
                    channel_id=cid,
                    sequence=seq,
                    log_time=log_time,
                    publish_time=publish_time,
                    data=data[body + _MESSAGE_HEAD.size : pos],
                )
            elif opcode in (Opcode.CHANNEL, Opcode.SCHEMA):
                sub = ReadDataStream(io.BytesIO(data[body:pos]))
                yield Channel.read(sub) if opcode == Opcode.CHANNEL else Schema.read(sub)


def _describe(exc: BaseException) -> str:
    if type(exc).__name__ == "EndOfFile":
        return "file ends inside a record (truncated)"
    text = str(exc) or type(exc).__name__
    return f"{type(exc).__name__}: {text}"
