"""Bus recorder core: the Zenoh callback only appends raw bytes to a bounded queue;
one writer thread attributes each payload to its message schema and writes MCAP.

The callback never blocks and never decodes: a full queue drops the sample and
counts it. The writer thread owns the :class:`~lbg_net.record.writer.McapLog`;
a write error (disk full) stops recording, rolls the file back to its last
complete flush and closes it (see :meth:`McapLog.abort`), and is reported as
``fault``.
"""

from __future__ import annotations

import errno
import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from lbg_net.errors import DecodeError
from lbg_net.record.schema import envelope
from lbg_net.record.writer import FileSink, McapLog, WriterOptions, summary_metadata
from lbg_net.transport import RejectCounter

log = logging.getLogger("lbg_net.record")

_IDLE_SLEEP_S = 0.005


@dataclass(frozen=True)
class RecorderStats:
    received: int
    written: int
    dropped: int
    rejected: int
    queued: int
    fault: str


class Recorder:
    """Queue + writer thread for one MCAP file.

    ``open_sink`` makes the file object (default :class:`FileSink`); tests pass a
    failing one to exercise the disk-full path. ``rejects`` counts payloads that are
    not a known lbg message (``<key>:<kind>``) and queue drops (``recorder:dropped``).
    """

    def __init__(
        self,
        path: str | Path,
        manifest: dict[str, str],
        *,
        options: WriterOptions = WriterOptions(),
        max_queue: int = 50_000,
        keep_rejected: bool = True,
        rejects: RejectCounter | None = None,
        open_sink: Callable[[Path], FileSink] = FileSink,
    ):
        self.path = Path(path)
        self.max_queue = max_queue
        self.keep_rejected = keep_rejected
        self.rejects = rejects or RejectCounter(log)
        self._queue: deque[tuple[int, str, bytes]] = deque()
        self._received = 0
        self._dropped = 0
        self._rejected = 0
        self.fault = ""
        self._stop = threading.Event()
        self._accepting = True
        # log_time: monotonic (no jumps) anchored to the wall clock once, in ns
        self._epoch_ns = time.time_ns() - time.monotonic_ns()
        self._last_log_ns = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.log = McapLog(self.path, options, manifest, open_sink)
        self._started_ns = time.time_ns()
        self._thread = threading.Thread(target=self._run, name="mcap-writer", daemon=True)
        self._thread.start()

    # -- called from Zenoh's threads -------------------------------------------
    def offer(self, key: str, payload: bytes) -> None:
        """Enqueue one sample (never blocks)."""
        self._received += 1
        if not self._accepting or len(self._queue) >= self.max_queue:
            self._dropped += 1
            self.rejects.add("recorder", "dropped", "queue full or recorder stopped")
            return
        self._queue.append((time.monotonic_ns(), key, payload))

    def on_sample(self, sample) -> None:
        """A ``zenoh.Sample`` handler."""
        self.offer(str(sample.key_expr), sample.payload.to_bytes())

    # -- writer thread ---------------------------------------------------------
    def _write_one(self, mono_ns: int, key: str, payload: bytes) -> None:
        try:
            env = envelope(payload)
        except DecodeError as exc:
            self._rejected += 1
            self.rejects.add(key, exc.kind, exc.detail)
            if not self.keep_rejected or exc.kind == "size":
                return
            env = None
        # log times never decrease: Zenoh may run callbacks on several threads, so a
        # sample can be queued a few µs behind one stamped after it
        log_ns = max(self._epoch_ns + mono_ns, self._last_log_ns)
        self._last_log_ns = log_ns
        self.log.write(key, payload, log_ns, env)

    def _run(self) -> None:
        q = self._queue
        try:
            while True:
                drained = 0
                while q:
                    self._write_one(*q.popleft())
                    drained += 1
                self.log.tick(time.monotonic())
                if self._stop.is_set() and not q:
                    break
                if not drained:
                    time.sleep(_IDLE_SLEEP_S)
            self.log.finish(self._summary("stopped"))
        except OSError as exc:
            name = errno.errorcode.get(exc.errno or 0, "error")
            self._fail(f"write to {self.path} failed ({name}: {exc.strerror})")
        except Exception as exc:  # noqa: BLE001 - any writer bug must still close the file and show in health
            self._fail(f"writer error {exc!r}")

    def _fail(self, what: str) -> None:
        self._accepting = False
        outcome = self.log.abort()
        self.fault = f"{what}; recording stopped; {outcome}"
        log.error("%s", self.fault)
        self._queue.clear()

    def _summary(self, reason: str) -> dict[str, str]:
        return summary_metadata(
            reason=reason,
            stopped_ns=time.time_ns(),
            started_ns=self._started_ns,
            received=self._received,
            written=self.log.messages,
            dropped=self._dropped,
            rejected=self._rejected,
            channel_counts=self.log.channel_counts,
        )

    # -- control -----------------------------------------------------------------
    def stop(self, timeout_s: float = 10.0) -> None:
        """Stop taking samples, write what is queued, finalise the file."""
        self._accepting = False
        self._stop.set()
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            log.error(
                "writer thread did not finish within %.1f s; %s may need `lbg-net recover`",
                timeout_s,
                self.path,
            )

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def stats(self) -> RecorderStats:
        return RecorderStats(
            self._received,
            self.log.messages,
            self._dropped,
            self._rejected,
            len(self._queue),
            self.fault,
        )
