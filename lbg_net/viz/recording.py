"""Show a recording in Rerun without the bus (``lbg-net view FILE.mcap``): the
same entities and decimation as the live viewer, on the recording's log times,
with the obstacle world from the session manifest."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

from lbg_net.errors import ConfigError, DecodeError
from lbg_net.bus.messages import decode
from lbg_net.record.reader import RecordingReader
from lbg_net.viz.telemetry import DisplayParams, Sink, TelemetryLogger, close_stream, open_stream

log = logging.getLogger("lbg_net.viz.recording")


@dataclass(frozen=True)
class ViewReport:
    messages: int
    logged: int
    decimated: int
    undecodable: int
    skipped_channels: dict[str, str]
    damage: str


def view_recording(
    path: str | Path,
    sink: Sink,
    display: DisplayParams = DisplayParams(),
    world: dict | None = None,
) -> ViewReport:
    reader = RecordingReader(path)
    rec = open_stream(sink, window_s=display.window_s)
    logger = TelemetryLogger(rec, display)
    logger.log_setup()
    first = True
    skipped: dict[str, str] = {}
    seen = bad = 0
    try:
        for m in reader.messages():
            if first:
                first = False
                if world is not None:
                    logger.log_world(world)  # given by the user: a bad one is an error
                else:
                    try:
                        logger.log_world(reader.world_spec())
                    except ConfigError as exc:  # a recording's stale world must not stop the view
                        log.warning("%s: world in the manifest not drawn: %s", path, exc)
            ch = m.channel
            if ch.rejected or ch.schema is None or ch.schema.known_class() is None:
                if ch.topic not in skipped:
                    skipped[ch.topic] = (
                        ch.schema.why_unknown()
                        if ch.schema and not ch.rejected
                        else "not decodable"
                    )
                continue
            seen += 1
            if not logger.due(ch.topic, m.log_time_ns):
                continue
            try:
                msg = decode(m.data)
            except DecodeError:
                bad += 1
                continue
            logger.log(ch.topic, msg, m.log_time_ns)
    finally:
        close_stream(rec)
    return ViewReport(seen, logger.logged, logger.skipped, bad, skipped, str(reader.damage or ""))
