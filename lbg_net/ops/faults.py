"""Fault injection on a running simulated teleop setup (used by tests/faults and
bench/faults_*.py).

:class:`FaultRig` writes a setup (the simulated expert drives down an endless
corridor so the robot is always moving; guidance in ``constant`` mode so the wheel
and pedal always render a force), launches it, watches the bus from outside and
injects faults into services by pid: SIGKILL (the launcher restarts the service)
or SIGSTOP (a hung process, resumed with SIGCONT).

The setup follows the shipped one (``configs/sim_teleop.yaml``): its session mode
(peers meeting at the launcher's hub, or clients of it), lease, the wheel's
real-time priority and fade, the robot's deadman timeout. :class:`RigOptions`
fields left at ``None`` take those values, so the figures describe what ships.

Deadlines measured, all on the host's monotonic clock (messages' ``stamp_s`` is
the sender's ``time.monotonic()``, comparable on one host):

* robot stopped: from the injection to the ``stamp_s`` of the first robot state
  whose ``stop_reason`` is set, i.e. the proxy's cycle that commanded zero wheel
  speed (the wheels then spin down with the motor time constant; reported too);
* forces faded: from the ``valid_until_s`` of the last impedance command sent
  before the injection to the first wheel/pedal state with both rendered torques
  zero. A dead sender can only be noticed by its commands running out, so the
  fade is measured from the end of the validity it promised; the time from the
  injection (validity horizon + fade) is reported beside it.

Observer delays never enter a figure: every time is a sender's stamp, and the
message sequence numbers tell a stalled loop (consecutive ``seq``, a gap in
``stamp_s``) from states the observer did not receive (missing ``seq``).
"""

from __future__ import annotations

import bisect
import math
import os
import signal
import threading
import time
from collections import deque
from dataclasses import dataclass, field, replace
from itertools import pairwise
from pathlib import Path

import yaml

from lbg_net.bus.config import SessionConfig
from lbg_net.bus.messages import (
    DRIVE,
    IMPEDANCE_PEDAL,
    IMPEDANCE_STEER,
    ROBOT_STATE,
    WHEEL_STATE,
    DriveCommand,
    ImpedanceCommand,
    RobotState,
    WheelPedalState,
)
from lbg_net.bus.transport import Bus, open_session, sample_source
from lbg_net.bus.config import load_yaml
from lbg_net.services.robot import RobotProxyParams
from lbg_net.services.wheel import WheelPedalParams
from lbg_net import configs
from lbg_net.bus.runtime import RealtimeBoost
from lbg_net.ops.launch import Launcher
from lbg_net.bus.config import read_setup

CORRIDOR_WORLD = {
    "name": "corridor",
    "start": [0.0, 0.0, 0.0],
    "goal_x_m": 9000.0,
    "robot_radius_m": 0.18,
    "segments": [[-1.0, 1.5, 9500.0, 1.5], [-1.0, -1.5, 9500.0, -1.5]],
    "route": [[0.0, 0.0], [9500.0, 0.0]],
}

#: the setup whose session and safety parameters the fault setup copies
SHIPPED_SETUP = "sim_teleop.yaml"

#: "peer": services are peers that meet at the launcher's hub and then connect
#: directly (gossip); "client": services are clients of the launcher's hub, which
#: routes everything; "router": clients of a separate router (``router_endpoint``)
TOPOLOGIES = ("peer", "client", "router")


@dataclass(frozen=True)
class RigOptions:
    """What the fault setup looks like. ``None`` means "as in the shipped setup"
    (:func:`shipped_options`). ``lease_ms`` is every session's lease;
    ``robot_timeout_s`` the proxy's deadman; ``watch`` the services whose
    liveliness the proxy requires; ``fade_s`` the wheel's fade after ``valid_until``;
    ``realtime_priority`` the wheel servo loop's SCHED_FIFO priority (0: off)."""

    rig: str = "faults"
    lease_ms: int | None = None
    robot_timeout_s: float | None = None
    watch: tuple[str, ...] = ("wheel", "teleop")
    valid_for_s: float = 0.1
    fade_s: float | None = None
    realtime_priority: int | None = None
    restart_delay_s: float = 0.3
    max_restarts: int = 1000
    drive_max_rate_hz: float = 200.0
    command_max_rate_hz: float = 200.0
    topology: str | None = None
    router_endpoint: str | None = None
    #: SCHED_FIFO priority of the observer's bus threads (0: normal); the bench sets 1
    observer_priority: int = 0


def shipped_options(path: Path | None = None) -> dict:
    """The fault-relevant settings of the shipped setup (``configs/sim_teleop.yaml``),
    as :class:`RigOptions` field values; a setting the file leaves out takes the
    default of the service or session that reads it."""
    if path is None:
        path = Path(configs.__file__).parent / SHIPPED_SETUP
    data = load_yaml(path)
    session = data.get("session") or {}
    services = data.get("services") or {}

    def params(kind: str) -> dict:
        return next((s.get("params") or {} for s in services.values() if s.get("kind") == kind), {})

    wheel, robot = params("wheel"), params("robot")
    return {
        "lease_ms": int(session.get("lease_ms", SessionConfig().lease_ms)),
        "topology": "client" if session.get("mode", "peer") == "client" else "peer",
        "fade_s": float(wheel.get("fade_s", WheelPedalParams().fade_s)),
        "realtime_priority": int(wheel.get("realtime_priority", WheelPedalParams().realtime_priority)),
        "robot_timeout_s": float(robot.get("timeout_s", RobotProxyParams().timeout_s)),
    }


def resolve_options(opts: RigOptions) -> RigOptions:
    """``opts`` with every ``None`` replaced by the shipped setup's value."""
    missing = {name: value for name, value in shipped_options().items() if getattr(opts, name) is None}
    out = replace(opts, **missing)
    if out.topology not in TOPOLOGIES:
        raise ValueError(f"topology must be one of {TOPOLOGIES} (got {out.topology!r})")
    if out.topology == "router" and not out.router_endpoint:
        raise ValueError("topology 'router' needs router_endpoint")
    return out


def write_setup(directory: Path, opts: RigOptions = RigOptions()) -> Path:
    opts = resolve_options(opts)
    directory.mkdir(parents=True, exist_ok=True)
    world = directory / "corridor.yaml"
    world.write_text(yaml.safe_dump(CORRIDOR_WORLD))
    restart = {"restart": "on-failure", "max_restarts": opts.max_restarts, "restart_delay_s": opts.restart_delay_s}
    common = {"multicast": False, "lease_ms": opts.lease_ms}
    if opts.topology == "peer":
        session, hub = {"mode": "peer", "listen": ["tcp/127.0.0.1:0"], **common}, True
    elif opts.topology == "client":  # the launcher adds its hub to connect (LBG_ZENOH_HUB)
        session, hub = {"mode": "client", "listen": [], **common}, True
    else:
        session, hub = {"mode": "client", "listen": [], "connect": [opts.router_endpoint], **common}, False
    setup = {
        "rig": opts.rig,
        "session": session,
        "hub": hub,
        "services": {
            "wheel": {"kind": "wheel", "driver": "sim", **restart,
                      "params": {"rate_hz": 500, "fade_s": opts.fade_s,
                                 "realtime_priority": opts.realtime_priority,
                                 "command_max_rate_hz": opts.command_max_rate_hz,
                                 "operator": {"skill": "expert", "seed": 1, "world": str(world)}}},
            "teleop": {"kind": "teleop", **restart},
            "robot": {"kind": "robot", "driver": "sim", **restart,
                      "params": {"timeout_s": opts.robot_timeout_s, "watch": list(opts.watch),
                                 "drive_max_rate_hz": opts.drive_max_rate_hz,
                                 "require_router": opts.topology == "router"},
                      "device": {"world": str(world)}},
            "guidance": {"kind": "wheel_guidance", **restart, "params": _constant_guidance(opts.valid_for_s)},
        },
    }
    path = directory / "faults_setup.yaml"
    path.write_text(yaml.safe_dump(setup, sort_keys=False))
    return path


def _constant_guidance(valid_for_s: float) -> dict:
    """Params of a guidance service in ``constant`` mode (a force on both axes while driving)."""
    steer = {"stiffness": 4.0, "damping": 0.1, "setpoint_rad": 0.4}
    pedal = {"stiffness": 4.0, "damping": 0.05, "setpoint_rad": 0.05}
    return {"mode": "constant", "wheel": {"valid_for_s": valid_for_s, "steer_torque_limit_nm": 1.0,
                                          "pedal_torque_limit_nm": 0.5, "steer": steer, "pedal": pedal}}


class Observer:
    """Records robot states, wheel states, drive and impedance commands, each with
    the observer's arrival time (``*_rx``, same index as the message deque).

    Samples published by a session in :attr:`excluded` (:meth:`exclude`, e.g. a fuzzer's
    own) are dropped by identity, the publisher's Zenoh id, before they are decoded:
    they are neither recorded nor counted as rejects, only in :meth:`ignored`."""

    def __init__(self, rig: str, connect: tuple[str, ...], lease_ms: int = 200, mode: str = "peer",
                 session: SessionConfig | None = None, realtime_priority: int = 0):
        # the instrument must not lose the states it times: on a loaded host a
        # normal-priority observer fell behind and its link dropped wheel states
        self._boost = RealtimeBoost(realtime_priority + 1 if realtime_priority else 0)
        cfg = session or SessionConfig(mode=mode, listen=("tcp/127.0.0.1:0",) if mode == "peer" else (),
                                       connect=connect, lease_ms=lease_ms)
        self.session_config = cfg
        self.bus = Bus(open_session(cfg), rig)
        self.excluded: frozenset[str] = frozenset()
        self.robot: deque[RobotState] = deque(maxlen=20000)
        self.robot_rx: deque[float] = deque(maxlen=20000)
        self.wheel: deque[WheelPedalState] = deque(maxlen=50000)
        self.wheel_rx: deque[float] = deque(maxlen=50000)
        self.commands: deque[tuple[float, ImpedanceCommand]] = deque(maxlen=20000)
        self.drive: deque[DriveCommand] = deque(maxlen=20000)
        self._lock = threading.Lock()  # a message and its arrival time are appended together
        handlers = {DRIVE: self.drive.append, ROBOT_STATE: self._arrived(self.robot, self.robot_rx),
                    WHEEL_STATE: self._arrived(self.wheel, self.wheel_rx),
                    IMPEDANCE_STEER: self._on_command, IMPEDANCE_PEDAL: self._on_command}
        self._subs = {topic.key(rig): self.bus.subscriber(topic, handler, ignore=self._excluded)
                      for topic, handler in handlers.items()}

    def _excluded(self, sample) -> bool:
        return bool(self.excluded) and sample_source(sample) in self.excluded

    def exclude(self, source: str) -> None:
        """Drop every later sample published by the session with Zenoh id ``source``."""
        self.excluded = self.excluded | {source}

    def ignored(self, key: str) -> int:
        """How many samples on ``key`` were dropped as from an :attr:`excluded` session."""
        sub = self._subs.get(key)
        return 0 if sub is None else sub.ignored

    def open_sibling(self):
        """Another Zenoh session configured like the observer's (joins the same setup):
        for an injector whose samples the observer must tell from the setup's own."""
        return open_session(self.session_config)

    def _on_command(self, cmd: ImpedanceCommand) -> None:
        t = time.monotonic()
        self._boost()
        self.commands.append((t, cmd))

    def _arrived(self, messages: deque, arrivals: deque):
        def on_message(msg) -> None:
            t = time.monotonic()
            self._boost()
            with self._lock:
                messages.append(msg)
                arrivals.append(t)

        return on_message

    def robot_since(self, t: float) -> list[tuple[float, RobotState]]:
        """(arrival, state) of the robot states stamped at or after ``t``, oldest first."""
        return self._since(self.robot, self.robot_rx, t)

    def wheel_since(self, t: float) -> list[tuple[float, WheelPedalState]]:
        return self._since(self.wheel, self.wheel_rx, t)

    def _since(self, messages: deque, arrivals: deque, t: float) -> list:
        # copy under the lock (a C-level copy, short), then bisect on stamps: a poll
        # must not hold the GIL for long, or the observer's own callbacks fall behind
        with self._lock:
            msgs, rx = list(messages), list(arrivals)
        i = bisect.bisect_left(msgs, t, key=lambda m: m.stamp_s)
        return list(zip(rx[i:], msgs[i:]))

    def close(self) -> None:
        self.bus.close()


def _wait(pred, timeout_s: float, poll_s: float = 0.01):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        out = pred()
        if out is not None:
            return out
        time.sleep(poll_s)
    return None


def _loop_gaps(msgs: list) -> tuple[float | None, int]:
    """Longest stamp gap between messages with consecutive ``seq`` (a stall of the
    sender's loop) and the number of ``seq`` missing (messages the observer lost)."""
    stall, lost = None, 0
    for a, b in pairwise(msgs):
        if b.seq == a.seq + 1:
            gap = b.stamp_s - a.stamp_s
            stall = gap if stall is None else max(stall, gap)
        elif b.seq > a.seq:
            lost += b.seq - a.seq - 1
    return stall, lost


def _bracket(msgs: list, end, ref_s: float, lead_s: float) -> tuple[float | None, int, float | None, int]:
    """Messages from the last one before ``ref_s - lead_s`` up to ``end`` (the first one
    showing the event), starting before the window so a blackout shows as lost ``seq``:
    their longest loop stall and lost count (:func:`_loop_gaps`), and the message before
    ``end`` (time after ``ref_s``, and how many were lost between it and ``end``)."""
    window = [m for m in msgs if m.stamp_s <= end.stamp_s]
    first = next((i for i, m in enumerate(window) if m.stamp_s >= ref_s - lead_s), len(window))
    window = window[max(0, first - 1):]
    stall, lost = _loop_gaps(window)
    if len(window) < 2:
        return stall, lost, None, 0
    return stall, lost, window[-2].stamp_s - ref_s, max(0, end.seq - window[-2].seq - 1)


def process_state(pid: int) -> str:
    """The kernel's one-letter state of ``pid`` (``T``: stopped, ``R``/``S``: running,
    ``?``: gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return "?"


@dataclass
class Injection:
    service: str
    sig: str
    t_inject: float
    pid: int = 0
    process_state: str = ""                # kernel state of the process once the signal took effect
    t_halted: float | None = None          # when the kernel showed it stopped / dead (polled)
    not_ready: str = ""                    # what was already off at the injection (no valid test then)
    # -- robot stop (teleop/wheel faults)
    robot_stop_s: float | None = None      # injection -> first robot state with stop_reason (proxy's stamp)
    stop_reason: str = ""                  # which safeguard stopped it
    wheels_still_s: float | None = None    # injection -> wheel speeds below 10 % of before
    robot_gap_s: float | None = None       # longest stall of the proxy's 50 Hz loop (consecutive seq)
    robot_lost: int = 0                    # robot states the observer did not receive
    drive_age_s: float | None = None       # stop - stamp of the last drive command the observer saw
    robot_last_driving_s: float | None = None  # injection -> last state seen still without a stop reason
    stop_gap_lost: int = 0                 # robot states lost between that one and the first stopped one
    # -- fade (guidance faults)
    fade_s: float | None = None            # last valid_until -> zero torque
    fade_from_fault_s: float | None = None  # injection -> zero torque (validity horizon + fade)
    fade_from_expiry_s: float | None = None  # observer's arrival + validity -> zero torque
    fade_last_force_s: float | None = None  # last valid_until -> last state still with a torque
    fade_gap_lost: int = 0                 # states lost between that one and the first zero seen
    servo_gap_s: float | None = None       # longest stall of the wheel's servo loop around the fade
    wheel_lost: int = 0                    # wheel states the observer did not receive around the fade
    last_command_age_s: float | None = None  # injection - stamp of the last command sent before it
    last_command_delay_s: float | None = None  # that command's arrival at the observer - its stamp
    # -- both
    observer_delay_s: float | None = None  # arrival at the observer - stamp of the deciding state
    recovered_s: float | None = None       # resume/restart -> driving (and force) again
    recovery_note: str = ""                # what was (not) flowing when recovery failed
    notes: list[str] = field(default_factory=list)  # safety findings (no stop, force reappeared)

    @property
    def machine_stalled(self) -> bool:
        """The host starved the processes around the measurement (a command sent late,
        a stall of the 500 Hz servo loop or of the robot's 50 Hz loop): the time
        measured is then the scheduler's, not lbg's."""
        if self.service == "guidance":
            return ((self.last_command_age_s is not None and self.last_command_age_s > 0.03)
                    or self.servo_gap_s is None or self.servo_gap_s > 0.005)
        return self.robot_gap_s is None or self.robot_gap_s > 0.06

    def unresolved(self, deadline_s: float) -> bool:
        """Over ``deadline_s`` only as far as the observer can tell: it lost the states
        between the last one before the safe state (within the deadline) and the first
        one in it (wheel states around a fade, robot states around a stop), so the
        moment lies somewhere in that gap."""
        if self.service == "guidance":
            value, lost, before = self.fade_s, self.fade_gap_lost, self.fade_last_force_s
        else:
            value, lost, before = self.robot_stop_s, self.stop_gap_lost, self.robot_last_driving_s
        return value is not None and value > deadline_s and lost > 0 and before is not None and before < deadline_s

    def value(self) -> float | None:
        """The figure checked against the deadline (fade for guidance, else robot stop)."""
        return self.fade_s if self.service == "guidance" else self.robot_stop_s

    def describe(self) -> str:
        """One line: what was injected where, what was measured from what, what the
        stopped/faded side saw."""
        def ms(v: float | None) -> str:
            return "-" if v is None else f"{v * 1e3:.1f} ms"

        halt = "" if self.t_halted is None else f" after {(self.t_halted - self.t_inject) * 1e3:.1f} ms"
        head = (f"{self.service}:{self.sig.removeprefix('SIG')} pid {self.pid} "
                f"(state {self.process_state or '?'}{halt})")
        if self.service == "guidance":
            body = (f"fade {ms(self.fade_s)} after the last valid_until ({ms(self.fade_from_fault_s)} after the "
                    f"fault; last command sent {ms(self.last_command_age_s)} before it, reached the observer "
                    f"{ms(self.last_command_delay_s)} after its stamp); renderer side: last torque seen "
                    f"{ms(self.fade_last_force_s)} after valid_until, longest servo cycle {ms(self.servo_gap_s)}, "
                    f"{self.wheel_lost} wheel states not received ({self.fade_gap_lost} of them just before the first "
                    f"zero), zero "
                    f"{ms(self.fade_from_expiry_s)} after the observer's arrival + validity")
        else:
            body = (f"robot stopped {ms(self.robot_stop_s)} after the fault by {self.stop_reason or '-'!r}; last "
                    f"drive command {ms(self.drive_age_s)} before the stop; last state still driving "
                    f"{ms(self.robot_last_driving_s)} after the fault, {self.stop_gap_lost} lost after it; "
                    f"longest proxy cycle {ms(self.robot_gap_s)}, "
                    f"{self.robot_lost} robot states not received, observer delay {ms(self.observer_delay_s)}; "
                    f"wheels still {ms(self.wheels_still_s)}")
        if self.not_ready:
            head += f" [not ready at the injection: {self.not_ready}]"
        rec = (f"; recovered {self.recovered_s:.2f} s" if self.recovered_s is not None
               else f"; NOT recovered ({self.recovery_note})")
        notes = f"; notes: {'; '.join(self.notes)}" if self.notes else ""
        return f"{head}: {body}{rec}{notes}"


class FaultRig:
    """A launched fault setup plus an observer. Use as a context manager."""

    def __init__(self, directory: Path, opts: RigOptions = RigOptions(), *, verbose: bool = False):
        self.opts = resolve_options(opts)
        self.config = write_setup(directory, self.opts)
        #: (arrival time, "[service] line") of the services' log output
        self.lines: deque[tuple[float, str]] = deque(maxlen=2000)
        self._verbose = verbose
        self.launcher = Launcher(self.config, on_line=self._on_line)
        self.observer: Observer | None = None
        self._stop = threading.Event()
        self._poller = threading.Thread(target=self._poll, daemon=True)

    def _on_line(self, name: str, line: str) -> None:
        self.lines.append((time.monotonic(), f"[{name}] {line}"))
        if self._verbose:
            print(f"[{name}] {line}", flush=True)

    def log_tail(self, n: int = 40) -> str:
        return "\n".join(text for _, text in list(self.lines)[-n:])

    def first_line_after(self, t: float, needle: str) -> float | None:
        for when, text in list(self.lines):
            if when >= t and needle in text:
                return when
        return None

    def __enter__(self) -> FaultRig:
        self.launcher.start()
        o = self.opts
        if o.topology == "router":
            self.observer = Observer(o.rig, (o.router_endpoint,), o.lease_ms, mode="client",
                                     realtime_priority=o.observer_priority)
        else:
            self.observer = Observer(o.rig, (self.launcher.hub_endpoint,), o.lease_ms,
                                     mode="client" if o.topology == "client" else "peer",
                                     realtime_priority=o.observer_priority)
        self._poller.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._poller.join(2)
        for child in self.launcher.children:  # never leave a stopped child behind
            if child.proc is not None and child.proc.poll() is None:
                try:
                    os.kill(child.proc.pid, signal.SIGCONT)
                except ProcessLookupError:
                    pass
        if self.observer is not None:
            self.observer.close()
        self.launcher.stop()

    def _poll(self) -> None:
        while not self._stop.is_set():
            self.launcher.poll()
            time.sleep(0.02)

    # -- state ----------------------------------------------------------------
    def driving(self, since: float = 0.0, min_speed: float = 0.05) -> bool:
        rs = self.observer.robot
        if not rs:
            return False
        s = rs[-1]
        return s.stamp_s >= since and not s.stop_reason and abs(s.linear_m_s) >= min_speed

    def forced(self, since: float = 0.0) -> bool:
        ws = self.observer.wheel
        if not ws:
            return False
        s = ws[-1]
        return s.stamp_s >= since and (s.steer_torque_nm != 0.0 or s.pedal_torque_nm != 0.0)

    def wait_ready(self, timeout_s: float = 30.0, *, force: bool = True) -> float | None:
        """Wait until the robot drives (and the wheel renders a force) in fresh states
        (the observer's last robot state under 0.1 s old, wheel state under 0.05 s);
        returns the time it took."""
        t0 = time.monotonic()

        def ready():
            now = time.monotonic()
            return True if self.driving(now - 0.1) and (not force or self.forced(now - 0.05)) else None

        ok = _wait(ready, timeout_s, 0.02)
        return time.monotonic() - t0 if ok else None

    def flowing(self, since: float) -> str:
        """Which streams the observer received since ``since`` (for a failed recovery)."""
        o = self.observer
        parts = {
            "robot state": bool(o.robot) and o.robot[-1].stamp_s >= since,
            "wheel state": bool(o.wheel) and o.wheel[-1].stamp_s >= since,
            "drive": bool(o.drive) and o.drive[-1].stamp_s >= since,
            "impedance": bool(o.commands) and o.commands[-1][1].stamp_s >= since,
        }
        last = o.robot[-1].stop_reason if o.robot else ""
        return ", ".join(f"{k} {'yes' if v else 'NO'}" for k, v in parts.items()) + f"; robot says {last!r}"

    def _not_ready(self, t: float, force: bool) -> str:
        """Why the setup was not driving (and rendering a fresh force) at ``t``: the
        settle time after :meth:`wait_ready` is long enough for a route to break."""
        o = self.observer
        rs = [s for _, s in o.robot_since(t - 0.1)]
        if not rs:
            return "no robot state in the 0.1 s before"
        if rs[-1].stop_reason:
            return f"robot already stopped ({rs[-1].stop_reason})"
        if force:
            if not any(c.valid_until_s > t for _, c in list(o.commands)[-4:]):
                return "no impedance command valid at the injection"
            ws = [s for _, s in o.wheel_since(t - 0.05)]
            if not ws or (ws[-1].steer_torque_nm == 0.0 and ws[-1].pedal_torque_nm == 0.0):
                return "no wheel state with a torque in the 50 ms before"
        return ""

    # -- faults ---------------------------------------------------------------
    def inject(self, service: str, sig: signal.Signals) -> Injection:
        pid = self.launcher.pid(service)
        t = time.monotonic()
        os.kill(pid, sig)
        inj = Injection(service, sig.name, t, pid=pid, not_ready=self._not_ready(t, service == "guidance"))
        # the signal takes effect a little later (a loaded host: up to tens of ms); what
        # the process sent until then is its last word
        halted = ("T", "t") if sig == signal.SIGSTOP else ("Z", "X", "?")
        _wait(lambda: True if process_state(pid) in halted else None, 0.5, 0.0005)
        inj.t_halted = time.monotonic()
        inj.process_state = process_state(pid)
        return inj

    def measure_robot_stop(self, inj: Injection, timeout_s: float = 3.0) -> None:
        obs = self.observer
        t0 = inj.t_inject
        before = [s for _, s in obs.robot_since(t0 - 0.2) if s.stamp_s < t0][-5:]
        speed0 = max((max(abs(s.wheel_left_rad_s), abs(s.wheel_right_rad_s)) for s in before), default=0.0)

        def stopped():
            for rx, s in obs.robot_since(t0):
                if s.stop_reason:
                    return rx, s
            return None

        found = _wait(stopped, timeout_s)
        if found is None:
            inj.notes.append(f"no robot state with a stop reason within {timeout_s:.1f} s: "
                             + self.flowing(t0))
        else:
            rx, s = found
            inj.robot_stop_s = s.stamp_s - t0
            inj.stop_reason = s.stop_reason
            inj.observer_delay_s = rx - s.stamp_s
            # the proxy stopped the robot between the last driving state and this one
            (inj.robot_gap_s, inj.robot_lost, inj.robot_last_driving_s,
             inj.stop_gap_lost) = _bracket([m for _, m in obs.robot_since(t0 - 1.0)], s, t0, 0.1)
            drives = [d.stamp_s for d in list(obs.drive) if d.stamp_s <= s.stamp_s]
            inj.drive_age_s = s.stamp_s - drives[-1] if drives else None

        def still():
            for _, s in obs.robot_since(t0):
                if max(abs(s.wheel_left_rad_s), abs(s.wheel_right_rad_s)) < 0.1 * speed0:
                    return s.stamp_s - t0
            return None

        inj.wheels_still_s = _wait(still, timeout_s)

    def measure_fade(self, inj: Injection, timeout_s: float = 2.0) -> None:
        """After killing/stopping guidance: time from the last command's validity end to zero torque."""
        obs = self.observer
        t0 = inj.t_inject

        t_last = inj.t_halted if inj.t_halted is not None else t0

        def last_command():
            # only commands sent before the process halted: a restarted guidance sends new ones
            sent = [(rx, c) for rx, c in list(obs.commands) if c.stamp_s <= t_last]
            return max(sent, key=lambda rc: rc[1].valid_until_s) if sent else None

        def faded():
            last = last_command()
            if last is None or time.monotonic() < last[1].valid_until_s:
                return None
            for _, s in obs.wheel_since(last[1].valid_until_s):
                if s.steer_torque_nm == 0.0 and s.pedal_torque_nm == 0.0:
                    return last, s
            return None

        found = _wait(faded, timeout_s)
        if found is None:
            inj.notes.append(f"torque not zero within {timeout_s:.1f} s: " + self.flowing(t0))
            return
        (recv_t, last), zero = found
        valid_until = last.valid_until_s
        inj.fade_s = zero.stamp_s - valid_until
        inj.fade_from_fault_s = zero.stamp_s - t0
        inj.fade_from_expiry_s = zero.stamp_s - (recv_t + (valid_until - last.stamp_s))
        inj.last_command_age_s = t0 - last.stamp_s
        inj.last_command_delay_s = recv_t - last.stamp_s
        # the torque went to zero between the last state with a force and this one
        (inj.servo_gap_s, inj.wheel_lost, inj.fade_last_force_s,
         inj.fade_gap_lost) = _bracket([m for _, m in obs.wheel_since(valid_until - 1.0)], zero, valid_until, 0.02)
        # a force must never reappear without a new command
        time.sleep(0.05)
        newer = [c.stamp_s for _, c in list(obs.commands) if c.stamp_s > t_last]
        first_new = min(newer) if newer else math.inf
        late = [s for _, s in obs.wheel_since(zero.stamp_s)
                if s.stamp_s < first_new and (s.steer_torque_nm != 0.0 or s.pedal_torque_nm != 0.0)]
        if late:
            inj.notes.append(f"force reappeared {1e3 * (late[0].stamp_s - zero.stamp_s):.1f} ms after "
                             f"fading, without a new command")

    def recover(self, inj: Injection, timeout_s: float = 20.0, *, force: bool = False) -> None:
        """Resume a stopped service (SIGCONT) or wait for the launcher's restart, then
        wait until the robot drives again (and, with ``force``, the wheel renders a force)."""
        if inj.sig == "SIGSTOP":
            os.kill(self.launcher.pid(inj.service), signal.SIGCONT)
        t0 = time.monotonic()

        def back():
            if self.driving(t0) and (not force or self.forced(t0)):
                return time.monotonic() - t0
            return None

        inj.recovered_s = _wait(back, timeout_s, 0.01)
        if inj.recovered_s is None:
            # what the launcher and the services said since: the way to tell a service that
            # never came up from one that came up without routes
            said = [text for when, text in list(self.lines) if when >= inj.t_inject][-12:]
            inj.recovery_note = (f"not driving {timeout_s:.0f} s after the resume/restart: {self.flowing(t0)}; "
                                 f"log since the fault: {' | '.join(said) or 'nothing'}")


def percentile(values: list[float], q: float) -> float:
    vals = sorted(v for v in values if v is not None and math.isfinite(v))
    if not vals:
        return math.nan
    k = min(len(vals) - 1, max(0, math.ceil(q / 100.0 * len(vals)) - 1))
    return vals[k]


class RouterProcess:
    """``lbg-net router CONFIG`` as a child process (restartable on the same endpoint)."""

    def __init__(self, config: Path, endpoint: str):
        self.config = config
        self.endpoint = endpoint
        self.proc = None

    @classmethod
    def plain(cls, directory: Path, endpoint: str, lease_ms: int = 300) -> RouterProcess:
        directory.mkdir(parents=True, exist_ok=True)
        path = directory / "router.yaml"
        path.write_text(yaml.safe_dump({"session": {"listen": [endpoint], "multicast": False, "gossip": False,
                                                    "lease_ms": lease_ms}}))
        return cls(path, endpoint)

    def start(self, timeout_s: float = 20.0, netns: str | None = None) -> None:
        import subprocess
        import sys

        argv = [sys.executable, "-m", "lbg_net.cli", "router", str(self.config)]
        if netns:
            argv = ["ip", "netns", "exec", netns, *argv]
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        line = _wait_line(self.proc, "listening on", timeout_s)
        if line is None:
            self.stop()
            raise RuntimeError(f"router did not start ({self.config})")

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except Exception:  # noqa: BLE001 - any failure to stop politely ends in a kill
                self.proc.kill()
                self.proc.wait()


def _wait_line(proc, needle: str, timeout_s: float) -> str | None:
    """Read ``proc``'s stdout until a line contains ``needle`` (then keep draining it)."""
    found: list[str] = []
    ready = threading.Event()

    def reader() -> None:
        for line in proc.stdout:
            if not ready.is_set() and needle in line:
                found.append(line)
                ready.set()
        ready.set()

    threading.Thread(target=reader, daemon=True).start()
    ready.wait(timeout_s)
    return found[0] if found else None


def _observe_main(argv: list[str] | None = None) -> int:
    """``python -m lbg_net.ops.faults observe SETUP``: print every robot state as a JSON line
    (``stamp_s``, ``stop_reason``, ``linear_m_s``), using SETUP's session (run it in
    another network namespace with ``ip netns exec``)."""
    import argparse
    import json
    import sys


    p = argparse.ArgumentParser(prog="python -m lbg_net.ops.faults")
    p.add_argument("action", choices=["observe"])
    p.add_argument("setup")
    args = p.parse_args(argv)
    setup = read_setup(args.setup)
    bus = Bus(open_session(setup.session), setup.rig)

    def on_state(s: RobotState) -> None:
        sys.stdout.write(json.dumps({"stamp_s": s.stamp_s, "stop_reason": s.stop_reason,
                                     "linear_m_s": s.linear_m_s}) + "\n")
        sys.stdout.flush()

    bus.subscriber(ROBOT_STATE, on_state)
    print(json.dumps({"ready": True}), flush=True)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        stop.wait()
    except KeyboardInterrupt:
        pass
    bus.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(_observe_main())
