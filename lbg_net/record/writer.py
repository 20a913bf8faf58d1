"""Crash-safe MCAP writing: one channel per key expression and message schema,
chunked and compressed, flushed on time as well as size, fsync'd periodically.

Durability: a chunk is closed and written at least every ``flush_period_s``
(and whenever it exceeds ``chunk_size``), so after a SIGKILL the file holds every
chunk up to the last flush and ``lbg-net recover`` can read them; the file is
``fsync``'d every ``fsync_period_s``, which bounds what a power loss costs.

A failed write (``ENOSPC``, EIO) rolls the file back to the end of the last
complete flush and closes it with a minimal valid tail (DataEnd + Footer without
a summary section), so it stays a readable MCAP file up to that point.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from mcap.data_stream import RecordBuilder
from mcap.records import DataEnd, Footer
from mcap.writer import MCAP0_MAGIC, CompressionType, Writer

from lbg_net.record.schema import (
    MESSAGE_ENCODING,
    REJECTED_PREFIX,
    SCHEMA_ENCODING,
    Envelope,
    schema_bytes,
)

PROFILE = "lbg"
SESSION_METADATA = "lbg.session"
SESSION_END_METADATA = "lbg.session_end"

_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}


@dataclass(frozen=True)
class WriterOptions:
    """``chunk_size`` bytes (uncompressed) per chunk at most; ``flush_period_s``
    closes a chunk on time so at most that much is lost on a crash;
    ``fsync_period_s`` forces the data to disk (power loss)."""

    chunk_size: int = 512 * 1024
    compression: Literal["zstd", "lz4", "none"] = "zstd"
    flush_period_s: float = 0.5
    fsync_period_s: float = 1.0

    def __post_init__(self) -> None:
        if self.chunk_size < 1024:
            raise ValueError(f"chunk_size must be >= 1024 bytes (got {self.chunk_size})")
        if not 0 < self.flush_period_s <= 1.0:
            raise ValueError(f"flush_period_s must be in (0, 1] s (got {self.flush_period_s})")
        if not self.fsync_period_s > 0:
            raise ValueError(f"fsync_period_s must be > 0 (got {self.fsync_period_s})")


class FileSink:
    """The file the MCAP writer writes to: its own buffer over a raw descriptor, so
    that after a failed write nothing half-written stays buffered and the file can
    be cut back to a record boundary (:meth:`rollback`).

    Subclass and override :meth:`_os_write` to inject failures (tests)."""

    BUFFER_BYTES = 1 << 20

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._buf = bytearray()
        self._offset = 0  # bytes handed to the OS

    def _os_write(self, data: memoryview) -> int:
        return os.write(self.fd, data)

    def write(self, data: bytes) -> int:
        self._buf += data
        if len(self._buf) >= self.BUFFER_BYTES:
            self._drain()
        return len(data)

    def _drain(self) -> None:
        done = 0
        try:
            with memoryview(self._buf) as view:
                while done < len(view):
                    with view[done:] as part:
                        n = self._os_write(part)
                    done += n
                    self._offset += n
        finally:
            del self._buf[:done]

    def tell(self) -> int:
        return self._offset + len(self._buf)

    def flush(self) -> None:
        self._drain()

    def sync(self) -> None:
        os.fsync(self.fd)

    def rollback(self, offset: int) -> None:
        """Forget the buffer and cut the file to ``offset`` bytes."""
        self._buf.clear()
        os.ftruncate(self.fd, offset)
        os.lseek(self.fd, offset, os.SEEK_SET)
        self._offset = offset

    def close(self) -> None:
        if self.fd < 0:
            return
        try:
            self._drain()
        finally:
            os.close(self.fd)
            self.fd = -1


def minimal_tail() -> bytes:
    """DataEnd + Footer (no summary) + magic: closes a data section into a valid file."""
    rb = RecordBuilder()
    DataEnd(0).write(rb)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(rb)
    return rb.end() + MCAP0_MAGIC


def library_id() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        ours = version("lbg-net")
    except PackageNotFoundError:
        ours = "unknown"
    return f"lbg_net/{ours}; mcap-python/{version('mcap')}"


class McapLog:
    """An MCAP file being written. Not thread-safe: one writer thread owns it."""

    def __init__(
        self,
        path: str | Path,
        options: WriterOptions,
        manifest: dict[str, str],
        open_sink: Callable[[Path], FileSink] = FileSink,
    ):
        self.path = Path(path)
        self.options = options
        self.sink = open_sink(self.path)
        self._writer = Writer(
            self.sink, chunk_size=options.chunk_size, compression=_COMPRESSION[options.compression]
        )
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str], int] = {}
        self.channel_counts: dict[str, int] = {}
        self.messages = 0
        self.rejected_written = 0
        self.good_offset = 0
        self.closed = False
        self._unflushed = 0
        self._last_flush = self._last_sync = time.monotonic()
        self._writer.start(profile=PROFILE, library=library_id())
        self._writer.add_metadata(SESSION_METADATA, manifest)
        self.flush()
        self.sync()

    # -- channels ------------------------------------------------------------
    def _schema_id(self, env: Envelope) -> int:
        sid = self._schemas.get(env.schema)
        if sid is None:
            sid = self._writer.register_schema(env.schema, SCHEMA_ENCODING, schema_bytes(env.cls))
            self._schemas[env.schema] = sid
        return sid

    def _channel_id(self, key: str, env: Envelope | None) -> int:
        label = env.schema if env is not None else ""
        cid = self._channels.get((key, label))
        if cid is None:
            if env is None:
                # no schema: bytes kept as they came, so nothing on the bus is lost
                cid = self._writer.register_channel(
                    REJECTED_PREFIX + key, "", 0, {"rejected": "true"}
                )
            else:
                cid = self._writer.register_channel(
                    key, MESSAGE_ENCODING, self._schema_id(env), {"version": str(env.version)}
                )
            self._channels[(key, label)] = cid
        return cid

    # -- writing ---------------------------------------------------------------
    def write(self, key: str, payload: bytes, log_ns: int, env: Envelope | None) -> None:
        """Add one message. ``env`` None files it under the key's rejected channel.
        publish_time is the sender's stamp (its monotonic clock, ns) when known."""
        cid = self._channel_id(key, env)
        if env is not None and env.stamp_s is not None and env.stamp_s >= 0:
            publish_ns, seq = int(env.stamp_s * 1e9), env.seq & 0xFFFFFFFF
        else:
            publish_ns, seq = log_ns, 0
        self._writer.add_message(
            cid, log_time=log_ns, data=payload, publish_time=publish_ns, sequence=seq
        )
        self.messages += 1
        self._unflushed += 1
        topic = key if env is not None else REJECTED_PREFIX + key
        self.channel_counts[topic] = self.channel_counts.get(topic, 0) + 1
        if env is None:
            self.rejected_written += 1

    def flush(self) -> None:
        """Close the current chunk and hand everything to the OS."""
        self._writer.flush()
        self.good_offset = self.sink.tell()
        self._unflushed = 0
        self._last_flush = time.monotonic()

    def sync(self) -> None:
        self.sink.sync()
        self._last_sync = time.monotonic()

    def tick(self, now: float) -> None:
        """Time-based durability: flush and fsync when their periods have passed."""
        if self._unflushed and now - self._last_flush >= self.options.flush_period_s:
            self.flush()
        if now - self._last_sync >= self.options.fsync_period_s:
            self.sync()

    def finish(self, summary: dict[str, str]) -> None:
        """Write the end-of-session metadata and the summary, fsync and close."""
        self._writer.add_metadata(SESSION_END_METADATA, summary)
        self._writer.finish()
        self.sink.flush()
        self.sink.sync()
        self.sink.close()
        self.closed = True

    def abort(self) -> str:
        """After a failed write: cut back to the last complete flush, close the file
        with a minimal tail. Returns what happened (for health and logs)."""
        try:
            self.sink.rollback(self.good_offset)
            tail = minimal_tail()
            os.write(self.sink.fd, tail)
            os.fsync(self.sink.fd)
            outcome = f"file closed at byte {self.good_offset + len(tail)} (readable up to the last flush)"
        except OSError as exc:
            outcome = (
                f"could not close the file ({exc.strerror}); "
                f"`lbg-net recover {self.path}` reads it up to the last flush"
            )
        finally:
            try:
                os.close(self.sink.fd)
            except OSError:
                pass
            self.sink.fd = -1
            self.closed = True
        return outcome


def summary_metadata(**values: object) -> dict[str, str]:
    """MCAP metadata values are strings: JSON for everything but strings."""
    return {
        k: v if isinstance(v, str) else json.dumps(v, sort_keys=True) for k, v in values.items()
    }
