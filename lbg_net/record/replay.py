"""Replay a recording onto the bus with its original timing.

Payloads are republished byte for byte, not re-stamped. ``stamp_s`` in a payload
is the sender's monotonic clock and nothing on the receiving side compares it
with its own clock: freshness is judged by receive time
(:meth:`Subscriber.latest_if_fresh`) and an impedance command's validity is the
*duration* ``valid_until_s - stamp_s`` counted from its arrival
(:class:`lbg_net.control.render.ImpedanceRenderer`). So a replayed session
drives inference, guidance, the viewer or a recorder exactly as the live one did.

Timing follows the recorder's log times (when each message arrived at the
recorder), scaled by ``rate`` (2.0 = twice as fast, 0 = as fast as possible).
Channels whose schema this build no longer knows (name, version or fields) are
reported once each and skipped; ``@rejected/`` channels are not replayed.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lbg_net.bus.messages import TOPICS
from lbg_net.record.reader import ChannelInfo, RecordingReader

#: sleeping the last stretch is less precise than this; spin it instead
_SPIN_S = 0.0001


@dataclass(frozen=True)
class ReplayOptions:
    """``keys``: key expressions to replay (empty: all); ``remap``: ``(old, new)``
    key prefixes, matched on whole segments (``lbg/rig1`` -> ``lbg/replay``).
    ``reliable``: publish every key with congestion control BLOCK instead of the
    topic's own QoS (control topics DROP under congestion); None means reliable
    only at ``rate`` 0, where "as fast as possible" would otherwise drop."""

    rate: float = 1.0
    loop: bool = False
    keys: tuple[str, ...] = ()
    remap: tuple[tuple[str, str], ...] = ()
    reliable: bool | None = None

    @property
    def block(self) -> bool:
        return self.reliable if self.reliable is not None else self.rate == 0

    def __post_init__(self) -> None:
        if not self.rate >= 0:
            raise ValueError(f"rate must be >= 0 (got {self.rate})")


@dataclass
class ReplayReport:
    messages: int = 0
    passes: int = 0
    per_key: dict[str, int] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    damage: str = ""
    #: how late each message went out against its schedule, s (the most recent 200 000)
    lateness_s: deque = field(default_factory=lambda: deque(maxlen=200_000))

    def lateness_percentiles(self) -> tuple[float, float, float]:
        """(p50, p99, max) of how late each message went out against its schedule, s."""
        if not self.lateness_s:
            return 0.0, 0.0, 0.0
        a = np.asarray(self.lateness_s)
        p50, p99 = np.percentile(a, [50, 99])
        return float(p50), float(p99), float(a.max())


def parse_remap(items: list[str] | tuple[str, ...]) -> tuple[tuple[str, str], ...]:
    out = []
    for item in items:
        old, sep, new = item.partition("=")
        if not sep or not old or not new:
            raise ValueError(f"--remap wants OLD=NEW, got {item!r}")
        out.append((old.rstrip("/"), new.rstrip("/")))
    return tuple(out)


def remap_key(key: str, remap: tuple[tuple[str, str], ...]) -> str:
    for old, new in remap:
        if key == old or key.startswith(old + "/"):
            return new + key[len(old) :]
    return key


_CONTROL_SUFFIXES = {f"{t.service}/{t.name}": t.control for t in TOPICS}


def is_control_key(key: str) -> bool:
    """Whether ``key`` is a control topic of the bus contract (express, DROP)."""
    parts = key.split("/", 2)
    if len(parts) < 3 or parts[0] != "lbg":
        return False
    return _CONTROL_SUFFIXES.get(parts[2], False)


class Replayer:
    """Republishes one recording on a Zenoh session."""

    def __init__(
        self,
        path: str | Path,
        session,
        options: ReplayOptions = ReplayOptions(),
        *,
        on_note: Callable[[str], None] = lambda text: None,
        record_lateness: bool = True,
    ):
        self.path = Path(path)
        self.session = session
        self.options = options
        self.on_note = on_note
        self.record_lateness = record_lateness
        self._publishers: dict[str, object] = {}
        self._route: dict[int, str | None] = {}
        self._patterns = None
        if options.keys:
            import zenoh

            self._patterns = [zenoh.KeyExpr(k) for k in options.keys]

    def _wanted(self, ch: ChannelInfo, report: ReplayReport) -> str | None:
        """Output key of a channel, or None when it is skipped (said once)."""
        if ch.id in self._route:
            return self._route[ch.id]
        out: str | None = None
        if ch.rejected:
            reason = "payloads the recorder could not attribute to a message type"
        elif ch.schema is None or ch.schema.known_class() is None:
            reason = ch.schema.why_unknown() if ch.schema is not None else "no schema recorded"
        elif self._patterns is not None and not self._selected(ch.topic):
            reason = ""
        else:
            reason = ""
            out = remap_key(ch.topic, self.options.remap)
        if reason:
            report.skipped[ch.topic] = reason
            self.on_note(f"skipping channel {ch.topic}: {reason}")
        self._route[ch.id] = out
        return out

    def _selected(self, topic: str) -> bool:
        import zenoh

        ke = zenoh.KeyExpr(topic)
        return any(p.intersects(ke) for p in self._patterns)

    def _publisher(self, key: str):
        pub = self._publishers.get(key)
        if pub is None:
            from lbg_net.bus.transport import Publisher

            pub = Publisher(self.session, key, is_control_key(key) and not self.options.block)
            self._publishers[key] = pub
        return pub

    def run(self, stop: threading.Event | None = None) -> ReplayReport:
        """Replay (each pass when looping) until the end, ``stop``, or damage."""
        stop = stop or threading.Event()
        report = ReplayReport()
        while not stop.is_set():
            self._route.clear()
            reader = RecordingReader(self.path)
            self._one_pass(reader, report, stop)
            report.passes += 1
            if reader.damage is not None:
                report.damage = str(reader.damage)
                self.on_note(f"{self.path}: {reader.damage}; replayed the messages before it")
                break
            if not self.options.loop or report.messages == 0:
                break
        return report

    def _one_pass(
        self, reader: RecordingReader, report: ReplayReport, stop: threading.Event
    ) -> None:
        rate = self.options.rate
        t0 = first_ns = None
        lateness = report.lateness_s if self.record_lateness else None
        mono = time.monotonic
        for m in reader.messages():
            key = self._wanted(m.channel, report)
            if key is None:
                continue
            if rate > 0:
                if first_ns is None:
                    first_ns, t0 = m.log_time_ns, mono()
                target = t0 + (m.log_time_ns - first_ns) * 1e-9 / rate
                delay = target - mono()
                if delay > 0.05:
                    if stop.wait(delay - _SPIN_S):  # long gaps: stay responsive to stop
                        return
                elif delay > _SPIN_S:
                    time.sleep(delay - _SPIN_S)
                while mono() < target:
                    pass
                self._publisher(key).put_bytes(m.data)
                if lateness is not None:
                    lateness.append(mono() - target)
            else:
                self._publisher(key).put_bytes(m.data)
            report.messages += 1
            report.per_key[key] = report.per_key.get(key, 0) + 1
            if stop.is_set():
                return

    def close(self) -> None:
        for pub in self._publishers.values():
            pub.undeclare()
        self._publishers.clear()


__all__ = ["ReplayOptions", "ReplayReport", "Replayer", "parse_remap", "remap_key"]
