"""Service runtime: typed params, a fixed-rate loop with late-cycle statistics,
health publication, liveliness, and a clean stop on SIGINT/SIGTERM.

A service subclasses :class:`Service`, names its ``Params`` dataclass, declares
publishers and subscribers in :meth:`Service.setup`, does one cycle of work in
:meth:`Service.step` and puts its outputs in a safe state in
:meth:`Service.safe_stop`, which runs on every exit path.

Parameters named in ``LIVE_PARAMS`` can be changed while it runs (:mod:`lbg_net.bus.params`):
:meth:`Service.prepare_params` readies a change off the loop, :meth:`Service.apply_params`
applies it on the loop thread between two cycles.
"""

from __future__ import annotations

import gc
import logging
import os
import signal
import threading
import time
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from lbg_net.bus import catalog
from lbg_net.bus.messages import Health, health_topic
from lbg_net.bus.params import ParamServer
from lbg_net.bus.scheduling import set_realtime  # noqa: F401 - re-exported: services import it from here
from lbg_net.bus.transport import Bus

log = logging.getLogger("lbg_net.bus.runtime")

HEALTH_PERIOD_S = 0.5
#: Set by the launcher for its children: its pid, so a service stops when it is orphaned.
LAUNCHER_PID_ENV = "LBG_LAUNCHER_PID"


class RealtimeBoost:
    """Raises each bus thread that runs a servo service's command handler to just
    below the servo loop, once: the handler holds the GIL while it decodes, and if
    the OS preempted it there the real-time loop would wait behind it (priority
    inversion)."""

    def __init__(self, priority: int, logger: logging.Logger = log):
        self.priority = priority
        self._log = logger
        self._threads: set[int] = set()

    def __call__(self) -> None:
        if self.priority > 1 and threading.get_ident() not in self._threads:
            self._threads.add(threading.get_ident())
            set_realtime(self.priority - 1, self._log)


@dataclass(frozen=True)
class LoopReport:
    cycles: int
    late_cycles: int
    skipped_cycles: int
    max_late_s: float
    p50_late_s: float
    p99_late_s: float

    @property
    def late_fraction(self) -> float:
        return self.late_cycles / self.cycles if self.cycles else 0.0


class LoopStats:
    """Lateness of each cycle's start against its deadline.

    A cycle is *late* when it starts more than ``late_threshold_s`` after its
    deadline; cycles skipped to catch up after a stall count as late too."""

    def __init__(self, late_threshold_s: float, window: int = 8192):
        self.late_threshold_s = late_threshold_s
        self.cycles = 0
        self.late_cycles = 0
        self.skipped_cycles = 0
        self.max_late_s = 0.0
        self._recent = np.zeros(window)

    def record(self, lateness_s: float, skipped: int = 0) -> None:
        self._recent[self.cycles % self._recent.size] = lateness_s
        self.cycles += 1
        self.skipped_cycles += skipped
        if lateness_s > self.late_threshold_s:
            self.late_cycles += 1
        self.late_cycles += skipped
        self.max_late_s = max(self.max_late_s, lateness_s)

    def report(self) -> LoopReport:
        n = min(self.cycles, self._recent.size)
        recent = self._recent[:n] if n else np.zeros(1)
        p50, p99 = np.percentile(recent, [50, 99])
        return LoopReport(self.cycles, self.late_cycles, self.skipped_cycles, self.max_late_s, float(p50), float(p99))


class SubstepClock:
    """How many ``dt`` steps a device simulation owes at time ``now``: one per servo
    cycle, and after a stall (cycles skipped by the loop) the time that passed, so
    simulated time keeps up with the wall clock as a real device's would. At most
    ``max_steps`` at once: after a longer stall the rest is dropped (the loop counts
    that stall as late cycles anyway)."""

    def __init__(self, dt: float, max_steps: int = 25):
        self.dt = dt
        self.max_steps = max_steps
        self._sim_t: float | None = None

    def due(self, now: float) -> int:
        if self._sim_t is None:
            self._sim_t = now - self.dt
        n = round((now - self._sim_t) / self.dt)
        if n > self.max_steps:
            self._sim_t = now
            return self.max_steps
        n = max(1, n)
        self._sim_t += n * self.dt
        return n


class RateLoop:
    """Calls ``body(now)`` at ``rate_hz`` on absolute deadlines until ``stop`` is set."""

    def __init__(self, rate_hz: float, late_threshold_s: float = 1e-3):
        self.period = 1.0 / rate_hz
        self.stats = LoopStats(late_threshold_s)

    def run(self, body, stop: threading.Event, until: float | None = None) -> None:
        period = self.period
        deadline = time.monotonic()
        while not stop.is_set():
            now = time.monotonic()
            if until is not None and now >= until:
                return
            lateness = now - deadline
            skipped = 0
            if lateness > period:
                # a stall: drop the missed cycles rather than running them back to back
                skipped = int(lateness // period)
                deadline += skipped * period
            self.stats.record(max(lateness, 0.0), skipped)
            body(now)
            deadline += period
            delay = deadline - time.monotonic()
            if delay > 0:
                stop.wait(delay) if delay > 0.02 else time.sleep(delay)


class Service:
    """Base class of every lbg service. Subclasses set ``KIND`` (a kind of
    :mod:`lbg_net.bus.catalog`, which declares its segment, role and topics) and ``Params``."""

    KIND: ClassVar[str] = ""
    Params: ClassVar[type] = object
    #: dotted params paths (and everything under them) a live set may change; the rest is
    #: refused (e.g. ``rate_hz``: the loop and subscriptions are made once, in setup)
    LIVE_PARAMS: ClassVar[tuple[str, ...]] = ()
    #: freeze the heap (set by the process that runs only this service): every object alive
    #: (modules, models, the bus) moves to the collector's permanent generation, so a full
    #: garbage collection in the loop walks only what the loop made (100 rigs' inference
    #: period p99 12.1 -> 7.1 ms). Collected and frozen before :meth:`setup` (the imports:
    #: the slow full collection happens before any subscription exists), frozen again after
    #: it, without a collection, so the first cycle follows the set-up as before. Cyclic
    #: garbage among those objects is never collected: right for a process that lives for
    #: its service.
    freeze_heap: bool = False

    def __init__(self, name: str, rig: str, params: Any, bus: Bus, device: Any = None):
        self.name = name
        self.rig = rig
        self.params = params
        self.bus = bus
        self.device = device
        self.log = logging.getLogger(f"lbg_net.{name}")
        self.state = "starting"
        self.fault_detail = ""
        self.seq = 0
        rate = getattr(params, "rate_hz", 50.0)
        self.loop = RateLoop(rate, getattr(params, "late_threshold_s", 1e-3))
        self.stop_event = threading.Event()
        self._health_pub = None
        self._next_health = 0.0
        self.param_server: ParamServer | None = None

    # -- hooks for subclasses -------------------------------------------------
    def setup(self) -> None:
        """Declare publishers/subscribers, open devices."""

    def step(self, now: float) -> None:
        """One cycle of work at ``params.rate_hz``."""

    def safe_stop(self) -> None:
        """Put every output in its safe state (zero force, robot stopped). Runs on every exit."""

    def health_detail(self) -> str:
        return self.fault_detail

    @classmethod
    def check_device(cls, params: Any, driver_cls: type, device_params: Any) -> None:
        """Check ``params`` against the device ``driver_cls(device_params)`` will be; the setup
        loader calls it before anything starts (a ValueError refuses the setup, naming
        ``services.<name>.params``). Default: nothing to check."""

    def prepare_params(self, new: Any) -> Any:
        """Ready a live change off the loop thread (validated ``new`` params, differing from
        ``self.params`` only in ``LIVE_PARAMS``); the result goes to :meth:`apply_params`.
        Slow work (loading models) belongs here; raising ConfigError refuses the set."""
        return None

    def apply_params(self, new: Any, prepared: Any = None) -> None:
        """Apply a live change, on the loop thread before the next cycle. The default only
        replaces ``self.params``; services whose state is built from params rebuild it."""
        self.params = new

    # -- runtime -------------------------------------------------------------
    def next_seq(self) -> int:
        self.seq += 1
        return self.seq

    def set_fault(self, detail: str) -> None:
        if self.state != "fault" or detail != self.fault_detail:
            self.log.error("fault: %s", detail)
        self.state, self.fault_detail = "fault", detail

    def clear_fault(self) -> None:
        if self.state == "fault":
            self.log.info("recovered from fault: %s", self.fault_detail)
        self.state, self.fault_detail = "running", ""

    def health(self) -> Health:
        rep = self.loop.stats.report()
        return Health(
            seq=self.next_seq(),
            stamp_s=time.monotonic(),
            service=self.name,
            state=self.state,
            rate_hz=1.0 / self.loop.period,
            cycles=rep.cycles,
            late_cycles=rep.late_cycles,
            max_late_s=rep.max_late_s,
            p99_late_s=rep.p99_late_s,
            rejected=self.bus.rejects.snapshot(),
            detail=self.health_detail(),
        )

    def publish_health(self) -> None:
        if self._health_pub is not None:
            self._health_pub.put(self.health())

    def _cycle(self, now: float) -> None:
        params = self.param_server
        if params is not None and params.pending:
            params.apply_pending()
        self.step(now)
        if now >= self._next_health:
            self._next_health = now + HEALTH_PERIOD_S
            self.publish_health()

    def run(self, duration_s: float | None = None) -> None:
        """Set up, loop until stopped (or ``duration_s``), then stop safely and clean up."""
        self.bus.declare_alive(self.name)
        self._health_pub = self.bus.publisher(health_topic(catalog.spec(self.KIND).segment if self.KIND else self.name))
        self.param_server = ParamServer(self)
        try:
            if self.freeze_heap:
                gc.collect()
                gc.freeze()
            self.setup()
            if self.freeze_heap:
                gc.freeze()   # what setup imported and built (e.g. numba and the models)
            if self.state == "starting":
                self.state = "running"
            until = time.monotonic() + duration_s if duration_s else None
            self.loop.run(self._cycle, self.stop_event, until)
        finally:
            self.state = "stopping"
            self.param_server.close()
            try:
                self.safe_stop()
            finally:
                self.publish_health()
                self.bus.close()

    def request_stop(self, *_: object) -> None:
        self.stop_event.set()

    def install_signal_handlers(self) -> None:
        signal.signal(signal.SIGINT, self.request_stop)
        signal.signal(signal.SIGTERM, self.request_stop)

    def stop_when_orphaned(self, parent_pid: int, period_s: float = 0.1) -> threading.Thread:
        """Stop (safely, as on SIGTERM) once ``parent_pid`` is no longer our parent: a
        launcher killed with SIGKILL cannot stop its services, so they notice themselves."""

        def watch() -> None:
            while not self.stop_event.wait(period_s):
                if os.getppid() != parent_pid:
                    self.log.warning("launcher (pid %d) is gone: stopping", parent_pid)
                    self.request_stop()

        thread = threading.Thread(target=watch, name=f"{self.name}-orphan-watch", daemon=True)
        thread.start()
        return thread
