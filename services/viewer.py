"""Viewer service: live telemetry of one rig in Rerun (extra ``viz``).

A raw Zenoh subscription on ``lbg/<rig>/**`` hands each sample to the display
decimator first (so a 1 kHz stream costs a dictionary lookup per sample, not a
decode); samples that are due go into a bounded queue, and the service loop
decodes and logs them to Rerun from one thread. Where it shows is the ``sink``:
``spawn`` a local viewer, ``connect`` to a viewer at ``url`` (a remote operator
station), or ``save`` an .rrd file. See :mod:`lbg_net.viz.telemetry` for the entities.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from lbg_net.errors import DecodeError
from lbg_net.bus.messages import decode
from lbg_net.bus.runtime import Service
from lbg_net.viz.telemetry import DisplayParams, Sink, TelemetryLogger, close_stream, open_stream
from lbg_net.sim.world.obstacles import World


@dataclass(frozen=True)
class ViewerParams:
    """``keys`` default to ``lbg/<rig>/**``. ``world`` draws the obstacle world on
    the map. ``max_queue`` bounds the samples waiting to be logged."""

    rate_hz: float = 30.0
    sink: Literal["spawn", "connect", "save"] = "spawn"
    url: str = ""
    save: Path | None = None
    keys: tuple[str, ...] = ()
    world: Path | None = None
    display: DisplayParams = DisplayParams()
    max_queue: int = 5000

    def __post_init__(self) -> None:
        self.make_sink()

    def make_sink(self) -> Sink:
        return Sink(self.sink, self.url, str(self.save) if self.save else "")


class ViewerService(Service):
    KIND = "viewer"
    Params = ViewerParams

    def setup(self) -> None:
        p: ViewerParams = self.params
        self.rec = open_stream(p.make_sink(), window_s=p.display.window_s)
        self.logger = TelemetryLogger(self.rec, p.display)
        self.logger.log_setup()
        if p.world is not None:
            self.logger.log_world(World.load(p.world))
        self._queue: deque[tuple[int, str, bytes]] = deque()
        self.dropped = 0
        self._epoch_ns = time.time_ns() - time.monotonic_ns()
        keys = p.keys or (f"lbg/{self.rig}/**",)
        self._subs = [self.bus.session.declare_subscriber(k, self._on_sample) for k in keys]

    def _on_sample(self, sample) -> None:
        key = str(sample.key_expr)
        t_ns = self._epoch_ns + time.monotonic_ns()
        if not self.logger.due(key, t_ns):
            return
        if len(self._queue) >= self.params.max_queue:
            self.dropped += 1
            return
        self._queue.append((t_ns, key, sample.payload.to_bytes()))

    def step(self, now: float) -> None:
        q = self._queue
        while q:
            t_ns, key, payload = q.popleft()
            try:
                msg = decode(payload)
            except DecodeError as exc:
                self.bus.rejects.add(key, exc.kind, exc.detail)
                continue
            self.logger.log(key, msg, t_ns)

    def health_detail(self) -> str:
        lg = getattr(self, "logger", None)
        if lg is None:
            return self.fault_detail
        return (
            f"{self.params.sink}: {lg.logged} logged, {lg.skipped} decimated, "
            f"{getattr(self, 'dropped', 0)} dropped"
        )

    def safe_stop(self) -> None:
        for sub in getattr(self, "_subs", ()):
            sub.undeclare()
        if hasattr(self, "rec"):
            self.step(time.monotonic())
            close_stream(self.rec)
