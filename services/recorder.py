"""Recorder service: every sample on ``lbg/**`` (or the configured keys) into an
MCAP file, without ever slowing the bus.

Raw Zenoh subscriptions on the bus's session (``bus.session``, not the typed
:meth:`Bus.subscriber`: nothing is decoded and every message type is kept), each
with a FIFO channel that one recorder thread drains in batches; it picks each
payload's channel by its schema name and writes chunked, compressed MCAP, bytes
as received (see :mod:`lbg_net.record.recorder`). Payloads that are not a known
lbg message go to a ``@rejected/<key>`` channel and are counted; samples dropped
because the disk is behind are counted as ``recorder:dropped``; both show in
health. SIGINT/SIGTERM finalise the file; a disk-full error stops recording,
closes the file at its last flush and puts the service in ``fault``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar, Literal

from lbg_net.errors import ConfigError
from lbg_net.record.manifest import SessionInfo, build_manifest
from lbg_net.record.recorder import Recorder
from lbg_net.record.writer import FileSink, WriterOptions
from lbg_net.bus.runtime import Service


@dataclass(frozen=True)
class RecorderParams:
    """``path`` may contain ``{rig}`` and ``{time}`` (UTC, ``YYYYmmdd-HHMMSS``);
    relative paths are relative to the setup file. ``keys`` are Zenoh key
    expressions. ``max_queue`` is the capacity (samples) of each subscription's
    Zenoh channel; ``max_backlog_mb`` how much may wait for the disk before
    samples are dropped (and counted); ``poll_period_s`` how often the channels
    are drained (the resolution of the log times). ``setup_file`` is stored in the manifest, and the model files and
    world it names are found there too."""

    rate_hz: float = 10.0
    path: Path = Path("recordings/{rig}-{time}.mcap")
    keys: tuple[str, ...] = ("lbg/**",)
    chunk_size: int = 512 * 1024
    compression: Literal["zstd", "lz4", "none"] = "zstd"
    flush_period_s: float = 0.5
    fsync_period_s: float = 1.0
    max_queue: int = 50_000
    max_backlog_mb: float = 64.0
    poll_period_s: float = 0.005
    keep_rejected: bool = True
    operator: str = ""
    subject: str = ""
    notes: str = ""
    label: str = ""
    models: tuple[Path, ...] = ()
    setup_file: Path | None = None
    world: Path | None = None

    def __post_init__(self) -> None:
        if not self.keys:
            raise ValueError("keys must name at least one key expression")
        if self.max_queue < 1:
            raise ValueError(f"max_queue must be >= 1 (got {self.max_queue})")
        if not self.max_backlog_mb > 0:
            raise ValueError(f"max_backlog_mb must be > 0 (got {self.max_backlog_mb})")
        if not 0 < self.poll_period_s <= 0.05:
            raise ValueError(f"poll_period_s must be in (0, 0.05] s (got {self.poll_period_s})")
        WriterOptions(self.chunk_size, self.compression, self.flush_period_s, self.fsync_period_s)


def expand_path(template: Path, rig: str) -> Path:
    """Fill in ``{rig}`` and ``{time}``; never reuse an existing file (a restarted
    recorder, or two in the same second, get ``-1``, ``-2``... suffixes)."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    path = Path(str(template).format(rig=rig, time=stamp))
    n = 0
    candidate = path
    while candidate.exists():
        n += 1
        candidate = path.with_name(f"{path.stem}-{n}{path.suffix}")
    return candidate


class RecorderService(Service):
    KIND = "recorder"
    Params = RecorderParams
    #: makes the MCAP file object; a subclass may swap it (tests inject a full disk)
    open_sink: ClassVar[Callable[[Path], FileSink]] = FileSink

    def setup(self) -> None:
        p: RecorderParams = self.params
        self.path = expand_path(p.path, self.rig)
        info = SessionInfo(
            operator=p.operator,
            subject=p.subject,
            notes=p.notes,
            label=p.label,
            setup_file=p.setup_file,
            world=p.world,
            models=p.models,
        )
        manifest = build_manifest(info, rig=self.rig, keys=p.keys, params=dataclasses.asdict(p))
        options = WriterOptions(p.chunk_size, p.compression, p.flush_period_s, p.fsync_period_s)
        try:
            self.recorder = Recorder(
                self.path,
                manifest,
                options=options,
                max_queue=p.max_queue,
                max_backlog_bytes=int(p.max_backlog_mb * (1 << 20)),
                poll_period_s=p.poll_period_s,
                keep_rejected=p.keep_rejected,
                rejects=self.bus.rejects,
                open_sink=type(self).open_sink,
            )
        except OSError as exc:
            raise ConfigError(
                f"cannot create {self.path}: {exc.strerror}", key="params.path"
            ) from None
        self.recorder.subscribe(self.bus.session, p.keys)
        self.log.info("recording %s to %s", ", ".join(p.keys), self.path)

    def step(self, now: float) -> None:
        if self.recorder.fault:
            self.set_fault(self.recorder.fault)

    def health_detail(self) -> str:
        if not hasattr(self, "recorder"):
            return self.fault_detail
        s = self.recorder.stats()
        counts = (
            f"{s.written} written, {s.dropped} dropped, {s.rejected} rejected, "
            f"{s.backlog_bytes // 1024} KiB waiting for the disk"
        )
        return (
            f"{self.fault_detail} ({counts})"
            if self.fault_detail
            else f"{self.path.name}: {counts}"
        )

    def safe_stop(self) -> None:
        if hasattr(self, "recorder"):
            self.recorder.stop()
            s = self.recorder.stats()
            self.log.info(
                "closed %s: %d messages, %d dropped, %d rejected",
                self.path,
                s.written,
                s.dropped,
                s.rejected,
            )
