"""Recordings in formats other tools open (``lbg-net export``).

* ``ros2``: an MCAP file of the ROS 2 profile, ``ros2msg`` schemas and CDR messages
  (mapping: :mod:`lbg_net.record.ros2_types`), for Foxglove, ``ros2 bag`` (rosbag2's
  MCAP storage), rosbags and mcap-ros2-support;
* ``json``: an MCAP file with JSON messages and object-shaped JSON Schemas
  (:func:`lbg_net.bus.wire.object_schema`), one channel per lbg key: what Foxglove and
  any JSON reader decode without a ROS type system;
* ``csv``, ``parquet``: a folder with one table per key (parquet needs pyarrow).

Times: every format keeps the recording's log time (when the recorder took the
message, its host's wall clock) and publish time (the publisher's HLC timestamp,
wall clock too), both in ns since the Unix epoch; ROS 2 headers are stamped with the
publish time, and the sender's own ``stamp_s`` (its monotonic clock) and ``seq`` stay
fields. A recording from before HLC timestamps (publish time = the sender's
monotonic stamp) gets its log time as publish time.

A damaged recording exports what precedes the damage; the report says how much.
Messages that do not decode (rejected channels, unknown schema versions, invalid
fields) are skipped and counted per reason.
"""

from __future__ import annotations

import csv
import json
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from lbg_net.bus.messages import Message, decoder_for
from lbg_net.bus.wire import field_specs, json_value, object_schema
from lbg_net.errors import DecodeError, LbgError
from lbg_net.record.mcap_stream import McapStream
from lbg_net.record.reader import ChannelInfo, Damage, RecordedMessage, RecordingReader, by_publish_time
from lbg_net.record.writer import SESSION_METADATA, library_id, summary_metadata

Format = Literal["ros2", "json", "csv", "parquet"]
FORMATS: tuple[str, ...] = ("ros2", "json", "csv", "parquet")
Order = Literal["log", "publish"]
#: publish times below this (2001-09-09) are an older recording's monotonic stamps, not wall clock
WALL_CLOCK_MIN_NS = 10**18
EXPORT_METADATA = "lbg.export"


class ExportError(LbgError):
    """An export cannot run: bad format, a missing optional package, an output in the way."""


def default_output(source: Path, fmt: str) -> Path:
    stem = source.with_suffix("")
    return Path(f"{stem}.{fmt}.mcap") if fmt in ("ros2", "json") else Path(f"{stem}_{fmt}")


def publish_ns(rec: RecordedMessage) -> int:
    """The publish time on the wall clock (see the module docstring)."""
    return rec.publish_time_ns if rec.publish_time_ns >= WALL_CLOCK_MIN_NS else rec.log_time_ns


@dataclass
class ExportReport:
    source: Path
    output: Path
    format: str
    read: int = 0  # messages read from the recording
    exported: int = 0  # lbg messages exported
    records: int = 0  # records written (a ROS 2 standard type adds an extras record)
    skipped: Counter = field(default_factory=Counter)  # reason -> messages
    #: ros2: schema -> messages of a type without a ROS 2 mapping, written as ros2_types.FALLBACK
    fallback: Counter = field(default_factory=Counter)
    damage: Damage | None = None
    finalised: bool = True

    def describe(self) -> str:
        lines = [f"exported {self.exported} of {self.read} messages from {self.source} to {self.output} "
                 f"({self.format}, {self.records} records)"]
        for reason, n in sorted(self.skipped.items()):
            lines.append(f"  skipped {n}: {reason}")
        for schema, n in sorted(self.fallback.items()):
            lines.append(f"  {n} messages of {schema} exported as lbg_msgs/msg/LbgMessage (no ROS 2 mapping "
                         "of its own: every field as JSON, docs/recording.md)")
        if self.damage is not None:
            pct = 100.0 * self.damage.offset / self.damage.size if self.damage.size else 0.0
            lines.append(f"  the recording is damaged: {self.damage}; exported the readable part, the first "
                         f"{self.damage.offset} bytes ({pct:.1f} %)")
        elif not self.finalised:
            lines.append("  the recording was not finalised (no summary); every complete chunk was exported")
        return "\n".join(lines)


class _Decoded:
    """Per-channel decoding with the reasons messages are skipped."""

    def __init__(self, report: ExportReport):
        self.report = report
        self._decoders: dict[int, Callable[[bytes], Message] | str] = {}

    def _decoder(self, ch: ChannelInfo):
        dec = self._decoders.get(ch.id)
        if dec is None:
            if ch.rejected:
                dec = "rejected by the recorder (not an lbg message)"
            elif ch.schema is None or ch.schema.known_class() is None:
                dec = ch.schema.why_unknown() if ch.schema is not None else f"{ch.topic}: no schema"
            else:
                dec = decoder_for(ch.schema.known_class())
            self._decoders[ch.id] = dec
        return dec

    def __call__(self, messages: Iterator[RecordedMessage]) -> Iterator[tuple[RecordedMessage, Message]]:
        report = self.report
        for rec in messages:
            report.read += 1
            dec = self._decoder(rec.channel)
            if type(dec) is str:
                report.skipped[dec] += 1
                continue
            try:
                msg = dec(rec.data)
            except DecodeError as exc:
                report.skipped[f"invalid {exc.kind} ({rec.channel.topic})"] += 1
                continue
            yield rec, msg


class _FileSink:
    """A buffered file with ``write`` and ``tell`` for :class:`McapStream`."""

    def __init__(self, path: Path):
        self.f = path.open("wb", buffering=1 << 20)

    def write(self, data: bytes) -> int:
        return self.f.write(data)

    def tell(self) -> int:
        return self.f.tell()

    def close(self) -> None:
        self.f.close()


def _mcap_out(path: Path, profile: str) -> tuple[McapStream, _FileSink]:
    sink = _FileSink(path)
    stream = McapStream(sink, chunk_size=1 << 20, compression="zstd")
    stream.start(profile=profile, library=library_id())
    return stream, sink


def _ros2_writer(stream: McapStream, cdr: str, report: ExportReport):
    """``write(rec, msg)`` for the ROS 2 format; returns records written."""
    from lbg_net.record import ros2_types as r

    try:
        r.typestore()
    except ImportError as exc:
        raise ExportError(f"--format ros2 needs rosbags ({exc}): pip install 'lbg-net[ros2]'") from None
    schemas: dict[str, int] = {}
    channels: dict[tuple[int, type], tuple] = {}  # (lbg channel id, class) -> (encoder, channel ids)

    def setup(ch: ChannelInfo, cls: type[Message]):
        ids = []
        for rc in r.channels(cls):
            sid = schemas.get(rc.typename)
            if sid is None:
                sid = schemas[rc.typename] = stream.add_schema(rc.typename, "ros2msg", r.ros2msg(rc.typename).encode())
            ids.append(stream.add_channel(r.topic_name(ch.topic) + rc.suffix, "cdr", sid, {}))
        enc = r.cdr_encoder(cls) if cdr == "direct" else r.typestore_encoder(cls)
        return enc, ids, not r.has_mapping(cls)

    def write(rec: RecordedMessage, msg: Message) -> int:
        entry = channels.get((rec.channel.id, type(msg)))
        if entry is None:
            entry = channels[(rec.channel.id, type(msg))] = setup(rec.channel, type(msg))
        enc, ids, fallback = entry
        if fallback:
            report.fallback[msg.SCHEMA] += 1
        pub = publish_ns(rec)
        seq = rec.sequence
        for cid, data in zip(ids, enc(msg, pub)):
            stream.add_message(cid, seq, rec.log_time_ns, pub, data)
        return len(ids)

    return write


def _json_writer(stream: McapStream):
    schemas: dict[type, int] = {}
    channels: dict[tuple[int, type], tuple[int, tuple[str, ...]]] = {}
    # tuples are written as lists by the encoder itself; only fields that may be ±inf/NaN
    # need converting (to null), every other float was validated finite on decoding
    dumps = json.JSONEncoder(allow_nan=False, separators=(",", ":")).encode

    def write(rec: RecordedMessage, msg: Message) -> int:
        cls = type(msg)
        entry = channels.get((rec.channel.id, cls))
        if entry is None:
            sid = schemas.get(cls)
            if sid is None:
                sid = schemas[cls] = stream.add_schema(cls.SCHEMA, "jsonschema",
                                                       json.dumps(object_schema(cls), sort_keys=True).encode())
            nonfinite = tuple(s.name for s in field_specs(cls) if not s.finite)
            entry = channels[(rec.channel.id, cls)] = (stream.add_channel(rec.channel.topic, "json", sid, {}),
                                                       nonfinite)
        cid, nonfinite = entry
        d = msg.__dict__  # exactly the fields, in order
        if nonfinite:
            d = dict(d)
            for n in nonfinite:
                d[n] = json_value(d[n])
        stream.add_message(cid, rec.sequence, rec.log_time_ns, publish_ns(rec), dumps(d).encode())
        return 1

    return write


class _Tables:
    """Rows per key, for csv and parquet: log and publish time, then the message's fields."""

    def __init__(self) -> None:
        self.columns: dict[str, tuple[type[Message], dict[str, list]]] = {}

    def add(self, rec: RecordedMessage, msg: Message) -> int:
        entry = self.columns.get(rec.channel.topic)
        if entry is None:
            names = ["log_time_ns", "publish_time_ns", *(s.name for s in field_specs(type(msg)))]
            entry = self.columns[rec.channel.topic] = (type(msg), {n: [] for n in names})
        cls, cols = entry
        if type(msg) is not cls:  # another type on the same key: its own table
            return self.add(_retopic(rec, f"{rec.channel.topic}@{type(msg).SCHEMA}"), msg)
        cols["log_time_ns"].append(rec.log_time_ns)
        cols["publish_time_ns"].append(publish_ns(rec))
        d = msg.__dict__
        for name, values in cols.items():
            if name in d:
                values.append(d[name])
        return 1


def _retopic(rec: RecordedMessage, topic: str) -> RecordedMessage:
    ch = rec.channel
    renamed = ChannelInfo(ch.id, topic, ch.message_encoding, ch.schema, ch.metadata)
    return RecordedMessage(renamed, rec.log_time_ns, rec.publish_time_ns, rec.sequence, rec.data)


def table_name(topic: str) -> str:
    """File name (no extension) of a key's table: ``lbg/rig1/wheel/state`` -> ``lbg.rig1.wheel.state``."""
    return topic.replace("/", ".")


def _csv_cell(v):
    if type(v) in (tuple, dict):
        return json.dumps(v if type(v) is dict else list(v))
    return v


def _write_csv(tables: _Tables, out: Path) -> None:
    for topic, (_, cols) in tables.columns.items():
        with (out / f"{table_name(topic)}.csv").open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(cols)
            for row in zip(*cols.values()):
                w.writerow([_csv_cell(v) for v in row])


def _write_parquet(tables: _Tables, out: Path) -> None:
    pa, pq = _pyarrow()
    for topic, (cls, cols) in tables.columns.items():
        types = {s.name: s.type for s in field_specs(cls)}
        arrays = {}
        for name, values in cols.items():
            tp = types.get(name, int)
            if tp == dict[str, int]:
                arrays[name] = pa.array([list(v.items()) for v in values], type=pa.map_(pa.string(), pa.int64()))
            elif tp == tuple[float, ...]:
                arrays[name] = pa.array([list(v) for v in values], type=pa.list_(pa.float64()))
            elif tp == tuple[str, ...]:
                arrays[name] = pa.array([list(v) for v in values], type=pa.list_(pa.string()))
            else:
                arrays[name] = pa.array(values, type={float: pa.float64(), int: pa.uint64(), bool: pa.bool_(),
                                                      str: pa.string()}[tp])
        pq.write_table(pa.table(arrays, metadata={"lbg.schema": cls.SCHEMA, "lbg.version": str(cls.VERSION)}),
                       out / f"{table_name(topic)}.parquet")


def _pyarrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ExportError("--format parquet needs pyarrow: pip install 'lbg-net[parquet]' "
                          "(or use --format csv)") from None
    return pa, pq


def _prepare(out: Path, fmt: str, overwrite: bool) -> None:
    if out.exists() and not overwrite:
        raise ExportError(f"{out} exists (pass --force to overwrite)")
    if fmt in ("csv", "parquet"):
        if out.exists() and not out.is_dir():
            raise ExportError(f"{out} is a file; --format {fmt} writes a folder of tables")
        out.mkdir(parents=True, exist_ok=True)
    else:
        out.parent.mkdir(parents=True, exist_ok=True)


def export(source: str | Path, out: str | Path | None = None, fmt: Format = "ros2", *, order: Order = "log",
           cdr: Literal["direct", "typestore"] = "direct", overwrite: bool = False, reorder_window_s: float = 1.0,
           progress: Callable[[int], None] | None = None) -> ExportReport:
    """Export the recording ``source`` to ``out`` (default: beside it, see :func:`default_output`).

    ``order``: ``log`` keeps file order (arrival at the recorder), ``publish`` sorts by
    publish time (HLC: the order messages were sent in across hosts; see
    :func:`lbg_net.record.reader.by_publish_time`). ``cdr`` (ros2): ``direct`` packs CDR
    with :func:`~lbg_net.record.ros2_types.cdr_encoder`, ``typestore`` through rosbags
    (the reference, ~10x slower). ``progress(n)`` is called with the messages read so far,
    every 10 000 messages. Raises :class:`ExportError` or
    :class:`~lbg_net.record.reader.RecordingError`; a damaged file is not an error (see
    :attr:`ExportReport.damage`)."""
    if fmt not in FORMATS:
        raise ExportError(f"unknown format {fmt!r} (known: {', '.join(FORMATS)})")
    if order not in ("log", "publish"):
        raise ExportError(f"unknown order {order!r} (log or publish)")
    source = Path(source)
    reader = RecordingReader(source)  # raises RecordingError for a missing or non-MCAP file
    out = Path(out) if out is not None else default_output(source, fmt)
    if out.resolve() == source.resolve():
        raise ExportError(f"{out} is the recording itself")
    if fmt == "parquet":
        _pyarrow()  # fail before reading anything
    _prepare(out, fmt, overwrite)
    report = ExportReport(source, out, fmt, finalised=reader.finalised)
    messages = reader.messages() if order == "log" else by_publish_time(reader.messages(), reorder_window_s)
    decoded = _Decoded(report)(messages)
    if fmt in ("ros2", "json"):
        stream, sink = _mcap_out(out, "ros2" if fmt == "ros2" else "")
        try:
            write = _ros2_writer(stream, cdr, report) if fmt == "ros2" else _json_writer(stream)
            _run(decoded, write, report, progress)
            stream.add_metadata(SESSION_METADATA, reader.session)
            stream.add_metadata(EXPORT_METADATA, _export_metadata(report, order))
            stream.finish()
        finally:
            sink.close()
    else:
        tables = _Tables()
        _run(decoded, tables.add, report, progress)
        (_write_csv if fmt == "csv" else _write_parquet)(tables, out)
    report.damage = reader.damage
    return report


def _run(decoded, write, report: ExportReport, progress) -> None:
    records = exported = 0
    for rec, msg in decoded:
        records += write(rec, msg)
        exported += 1
        if progress is not None and exported % 10_000 == 0:
            progress(report.read)
    report.records, report.exported = records, exported
    if progress is not None:
        progress(report.read)


def _export_metadata(report: ExportReport, order: str) -> dict[str, str]:
    return summary_metadata(source=str(report.source), format=report.format, order=order, read=report.read,
                            exported=report.exported, skipped=dict(report.skipped),
                            damage=str(report.damage) if report.damage else "")


def message_total(source: str | Path) -> int | None:
    """Messages in a finalised recording's summary (for a progress bar), else None."""
    from mcap.reader import make_reader

    try:
        with Path(source).open("rb") as f:
            summary = make_reader(f).get_summary()
    except Exception:  # noqa: BLE001 - no summary (crashed recorder) or damage: no total
        return None
    return summary.statistics.message_count if summary and summary.statistics else None
