"""Bus recorder core: one thread takes samples off Zenoh's channels in batches and
writes them to MCAP; a background I/O thread (in :class:`FileSink`) writes the file.

Why one thread: with a Python callback per sample, Zenoh runs the callback on a
thread of its own, and that thread and a writer thread hand the GIL back and
forth for every sample, which cost more CPU than the recording itself. Here Zenoh
pushes samples into a bounded :class:`zenoh.handlers.FifoChannel` per
subscription without touching Python, and the recorder thread drains them every
``poll_period_s``, attributes each payload to its message type (a cached header
check, :meth:`~lbg_net.record.writer.McapLog.parse_known`) and adds it to the current
MCAP chunk, bytes as received.

Never blocking the bus, and counting every loss:

* the recorder thread never touches the disk; a slow or stalled disk only makes
  the I/O backlog grow. Past ``max_backlog_bytes`` the recorder keeps taking
  samples off Zenoh but **drops** them (counted: ``dropped`` in
  :class:`RecorderStats`, ``recorder:dropped`` in the rejects, health and the
  session-end metadata) until the backlog is below the limit again;
* a Zenoh FIFO only fills if the recorder thread gets no CPU at all for
  ``max_queue`` samples (26 s at the full simulated setup's 1.9 kHz); Zenoh
  would then wait for it rather than drop;
* samples handed to :meth:`Recorder.offer` (tests, non-Zenoh sources) wait in a
  bounded inbox (``max_queue``); a full inbox drops and counts the same way.

A write error (disk full) stops recording, rolls the file back to its last
complete flush and closes it (see :meth:`McapLog.abort`), undeclares the
subscriptions and is reported as ``fault``.
"""

from __future__ import annotations

import errno
import logging
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import zenoh

from lbg_net.errors import DecodeError
from lbg_net.record.schema import envelope
from lbg_net.record.writer import FileSink, McapLog, WriterOptions, summary_metadata
from lbg_net.bus.transport import RejectCounter

log = logging.getLogger("lbg_net.record")

#: samples taken from one channel before the loop looks at the clock again
_MAX_BATCH = 5000


@dataclass(frozen=True)
class RecorderStats:
    received: int
    written: int
    dropped: int
    rejected: int
    queued: int
    fault: str
    backlog_bytes: int = 0


class Recorder:
    """Subscriptions + recorder thread for one MCAP file.

    ``open_sink`` makes the file object (default :class:`FileSink`); tests pass a
    failing or slow one. ``rejects`` counts payloads that are not a known lbg
    message (``<key>:<kind>``) and dropped samples (``recorder:dropped``).
    ``poll_period_s`` is how often the channels are drained: a message is known
    to have arrived between two drains, and its log time is its sender's stamp
    clamped to that window (see :meth:`_log_ns`). Its publish time is the sample's
    zenoh HLC timestamp (the publisher's wall clock, Unix ns; comparable across hosts
    and causally ordered), or the log time for a sample without one (``offer``, a
    session with timestamping off). Both are on the wall-clock epoch.
    """

    def __init__(
        self,
        path: str | Path,
        manifest: dict[str, str],
        *,
        options: WriterOptions = WriterOptions(),
        max_queue: int = 50_000,
        max_backlog_bytes: int = 64 << 20,
        poll_period_s: float = 0.005,
        keep_rejected: bool = True,
        rejects: RejectCounter | None = None,
        open_sink: Callable[[Path], FileSink] = FileSink,
    ):
        self.path = Path(path)
        self.max_queue = max_queue
        self.max_backlog_bytes = max_backlog_bytes
        self.poll_period_s = poll_period_s
        self.keep_rejected = keep_rejected
        self.rejects = rejects or RejectCounter(log)
        self._inbox: deque[tuple[int, str, bytes]] = deque()
        #: replaced, never mutated, so the recorder thread reads it without a lock
        self._subs: tuple[zenoh.Subscriber, ...] = ()
        self._subs_lock = threading.Lock()
        self._received = 0
        self._dropped = 0  # taken off Zenoh, not written (disk backlog)
        self._refused = 0  # offer()ed into a full inbox
        self._rejected = 0
        self._shedding = False
        self.fault = ""
        self._stop = threading.Event()
        self._accepting = True
        # log_time: monotonic (no jumps) anchored to the wall clock once, in ns
        self._epoch_ns = time.time_ns() - time.monotonic_ns()
        self._last_log_ns = 0
        self._drained_ns = time.monotonic_ns()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.log = McapLog(self.path, options, manifest, open_sink)
        self._started_ns = time.time_ns()
        self._thread = threading.Thread(target=self._run, name="mcap-recorder", daemon=True)
        self._thread.start()

    # -- inputs ------------------------------------------------------------------
    def subscribe(self, session: zenoh.Session, keys: Iterable[str]) -> None:
        """Record every sample on ``keys`` (Zenoh key expressions) from ``session``."""
        new = tuple(
            session.declare_subscriber(key, zenoh.handlers.FifoChannel(self.max_queue))
            for key in keys
        )
        with self._subs_lock:
            self._subs = self._subs + new

    def offer(self, key: str, payload: bytes) -> None:
        """Enqueue one sample from any thread (never blocks)."""
        if not self._accepting or len(self._inbox) >= self.max_queue:
            self._refused += 1  # this thread's own counter: += is not atomic across threads
            self.rejects.add("recorder", "dropped", "inbox full or recorder stopped")
            return
        self._inbox.append((time.monotonic_ns(), key, payload))

    # -- recorder thread -----------------------------------------------------------
    def _log_ns(self, stamp_s: float | None, since_ns: int, now_ns: int) -> int:
        """Log time of a message that reached the recorder after ``since_ns`` and
        was taken at ``now_ns`` (monotonic ns): the sender's stamp clamped to that
        window. A sender on this host stamps with this host's monotonic clock, so
        its stamp is within the transport latency of the arrival; any other stamp
        (another host's clock, a replayed message) lands on an edge of the window,
        which the arrival is inside anyway. Never decreasing in file order."""
        t = now_ns
        if stamp_s is not None and stamp_s == stamp_s:  # (not NaN)
            stamp_ns = stamp_s * 1e9
            t = since_ns if stamp_ns < since_ns else (int(stamp_ns) if stamp_ns < now_ns else now_ns)
        log_ns = self._epoch_ns + t
        if log_ns < self._last_log_ns:
            log_ns = self._last_log_ns
        self._last_log_ns = log_ns
        return log_ns

    def _take(self, since_ns: int, now_ns: int, key: str, payload: bytes, hlc_ns: int | None = None) -> None:
        self._received += 1
        if self._shedding:
            self._dropped += 1
            self.rejects.add("recorder", "dropped", f"disk backlog over {self.max_backlog_bytes} bytes")
            return
        log = self.log
        known = log.parse_known(key, payload)
        if known is not None:
            cid, seq, stamp = known
            log_ns = self._log_ns(stamp, since_ns, now_ns)
            log.add(cid, seq, log_ns, log_ns if hlc_ns is None else hlc_ns, payload)
            return
        try:
            env = envelope(payload)
        except DecodeError as exc:
            self._rejected += 1
            self.rejects.add(key, exc.kind, exc.detail)
            if not self.keep_rejected or exc.kind == "size":
                return
            env = None
        stamp = env.stamp_s if env is not None else None
        log.write(key, payload, self._log_ns(stamp, since_ns, now_ns), env, hlc_ns)

    def _drain(self, batch: int = _MAX_BATCH) -> int:
        """What waits in the channels (up to ``batch`` each) and the inbox; returns how many."""
        self._shedding = self.log.backlog_bytes > self.max_backlog_bytes
        take, mono, n = self._take, time.monotonic_ns, 0
        # everything taken now arrived after the previous drain ended
        since = self._drained_ns
        for sub in self._subs:
            recv = sub.try_recv
            for _ in range(batch):
                s = recv()
                if s is None:
                    break
                ts = s.timestamp
                take(since, mono(), str(s.key_expr), s.payload.to_bytes(),
                     None if ts is None else ts.get_time_as_ntp64().as_nanos())
                n += 1
        q = self._inbox
        while q:
            t, key, payload = q.popleft()
            take(t, t, key, payload)
            n += 1
        self._drained_ns = mono()
        return n

    def _run(self) -> None:
        try:
            while True:
                stopping = self._stop.is_set()  # read before the drain: it is the last one
                n = self._drain(self.max_queue if stopping else _MAX_BATCH)
                self.log.tick(time.monotonic())
                if stopping:
                    break
                if n < _MAX_BATCH:
                    time.sleep(self.poll_period_s)
            # only this thread touches the subscriptions (zenoh raises if one is
            # undeclared while another thread is in its try_recv)
            self._undeclare()
            self.log.finish(self._summary("stopped"))
        except OSError as exc:
            name = errno.errorcode.get(exc.errno or 0, "error")
            self._fail(f"write to {self.path} failed ({name}: {exc.strerror})")
        except Exception as exc:  # noqa: BLE001 - any writer bug must still close the file and show in health
            self._fail(f"writer error {exc!r}")

    def _fail(self, what: str) -> None:
        self._accepting = False
        self._undeclare()  # nothing is taken off Zenoh any more: it must not wait for us
        outcome = self.log.abort()
        self.fault = f"{what}; recording stopped; {outcome}"
        log.error("%s", self.fault)
        self._inbox.clear()

    def _undeclare(self) -> None:
        with self._subs_lock:
            subs, self._subs = self._subs, ()
        for sub in subs:
            try:
                sub.undeclare()
            except (zenoh.ZError, RuntimeError):
                pass  # the session is closed already, or a stuck recorder thread holds it

    def _summary(self, reason: str) -> dict[str, str]:
        return summary_metadata(
            reason=reason,
            stopped_ns=time.time_ns(),
            started_ns=self._started_ns,
            received=self._received + self._refused,
            written=self.log.messages,
            dropped=self._dropped + self._refused,
            rejected=self._rejected,
            channel_counts=self.log.channel_counts,
        )

    # -- control -----------------------------------------------------------------
    def stop(self, timeout_s: float = 10.0) -> None:
        """Stop taking samples, write what has arrived, finalise the file."""
        self._accepting = False
        self._stop.set()
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            log.error(
                "recorder thread did not finish within %.1f s; %s may need `lbg-net recover`",
                timeout_s,
                self.path,
            )
            self._undeclare()  # the recorder thread is stuck: Zenoh must not wait for it

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def stats(self) -> RecorderStats:
        return RecorderStats(
            self._received + self._refused + len(self._inbox),
            self.log.messages,
            self._dropped + self._refused,
            self._rejected,
            len(self._inbox),
            self.fault,
            self.log.backlog_bytes if not self.log.closed else 0,
        )
