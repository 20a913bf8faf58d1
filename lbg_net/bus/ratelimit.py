"""Subscriber-side rate limiting: drop commands that arrive faster than a key's
allowed rate, and count them.

A token bucket per key: ``rate_hz`` tokens a second, at most ``burst`` stored.
A publisher at its nominal rate with jitter never runs dry (a late sample leaves a
token for the next early one); a flood is cut to ``rate_hz`` and the excess is
counted as ``<key>:rate`` in the reject counter, which goes into ``Health.rejected``.
Checked before decoding, so a flood costs one clock read and a dict lookup a sample.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable


class RateLimiter:
    """Token buckets keyed by key expression. ``allow(key)`` is thread-safe."""

    def __init__(self, rate_hz: float, burst: float | None = None,
                 clock: Callable[[], float] = time.monotonic):
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0 (got {rate_hz})")
        self.rate_hz = float(rate_hz)
        # default burst: a tenth of a second of traffic, at least 2 (one early sample after a late one)
        self.burst = float(burst) if burst is not None else max(2.0, 0.1 * rate_hz)
        if not self.burst >= 1:
            raise ValueError(f"burst must be >= 1 (got {self.burst})")
        self._clock = clock
        self._lock = threading.Lock()
        self._buckets: dict[str, list[float]] = {}   # key -> [tokens, last time]
        self.dropped: dict[str, int] = {}

    def allow(self, key: str, now: float | None = None) -> bool:
        t = self._clock() if now is None else now
        with self._lock:
            bucket = self._buckets.get(key)
            if bucket is None:
                self._buckets[key] = [self.burst - 1.0, t]
                return True
            tokens = min(self.burst, bucket[0] + (t - bucket[1]) * self.rate_hz)
            bucket[1] = t
            if tokens >= 1.0:
                bucket[0] = tokens - 1.0
                return True
            bucket[0] = tokens
            self.dropped[key] = self.dropped.get(key, 0) + 1
            return False
