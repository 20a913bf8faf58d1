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
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from mcap.data_stream import RecordBuilder
from mcap.records import DataEnd, Footer
from mcap.writer import MCAP0_MAGIC

from lbg_net.bus.messages import MAX_PAYLOAD_BYTES
from lbg_net.record.mcap_stream import McapStream
from lbg_net.record.schema import (
    MESSAGE_ENCODING,
    REJECTED_PREFIX,
    SCHEMA_ENCODING,
    Envelope,
    envelope_prefix,
    schema_bytes,
    seq_and_stamp,
)

PROFILE = "lbg"
SESSION_METADATA = "lbg.session"
SESSION_END_METADATA = "lbg.session_end"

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
    """The file the MCAP writer writes to: its own buffer over a raw descriptor,
    written by a background I/O thread, so that

    * a slow or stalled disk never stalls the thread that takes samples off the
      bus: it only sees :attr:`backlog_bytes` grow (and the recorder then drops
      and counts samples instead of blocking Zenoh);
    * after a failed write nothing half-written stays buffered and the file can be
      cut back to the end of the last complete flush (:meth:`rollback`).

    ``write``/``flush``/``sync`` only queue work; an error of the I/O thread is
    raised by the next call of any of them (and by :meth:`close`).
    Subclass and override :meth:`_os_write` to inject failures or slowness (tests).
    """

    BUFFER_BYTES = 1 << 20

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._buf = bytearray()
        self._queued = 0  # bytes accepted (buffer included): the logical file position
        self._offset = 0  # bytes handed to the OS (I/O thread)
        #: end of the last flush whose bytes all reached the OS: a record boundary
        self.good_offset = 0
        self._work: deque[tuple[bytes, bool, bool]] = deque()  # (data, ends a flush, fsync after)
        self._backlog = 0
        self._error: OSError | None = None
        self._closing = False
        self._wake = threading.Condition()
        self._io = threading.Thread(target=self._io_loop, name="mcap-io", daemon=True)
        self._io.start()

    # -- the I/O thread --------------------------------------------------------
    def _os_write(self, data: memoryview) -> int:
        return os.write(self.fd, data)

    def _write_all(self, data: bytes) -> None:
        done = 0
        with memoryview(data) as view:
            while done < len(view):
                with view[done:] as part:
                    n = self._os_write(part)
                done += n
                self._offset += n

    def _io_loop(self) -> None:
        while True:
            with self._wake:
                while not self._work and not self._closing:
                    self._wake.wait()
                if not self._work:
                    return
                data, ends_flush, fsync = self._work.popleft()
            try:
                if data:
                    self._write_all(data)
                if fsync:
                    self.sync_now()
            except OSError as exc:
                with self._wake:
                    self._error = exc
                    self._work.clear()
                    self._backlog = 0
                return
            with self._wake:
                self._backlog -= len(data)
            if ends_flush:
                self.good_offset = self._offset

    def sync_now(self) -> None:
        """fsync, in the calling thread (the I/O thread, or after it stopped)."""
        os.fsync(self.fd)

    # -- the writer's side -----------------------------------------------------
    def _raise_error(self) -> None:
        if self._error is not None:
            raise self._error

    def _submit(self, *, ends_flush: bool = False, fsync: bool = False) -> None:
        self._raise_error()
        data = bytes(self._buf)
        self._buf.clear()
        if not data and not fsync:
            if ends_flush:
                with self._wake:
                    self._work.append((b"", True, False))
                    self._wake.notify()
            return
        with self._wake:
            self._work.append((data, ends_flush, fsync))
            self._backlog += len(data)
            self._wake.notify()

    def write(self, data: bytes) -> int:
        self._raise_error()
        self._buf += data
        self._queued += len(data)
        if len(self._buf) >= self.BUFFER_BYTES:
            self._submit()
        return len(data)

    def tell(self) -> int:
        return self._queued

    @property
    def backlog_bytes(self) -> int:
        """Bytes accepted but not yet handed to the OS."""
        return self._backlog + len(self._buf)

    def flush(self) -> None:
        """Queue everything so far; when written, its end becomes :attr:`good_offset`."""
        self._submit(ends_flush=True)

    def sync(self) -> None:
        """Queue an fsync after everything written so far."""
        self._submit(fsync=True)

    def _stop_io(self, timeout_s: float = 5.0) -> None:
        with self._wake:
            self._closing = True
            self._wake.notify()
        self._io.join(timeout_s)

    def rollback(self, offset: int) -> None:
        """Stop the I/O thread, forget what is queued and cut the file to ``offset`` bytes."""
        with self._wake:
            self._work.clear()
            self._backlog = 0
        self._buf.clear()
        self._stop_io()
        os.ftruncate(self.fd, offset)
        os.lseek(self.fd, offset, os.SEEK_SET)
        self._offset = self._queued = offset

    def close(self) -> None:
        """Write everything queued, stop the I/O thread, close the descriptor."""
        if self.fd < 0:
            return
        try:
            self._submit(ends_flush=True)
            self._stop_io(timeout_s=60.0)
            self._raise_error()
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
        self._writer = McapStream(
            self.sink, chunk_size=options.chunk_size, compression=options.compression
        )
        self._schemas: dict[str, int] = {}
        #: key -> (schema name or "" for rejected, channel id): one lookup per message
        self._channel_of_key: dict[str, tuple[str, int]] = {}
        self._channels: dict[tuple[str, str], int] = {}
        self._topics: dict[int, str] = {}
        #: key -> (header bytes, offset of seq, channel id) of the last valid message
        #: on it, for :meth:`parse_known`
        self._known: dict[str, tuple[bytes, int, int]] = {}
        self.messages = 0
        self.rejected_written = 0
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
            sid = self._writer.add_schema(env.schema, SCHEMA_ENCODING, schema_bytes(env.cls))
            self._schemas[env.schema] = sid
        return sid

    def _channel_id(self, key: str, env: Envelope | None) -> int:
        label = env.schema if env is not None else ""
        known = self._channel_of_key.get(key)
        if known is not None and known[0] == label:
            return known[1]
        cid = self._channels.get((key, label))
        if cid is None:
            if env is None:
                # no schema: bytes kept as they came, so nothing on the bus is lost
                topic = REJECTED_PREFIX + key
                cid = self._writer.add_channel(topic, "", 0, {"rejected": "true"})
            else:
                topic = key
                cid = self._writer.add_channel(
                    key, MESSAGE_ENCODING, self._schema_id(env), {"version": str(env.version)}
                )
            self._channels[(key, label)] = cid
            self._topics[cid] = topic
        self._channel_of_key[key] = (label, cid)
        return cid

    @property
    def channel_counts(self) -> dict[str, int]:
        """Messages written per channel topic (``@rejected/<key>`` for rejected ones)."""
        out: dict[str, int] = {}
        for cid, n in self._writer.channel_message_counts.items():
            out[self._topics[cid]] = out.get(self._topics[cid], 0) + n
        return out

    # -- writing ---------------------------------------------------------------
    def write(self, key: str, payload: bytes, log_ns: int, env: Envelope | None,
              publish_ns: int | None = None) -> None:
        """Add one message. ``env`` None files it under the key's rejected channel.
        ``publish_ns``: when it was published, on the wall clock (Unix ns: the sample's
        HLC timestamp); None: the log time."""
        cid = self._channel_id(key, env)
        seq = env.seq & 0xFFFFFFFF if env is not None else 0
        self._writer.add_message(cid, seq, log_ns, log_ns if publish_ns is None else publish_ns, payload)
        self.messages += 1
        self._unflushed += 1
        if env is None:
            self.rejected_written += 1
            return
        prefix = envelope_prefix(env)
        if payload.startswith(prefix):
            self._known[key] = (prefix, len(prefix), cid)

    def parse_known(self, key: str, payload: bytes) -> tuple[int, int, float] | None:
        """``(channel id, seq, stamp_s)`` of ``payload`` if it has the same header
        (array length, schema, version) as the last valid message on ``key``, read
        without parsing the rest; None otherwise: the caller then parses it with
        :func:`~lbg_net.record.schema.envelope` and calls :meth:`write`.

        The body past ``stamp_s`` is not checked here: the recording keeps the bytes
        as they were on the bus, and whoever reads them (replay receivers, the
        viewer, the training loaders: :func:`lbg_net.bus.messages.decode`) validates them."""
        known = self._known.get(key)
        if known is None or len(payload) > MAX_PAYLOAD_BYTES:
            return None
        prefix, at, cid = known
        if not payload.startswith(prefix):
            return None
        parsed = seq_and_stamp(payload, at)
        if parsed is None:
            return None
        return cid, parsed[0], parsed[1]

    def add(self, cid: int, seq: int, log_ns: int, publish_ns: int, payload: bytes) -> None:
        """Add a message :meth:`parse_known` attributed (times as in :meth:`write`)."""
        self._writer.add_message(cid, seq & 0xFFFFFFFF, log_ns, publish_ns, payload)
        self.messages += 1
        self._unflushed += 1

    @property
    def backlog_bytes(self) -> int:
        """Bytes waiting for the disk (see :attr:`FileSink.backlog_bytes`)."""
        return self.sink.backlog_bytes

    def flush(self) -> None:
        """Close the current chunk and queue everything for the OS."""
        self._writer.finish_chunk()
        self.sink.flush()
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
        good = self.sink.good_offset
        try:
            self.sink.rollback(good)
            tail = minimal_tail()
            os.write(self.sink.fd, tail)
            os.fsync(self.sink.fd)
            outcome = f"file closed at byte {good + len(tail)} (readable up to the last flush)"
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
