"""The compiled servo loop's timing, and the Python thread that runs it.

A device's compiled loop (e.g. :func:`lbg_net.devices.phantom.sim_servo.run_sim_stylus`)
is one ``nogil`` njit function that calls :func:`begin_cycle` and :func:`end_cycle`
around its body until :func:`should_stop`. Timing mirrors
:class:`lbg_net.bus.runtime.RateLoop`: absolute deadlines; a cycle starting more than
``late_threshold_s`` after its deadline is late; after a stall the missed cycles are
skipped (and counted late) and the body is told how many periods passed (``steps``,
at most ``max_substeps``), so a simulated plant keeps up with the wall clock.

Between cycles the loop sleeps with ``clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)``
to the next deadline (or to ``spin_s`` before it, then busy-waits on the clock);
the thread's timer slack is set to 1 ns. Nothing in it takes the GIL, so a Python
thread spinning, a full garbage collection or a busy bus thread cannot delay it —
only the OS scheduler can (hence ``realtime_priority``: SCHED_FIFO for this thread).
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np
from numba import njit

from lbg_net.bus.runtime import LoopReport
from lbg_net.bus.scheduling import pin_thread, set_fair, set_realtime
from lbg_net.control.servo.config import ServoConfig
from lbg_net.control.servo.machine import monotonic_ns, set_timer_slack_ns, sleep_until_ns
from lbg_net.errors import DeviceError

log = logging.getLogger("lbg_net.control.servo")

# timing record (int64, ns); the loop alone writes the counters, Python reads them
(T_STOP, T_PERIOD_NS, T_LATE_NS, T_SPIN_NS, T_MAX_STEPS, T_DEADLINE_NS, T_CYCLES, T_LATE_CYCLES,
 T_SKIPPED, T_MAX_LATE_NS, T_UNTIL_NS) = range(11)
TIMING_FIELDS = 11


@njit(nogil=True, cache=True)
def should_stop(timing):
    if timing[T_STOP] != 0:
        return True
    return timing[T_UNTIL_NS] > 0 and monotonic_ns() >= timing[T_UNTIL_NS]


@njit(nogil=True, cache=True)
def begin_cycle(timing, lateness_s):
    """Start a cycle: returns (now in ns, periods elapsed since the last cycle)."""
    now = monotonic_ns()
    period = timing[T_PERIOD_NS]
    late = now - timing[T_DEADLINE_NS]
    skipped = 0
    if late > period:
        skipped = late // period
        timing[T_DEADLINE_NS] += skipped * period
    c = timing[T_CYCLES]
    lateness_s[c % lateness_s.size] = max(late, 0) * 1e-9
    timing[T_CYCLES] = c + 1
    timing[T_SKIPPED] += skipped
    if late > timing[T_LATE_NS]:
        timing[T_LATE_CYCLES] += 1
    timing[T_LATE_CYCLES] += skipped
    if late > timing[T_MAX_LATE_NS]:
        timing[T_MAX_LATE_NS] = late
    return now, min(1 + skipped, timing[T_MAX_STEPS])


@njit(nogil=True, cache=True)
def end_cycle(timing):
    """Wait for the next deadline."""
    timing[T_DEADLINE_NS] += timing[T_PERIOD_NS]
    deadline = timing[T_DEADLINE_NS]
    wake = deadline - timing[T_SPIN_NS]
    while monotonic_ns() < wake:
        sleep_until_ns(wake)  # returns early only on a signal: loop
    while monotonic_ns() < deadline:
        pass


@njit(nogil=True, cache=True)
def empty_loop(timing, lateness_s):
    """A compiled loop with no body: the lateness it sees is what the host alone gives a
    thread of its scheduling (the floor under any servo loop; cyclictest's measurement)."""
    while not should_stop(timing):
        begin_cycle(timing, lateness_s)
        end_cycle(timing)


def new_timing(config: ServoConfig) -> np.ndarray:
    t = np.zeros(TIMING_FIELDS, dtype=np.int64)
    t[T_PERIOD_NS] = round(1e9 / config.rate_hz)
    t[T_LATE_NS] = round(config.late_threshold_s * 1e9)
    t[T_SPIN_NS] = round(config.scheduling.spin_s * 1e9)
    t[T_MAX_STEPS] = config.max_substeps
    return t


class ServoThread:
    """Runs one compiled loop ``loop(timing, lateness_s, *args)`` on its own thread.

    :meth:`start` compiles (or loads from the cache) the loop in the caller's thread
    — a call with the stop flag already set runs no cycle — then starts the thread
    (timer slack 1 ns, SCHED_FIFO if configured) and waits for its first cycle.
    """

    def __init__(self, name: str, config: ServoConfig, logger: logging.Logger = log):
        self.name = name
        self.config = config
        self.log = logger
        self.timing = new_timing(config)
        self.lateness_s = np.zeros(config.window)
        self.lateness_s.fill(0.0)   # fault the pages in now, not one by one in the loop
        self.realtime = False
        #: the loop thread's kernel thread id (None until it runs)
        self.native_id: int | None = None
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self, loop, *args, first_cycle_timeout_s: float = 2.0) -> None:
        if self.running:
            raise RuntimeError(f"servo loop {self.name!r} is already running")
        warm = new_timing(self.config)
        warm[T_STOP] = 1
        loop(warm, np.zeros(1), *args)  # compile / load the cache here, not on the servo thread
        t = self.timing
        t[T_STOP] = 0
        t[T_CYCLES] = t[T_LATE_CYCLES] = t[T_SKIPPED] = t[T_MAX_LATE_NS] = 0

        def run() -> None:
            self.native_id = threading.get_native_id()
            self._schedule()
            t[T_DEADLINE_NS] = time.monotonic_ns()
            try:
                loop(t, self.lateness_s, *args)
            except BaseException as exc:  # noqa: BLE001 - reported by stop()/start()
                self._error = exc

        self._error = None
        self._thread = threading.Thread(target=run, name=f"{self.name}-servo", daemon=True)
        self._thread.start()
        deadline = time.monotonic() + first_cycle_timeout_s
        while t[T_CYCLES] == 0 and self._thread.is_alive() and time.monotonic() < deadline:
            time.sleep(0.001)
        if t[T_CYCLES] == 0:
            self.stop()
            raise DeviceError(f"compiled servo loop {self.name!r} ran no cycle within {first_cycle_timeout_s} s"
                              + (f": {self._error!r}" if self._error else ""))

    def _schedule(self) -> None:
        """The calling (loop) thread's scheduling, as the config asks (each refusal warns)."""
        c = self.config.scheduling
        set_timer_slack_ns(1)
        if c.cpus:
            pin_thread(set(c.cpus), self.log)
        set_fair(c.slice_s, c.nice, self.log)
        prio = self.config.realtime_priority
        self.realtime = bool(prio) and set_realtime(prio, self.log)

    def stop(self, timeout_s: float = 2.0) -> None:
        """Ask the loop to stop and wait for it (safe to call twice)."""
        self.timing[T_STOP] = 1
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                raise DeviceError(f"compiled servo loop {self.name!r} did not stop within {timeout_s} s")
            self._thread = None

    def report(self) -> LoopReport:
        """Lateness so far, as :meth:`lbg_net.bus.runtime.LoopStats.report`."""
        t = self.timing.copy()
        n = int(min(t[T_CYCLES], self.lateness_s.size))
        recent = self.lateness_s[:n] if n else np.zeros(1)
        p50, p99 = np.percentile(recent, [50, 99])
        return LoopReport(int(t[T_CYCLES]), int(t[T_LATE_CYCLES]), int(t[T_SKIPPED]),
                          t[T_MAX_LATE_NS] * 1e-9, float(p50), float(p99))
