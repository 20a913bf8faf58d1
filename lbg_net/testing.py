"""Test doubles that production code may also use (demos, dry runs), and loopback
Zenoh sessions for tests and benchmarks.

:func:`listener_config` / :func:`connector_config`: peer mode, multicast off, a
listener on a free 127.0.0.1 port and sessions that connect to it; :func:`wait_for`
polls a condition.

:class:`FakeHD` is an in-memory OpenHaptics HD layer (the
:class:`lbg_net.devices.phantom.openhaptics.HDLayer` interface): a tool you place,
nominal limits you choose, errors you inject, and a scheduler that runs the driver's
servo callback only when you :meth:`FakeHD.tick` it (deterministic tests) or, with
``threaded=True``, on a background thread at ``rate_hz`` (like the HD scheduler).
It behaves like the HD API where the driver depends on it: forces may only be set
inside a frame (otherwise ``HD_ILLEGAL_BEGIN``-style errors are queued), errors
wait on a stack until popped, a failed init returns the invalid handle.
"""

from __future__ import annotations

import contextlib
import math
import os
import random
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from dataclasses import dataclass, field, replace
from typing import ClassVar

import numpy as np

from lbg_net.bus.config import SessionConfig
from lbg_net.bus import messages as _messages
from lbg_net.bus.messages import DRIVE, REGISTRY, DriveCommand, Message, Similarity, StylusImpedanceCommand
from lbg_net.bus.transport import Bus, open_session
from lbg_net.ops.fuzz import example
from lbg_net.ops.launch import free_port

HD_INVALID_HANDLE = 0xFFFFFFFF
HD_INVALID_OPERATION = 0x0103
HD_ILLEGAL_END = 0x0401
HD_FRAME_ERROR = 0x0402


class FakeHD:
    """Fake HD layer with a settable tool and recorded forces.

    Parameters
    ----------
    max_force_n, max_continuous_force_n : nominal forces the "device" reports (N)
    max_stiffness_n_mm, max_damping_ns_mm : nominal stiffness/damping, per mm as OpenHaptics reports
    init_error : HD error code hdInitDevice fails with (0: it succeeds)
    threaded : run scheduled callbacks on a thread at ``rate_hz`` once the scheduler starts
    """

    def __init__(self, *, max_force_n: float = 3.3, max_continuous_force_n: float = 0.88,
                 max_stiffness_n_mm: float = 1.26, max_damping_ns_mm: float = 0.005,
                 init_error: int = 0, threaded: bool = False, rate_hz: float = 1000.0):
        self.nominal = {0x2603: max_force_n, 0x2604: max_continuous_force_n,
                        0x2602: max_stiffness_n_mm, 0x2609: max_damping_ns_mm}
        self.init_error = init_error
        self.threaded = threaded
        self.rate_hz = rate_hz
        self.position_mm = np.zeros(3)
        self.velocity_mm_s = np.zeros(3)
        self.buttons = 0
        self.forces: list[np.ndarray] = []       # every force set, in order (N)
        self.force_enabled = False
        self.scheduler_running = False
        self.device_open = False
        self.in_frame = False
        self.ticks = 0
        self._errors: list[tuple[int, int]] = []
        self._callbacks: dict[int, Callable[[], bool]] = {}
        self._next_handle = 1
        self._lock = threading.RLock()
        self._thread: threading.Thread | None = None

    # -- test controls ----------------------------------------------------------
    def place(self, position_mm, velocity_mm_s=(0.0, 0.0, 0.0)) -> None:
        self.position_mm = np.asarray(position_mm, dtype=float).reshape(3)
        self.velocity_mm_s = np.asarray(velocity_mm_s, dtype=float).reshape(3)

    def inject_error(self, code: int, internal: int = 0) -> None:
        self._errors.append((code, internal))

    def tick(self, n: int = 1) -> None:
        """Run every scheduled callback ``n`` times (one scheduler tick each)."""
        for _ in range(n):
            with self._lock:
                for handle, cb in list(self._callbacks.items()):
                    if not cb():
                        self._callbacks.pop(handle, None)
                self.ticks += 1

    @property
    def last_force(self) -> np.ndarray:
        return self.forces[-1] if self.forces else np.zeros(3)

    # -- HDLayer ------------------------------------------------------------------
    def init_device(self, name: str | None) -> int:
        if self.init_error:
            self._errors.append((self.init_error, 0))
            return HD_INVALID_HANDLE
        self.device_open = True
        return 1

    def close_device(self, handle: int) -> None:
        self.device_open = False

    def enable_force(self) -> None:
        self.force_enabled = True

    def start_scheduler(self) -> None:
        self.scheduler_running = True
        if self.threaded:
            self._thread = threading.Thread(target=self._run, name="fake-hd-scheduler", daemon=True)
            self._thread.start()
        else:
            self.tick()  # the first servo tick happens as the scheduler starts

    def stop_scheduler(self) -> None:
        self.scheduler_running = False
        if self._thread is not None:
            self._thread.join(1.0)
            self._thread = None

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        deadline = time.monotonic()
        while self.scheduler_running:
            self.tick()
            deadline += period
            delay = deadline - time.monotonic()
            if delay > 0:
                time.sleep(delay)

    def schedule_async(self, callback: Callable[[], bool]) -> int:
        with self._lock:
            handle = self._next_handle
            self._next_handle += 1
            self._callbacks[handle] = callback
        return handle

    def unschedule(self, handle: int) -> None:
        with self._lock:
            self._callbacks.pop(handle, None)

    def run_sync(self, callback: Callable[[], None]) -> None:
        if not self.scheduler_running:
            self._errors.append((HD_INVALID_OPERATION, 0))
            return
        with self._lock:  # between two ticks, as the HD scheduler would
            callback()

    def begin_frame(self, handle: int) -> None:
        if self.in_frame:
            self._errors.append((HD_FRAME_ERROR, 0))
        self.in_frame = True

    def end_frame(self, handle: int) -> None:
        if not self.in_frame:
            self._errors.append((HD_ILLEGAL_END, 0))
        self.in_frame = False

    def get_double(self, code: int) -> float:
        if code not in self.nominal:
            self._errors.append((0x0100, 0))  # HD_INVALID_ENUM
            return 0.0
        return float(self.nominal[code])

    def get_transform(self):
        m = np.eye(4)
        m[3, :3] = self.position_mm
        return m.tolist()

    def get_velocity(self):
        return self.velocity_mm_s.tolist()

    def get_buttons(self) -> int:
        return self.buttons

    def set_force(self, force_n) -> None:
        if not self.in_frame:
            self._errors.append((HD_INVALID_OPERATION, 0))
            return
        self.forces.append(np.array(force_n, dtype=float).reshape(3))

    def pop_error(self) -> tuple[int, int] | None:
        return self._errors.pop(0) if self._errors else None


# --------------------------------------------------------------------------- loopback sessions


def listener_config() -> tuple[SessionConfig, str]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    return SessionConfig(mode="peer", listen=(endpoint,)), endpoint


def connector_config(endpoint: str) -> SessionConfig:
    return SessionConfig(mode="peer", listen=("tcp/127.0.0.1:0",), connect=(endpoint,))


class LoopbackHub:
    """One listening peer session on a free loopback port; every :meth:`bus` connects to
    it. :meth:`close` closes the buses (a service may have closed its own) and the hub."""

    def __init__(self, rig: str = "rig1"):
        cfg, self.endpoint = listener_config()
        self.rig = rig
        self.hub = open_session(cfg)
        self.buses: list[Bus] = []

    def bus(self, rig: str | None = None) -> Bus:
        b = Bus.open(connector_config(self.endpoint), rig or self.rig)
        self.buses.append(b)
        return b

    def close(self) -> None:
        for b in self.buses:
            try:
                b.close()
            except Exception:  # noqa: BLE001 - a service may have closed its bus already
                pass
        self.hub.close()


def wait_for(pred, timeout: float = 5.0, period: float = 0.01) -> bool:
    """Poll ``pred`` until it is true or ``timeout`` passes; returns its last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(period)
    return bool(pred())


def wait_quiet(count, quiet_s: float, timeout: float = 10.0, period: float = 0.01) -> bool:
    """Wait until ``count()`` has not changed for ``quiet_s``: true if it went quiet
    within ``timeout``. For "this stops": a stream that keeps going never passes, one
    that stops passes however late a loaded host delivers its last messages."""
    deadline = time.monotonic() + timeout
    last, since = count(), time.monotonic()
    while time.monotonic() < deadline:
        time.sleep(period)
        n, now = count(), time.monotonic()
        if n != last:
            last, since = n, now
        elif now - since >= quiet_s:
            return True
    return False


@dataclass(frozen=True)
class StopTiming:
    """When a loop that publishes stamped states (``seq``, ``stamp_s``, ``stop_reason``)
    stopped after an event, on its own stamps (same-host monotonic clock)."""

    stopped_after_s: float   # event -> first state with a stop reason
    allowed_s: float         # the contract's bound + 3 cycles + the loop's own stall
    stall_s: float           # its longest cycle beyond one, from its stamps
    drove_until_then: bool   # no state between the event and the stop had a stop reason
    reason: str

    @property
    def within(self) -> bool:
        return 0 < self.stopped_after_s <= self.allowed_s and self.drove_until_then


def stop_timing(states, event_s: float, bound_s: float, rate_hz: float, lead_s: float = 0.04) -> StopTiming | None:
    """:class:`StopTiming` of the first state stamped after ``event_s`` with a stop reason
    (None: none yet); the stall is measured from ``lead_s`` before the event."""
    after = [st for st in list(states) if st.stamp_s >= event_s - lead_s]
    stop = next((st for st in after if st.stamp_s > event_s and st.stop_reason), None)
    if stop is None:
        return None
    cycle = 1.0 / rate_hz
    gaps = [b.stamp_s - a.stamp_s for a, b in zip(after, after[1:]) if b.stamp_s <= stop.stamp_s]
    stall = max(0.0, max(gaps, default=cycle) - cycle)
    drove = all(not st.stop_reason for st in after if event_s < st.stamp_s < stop.stamp_s)
    return StopTiming(stop.stamp_s - event_s, bound_s + 3 * cycle + stall, stall, drove, stop.stop_reason)


def delivered(subscriber, msg) -> bool:
    """True once ``subscriber``'s latest message is ``msg`` (an in-process service's input
    has arrived: order proven by identity, not by a sleep)."""
    rec = subscriber.latest()
    return rec is not None and rec.msg == msg


class DrivePublisher(threading.Thread):
    """Publishes a drive command at 50 Hz, like the teleop service (``linear_m_s`` may be changed
    while it runs); ``alive`` also declares the teleop liveliness token, which closing the bus drops."""

    def __init__(self, bus: Bus, linear_m_s: float, angular_rad_s: float = 0.0, alive: bool = False):
        super().__init__(daemon=True)
        self.pub = bus.publisher(DRIVE)
        self.token = bus.declare_alive("teleop") if alive else None
        self.angular_rad_s = angular_rad_s
        self.linear_m_s = linear_m_s
        self.stop = threading.Event()

    def run(self) -> None:
        seq = 0
        while not self.stop.wait(0.02):
            seq += 1
            self.pub.put(DriveCommand(seq=seq, stamp_s=time.monotonic(), linear_m_s=self.linear_m_s,
                                      angular_rad_s=self.angular_rad_s))


class StandingRobot:
    """Built by :func:`standing_robot`."""


def standing_robot():
    """A robot link with nothing behind it, as a real robot's: it stands at (1, 0) with a
    1 m echo, has no software reset and publishes no truth (tests of the proxy's contract)."""
    from lbg_net.control.skid_steer import SkidSteerParams
    from lbg_net.devices.robot.base import RobotFeedback, RobotLink
    from lbg_net.devices.robot.sim import SimRobotLinkParams

    class Standing(RobotLink, StandingRobot):
        Params = SimRobotLinkParams
        kinematics = SkidSteerParams()

        def _send(self, left_rad_s: float, right_rad_s: float) -> None:
            pass

        def poll(self, now: float) -> RobotFeedback:
            return RobotFeedback(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, True, 2.0)

    return Standing()


class ServiceThread:
    """A service running in a daemon thread (tests), with a parameter client on ``observer``:
    started, then awaited until it answers its params; :meth:`stop` joins it."""

    def __init__(self, svc, observer: Bus, timeout_s: float = 15.0):
        from lbg_net.bus.params import ParamClient

        self.svc = svc
        self.thread = threading.Thread(target=svc.run, daemon=True)
        self.thread.start()
        self.client = ParamClient(observer, svc.rig, source="test")
        if not wait_for(self._answers, timeout=timeout_s):
            raise TimeoutError(f"service {svc.name} did not answer its params in {timeout_s:g} s")

    def _answers(self) -> bool:
        from lbg_net.bus.params import ParamTimeout

        try:
            return self.client.get(self.svc.name) is not None
        except ParamTimeout:
            return False

    def stop(self) -> None:
        self.svc.request_stop()
        self.thread.join(10)
        if self.thread.is_alive():
            raise TimeoutError(f"service {self.svc.name} did not stop in 10 s")


# --------------------------------------------------------------------------- the message catalog


#: log times of :func:`write_recording` start here (wall clock: exports keep it as publish time)
BASE_NS = 1_800_000_000 * 10**9


def catalog() -> list[type[Message]]:
    """Every message type of the bus (``lbg_net.bus.messages.REGISTRY``), by schema name."""
    return sorted(REGISTRY.values(), key=lambda c: c.SCHEMA)


def catalog_samples(cls: type[Message], n: int = 6, seed: int = 0) -> list[Message]:
    """``n`` valid messages of ``cls`` (random in their ranges, :func:`lbg_net.ops.fuzz.example`),
    ``seq`` 0..n-1; a Similarity's scores include -inf (a model the window is outside of), a
    stylus path is whole (x, y, z) points as its contract says (the codec checks only its length)."""
    rng = random.Random(f"{cls.SCHEMA}:{seed}")
    out = []
    for i in range(n):
        msg = example(cls, rng, seq=i)
        if cls is Similarity and i % 2:
            msg = replace(msg, scores=(-1.5, -math.inf), models=("expert", "novice"))
        if cls is StylusImpedanceCommand:
            msg = replace(msg, path_m=msg.path_m[: len(msg.path_m) // 3 * 3])
        out.append(msg)
    return out


@contextlib.contextmanager
def synthetic_message_type() -> Iterator[type[Message]]:
    """A message type that is not in the catalog (a stand-in for one added later), with a
    field of every kind the codec has, registered while the context lasts."""

    @dataclass(frozen=True, kw_only=True)
    class SyntheticNew(Message):
        SCHEMA: ClassVar[str] = "lbg.test.SyntheticNew"
        VERSION: ClassVar[int] = 3
        gain: float = _messages._rng(-10.0, 10.0)
        count: int = _messages._rng(0)
        flag: bool = False
        label: str = ""
        values: tuple[float, ...] = _messages._rng(finite=False, n_max=8)
        names: tuple[str, ...] = ()
        tallies: dict[str, int] = field(default_factory=dict)

    assert SyntheticNew.SCHEMA not in REGISTRY
    _messages._register(SyntheticNew)
    try:
        yield SyntheticNew
    finally:
        REGISTRY.pop(SyntheticNew.SCHEMA, None)
        for table in (_messages._CHECKS, _messages._ENCODERS, _messages._DECODERS, _messages._BODY_DECODERS):
            table.pop(SyntheticNew, None)


def write_recording(path: str | Path, messages: dict[str, list[Message]], step_ns: int = 1_000_000
                    ) -> dict[str, list[tuple[Message, int, int]]]:
    """Write ``key -> messages`` (interleaved, key by key, ``step_ns`` apart from ``BASE_NS``)
    into an MCAP file with the recorder's writer; returns key -> [(message, log ns, publish
    ns)] in file order."""
    from lbg_net.bus.messages import encode
    from lbg_net.record.schema import envelope
    from lbg_net.record.writer import McapLog, WriterOptions

    log = McapLog(path, WriterOptions(), {"operator": "test"})
    written: dict[str, list[tuple[Message, int, int]]] = {k: [] for k in messages}
    n = 0
    for i in range(max(len(v) for v in messages.values())):
        for key, msgs in messages.items():
            if i < len(msgs):
                payload = encode(msgs[i])
                log_ns, pub_ns = BASE_NS + step_ns * n, BASE_NS + step_ns * n - 1234
                log.write(key, payload, log_ns, envelope(payload), pub_ns)
                written[key].append((msgs[i], log_ns, pub_ns))
                n += 1
    log.finish({})
    return written
#: the hog's own loop: a plain busy loop that ends once its parent is gone, so a
#: killed test run never leaves it spinning
_HOG_SOURCE = (
    "import os, sys\n"
    "parent = int(sys.argv[1])  # not getppid(): the parent may be gone before this line\n"
    "while os.getppid() == parent:\n"
    "    for _ in range(2_000_000):\n"
    "        pass\n"
)


class CpuHog:
    """A busy-loop process that takes one core (``pytest --under-load``, benchmarks):
    started and stopped by its owner, killed by pid, never left behind."""

    def __init__(self) -> None:
        self.proc = None
        self.started_s = 0.0
        self.wall_s = 0.0
        self.cpu_s: float | None = None

    def start(self) -> "CpuHog":
        # no inherited pipes: a reader of its owner's output must not wait on the hog
        self.proc = subprocess.Popen([sys.executable, "-c", _HOG_SOURCE, str(os.getpid())],
                                     stdin=subprocess.DEVNULL,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.started_s = time.monotonic()
        return self

    def cpu_seconds(self) -> float | None:
        """CPU time (user + system, s) the hog has used so far; None off Linux or once it is gone."""
        try:
            with open(f"/proc/{self.proc.pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except (OSError, IndexError, ValueError):
            return None  # not Linux, or already gone

    def stop(self) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        self.cpu_s = self.cpu_seconds()
        self.wall_s = time.monotonic() - self.started_s
        self.proc.kill()
        self.proc.wait()

    def summary(self) -> str:
        pid = self.proc.pid if self.proc is not None else "-"
        if self.cpu_s is None:
            return f"under load: a CPU hog (pid {pid}) ran {self.wall_s:.0f} s (its CPU time unknown)"
        share = self.cpu_s / self.wall_s if self.wall_s > 0 else 0.0
        return (f"under load: a CPU hog (pid {pid}) busy-looped {self.wall_s:.0f} s and used "
                f"{self.cpu_s:.0f} s of CPU ({share:.0%} of one core)")
