"""Rewrite a damaged or unfinalised recording into a readable, finalised one.

The damaged file is read record by record with the mcap stream reader (CRCs
checked) and every record before the first bad one is copied: schemas,
channels, messages, metadata and attachments. A ``lbg.recovered`` metadata
record says what was saved and why the rest was not.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from lbg_net.record.reader import RecordingError, RecordingReader
from lbg_net.record.writer import PROFILE, library_id, summary_metadata


@dataclass(frozen=True)
class RecoverReport:
    source: Path
    output: Path
    messages: int
    channels: int
    first_ns: int | None
    last_ns: int | None
    was_finalised: bool
    damage: str

    @property
    def duration_s(self) -> float:
        if self.first_ns is None or self.last_ns is None:
            return 0.0
        return (self.last_ns - self.first_ns) / 1e9

    def describe(self) -> str:
        state = "finalised" if self.was_finalised else "not finalised"
        tail = f"; stopped at: {self.damage}" if self.damage else "; no damage found"
        return (
            f"{self.source} ({state}): saved {self.messages} messages on {self.channels} channels, "
            f"{self.duration_s:.3f} s, to {self.output}{tail}"
        )


def default_output(path: Path) -> Path:
    return path.with_name(f"{path.stem}.recovered{path.suffix or '.mcap'}")


def recover(path: str | Path, output: str | Path | None = None) -> RecoverReport:
    """Copy every readable record of ``path`` into ``output`` (default
    ``<name>.recovered.mcap``) and finalise it. Raises :class:`RecordingError` if
    ``path`` is not an MCAP file at all (nothing to save)."""
    src = Path(path)
    out = Path(output) if output is not None else default_output(src)
    if out.resolve() == src.resolve():
        raise RecordingError(f"{out}: the output must not overwrite the damaged file")
    reader = RecordingReader(src)
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    messages = 0
    first = last = None
    with out.open("wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile=PROFILE, library=library_id())
        for rec in reader.records():
            if isinstance(rec, Schema):
                if rec.id not in schema_ids:
                    schema_ids[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel):
                if rec.id not in channel_ids:
                    channel_ids[rec.id] = w.register_channel(
                        rec.topic,
                        rec.message_encoding,
                        schema_ids.get(rec.schema_id, 0),
                        dict(rec.metadata),
                    )
            elif isinstance(rec, Message):
                cid = channel_ids.get(rec.channel_id)
                if cid is None:
                    continue
                w.add_message(
                    cid,
                    log_time=rec.log_time,
                    data=rec.data,
                    publish_time=rec.publish_time,
                    sequence=rec.sequence,
                )
                messages += 1
                first = rec.log_time if first is None else min(first, rec.log_time)
                last = rec.log_time if last is None else max(last, rec.log_time)
            elif isinstance(rec, Metadata):
                w.add_metadata(rec.name, dict(rec.metadata))
            elif isinstance(rec, Attachment):
                w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
        damage = str(reader.damage) if reader.damage else ""
        if not reader.finalised and not damage:
            damage = "file ends without a footer (writer did not finish)"
        w.add_metadata(
            "lbg.recovered",
            summary_metadata(
                source=str(src),
                messages=messages,
                channels=len(channel_ids),
                was_finalised=reader.finalised,
                damage=damage,
            ),
        )
        w.finish()
    return RecoverReport(
        src, out, messages, len(channel_ids), first, last, reader.finalised, damage
    )


__all__ = ["RecordingError", "RecoverReport", "default_output", "recover"]
