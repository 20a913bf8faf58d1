"""Human-readable description of a recording (``lbg-net info``)."""

from __future__ import annotations

import json
from datetime import UTC, datetime

from lbg_net.record.reader import RecordingReader

_SHORT_KEYS = (
    "rig",
    "operator",
    "subject",
    "notes",
    "started_utc",
    "host",
    "setup_file",
    "world_file",
)


def _utc(ns: int) -> str:
    return datetime.fromtimestamp(ns / 1e9, UTC).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3] + "Z"


def describe(reader: RecordingReader, *, full: bool = False) -> str:
    """Channels (key, schema, count, rate), duration, manifest. ``reader`` must be scanned."""
    lines = [
        f"file        {reader.path} ({reader.size} bytes, "
        f"{'finalised' if reader.finalised else 'NOT finalised'})"
    ]
    if reader.header is not None:
        lines.append(
            f"written by  {reader.header.library} (profile {reader.header.profile or '-'})"
        )
    span = reader.span_ns()
    if span:
        dur = (span[1] - span[0]) / 1e9
        lines.append(f"time        {_utc(span[0])} .. {_utc(span[1])}  ({dur:.3f} s)")
    else:
        dur = 0.0
        lines.append("time        (no messages)")
    total = sum(c.count for c in reader.channels.values())
    lines.append(f"messages    {total} on {len(reader.channels)} channels")
    lines.append("")
    lines.append(f"{'channel':<44}{'schema':<28}{'count':>9}{'rate Hz':>10}")
    for ch in sorted(reader.channels.values(), key=lambda c: c.topic):
        if ch.schema is None:
            schema = "(none)"
        else:
            schema = f"{ch.schema.name} v{ch.schema.version}"
            if ch.schema.known_class() is None:
                schema += " ?"
        rate = ch.count / dur if dur > 0 else 0.0
        lines.append(f"{ch.topic:<44}{schema:<28}{ch.count:>9}{rate:>10.1f}")
    unknown = [
        c
        for c in reader.channels.values()
        if c.schema is not None and c.schema.known_class() is None
    ]
    if unknown:
        lines.append(
            "? = schema unknown to this build: "
            + "; ".join(c.schema.why_unknown() for c in unknown)
        )
    man = reader.session
    if man:
        lines += ["", "manifest"]
        for k in _SHORT_KEYS:
            if man.get(k):
                lines.append(f"  {k:<12}{man[k]}")
        software = json.loads(man.get("software") or "{}")
        if software:
            lines.append(
                "  software    " + ", ".join(f"{k} {v}" for k, v in sorted(software.items()))
            )
        for row in json.loads(man.get("models") or "[]"):
            lines.append(
                f"  model       {row['path']} sha256 {row['sha256'][:16]} ({row['bytes']} bytes)"
            )
        if full:
            lines += [
                "  recorder    " + man.get("recorder_params", ""),
                "",
                "setup YAML",
                man.get("setup_yaml", ""),
            ]
    end = reader.session_end
    if end:
        lines.append(
            f"  ended       {end.get('reason', '?')}: received {end.get('received')}, "
            f"written {end.get('written')}, dropped {end.get('dropped')}, rejected {end.get('rejected')}"
        )
    if "lbg.recovered" in reader.metadata:
        rec = reader.metadata["lbg.recovered"]
        lines.append(f"  recovered   from {rec.get('source')}: {rec.get('damage') or 'no damage'}")
    return "\n".join(lines)
