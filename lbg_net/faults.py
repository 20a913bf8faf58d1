"""Fault injection on a running simulated teleop setup (used by tests/faults and
bench/faults_*.py).

:class:`FaultRig` writes a setup (the simulated expert drives down an endless
corridor so the robot is always moving; guidance in ``constant`` mode so the wheel
and pedal always render a force), launches it, watches the bus from outside and
injects faults into services by pid: SIGKILL (the launcher restarts the service)
or SIGSTOP (a hung process, resumed with SIGCONT).

Deadlines measured, all on the host's monotonic clock (messages' ``stamp_s`` is
the sender's ``time.monotonic()``, comparable on one host):

* robot stopped: from the injection to the first robot state whose
  ``stop_reason`` is set, i.e. the proxy commands zero wheel speed (the wheels then
  spin down with the motor time constant; that time is reported too);
* forces faded: from the ``valid_until`` of the last impedance command the wheel
  received to the first wheel/pedal state with both rendered torques zero.
"""

from __future__ import annotations

import math
import os
import signal
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path

import yaml

from lbg_net.config import SessionConfig
from lbg_net.messages import (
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
from lbg_net.transport import Bus, open_session

CORRIDOR_WORLD = {
    "name": "corridor",
    "start": [0.0, 0.0, 0.0],
    "goal_x_m": 9000.0,
    "robot_radius_m": 0.18,
    "segments": [[-1.0, 1.5, 9500.0, 1.5], [-1.0, -1.5, 9500.0, -1.5]],
    "route": [[0.0, 0.0], [9500.0, 0.0]],
}


@dataclass(frozen=True)
class RigOptions:
    """What the fault setup looks like. ``lease_ms`` is every session's lease;
    ``robot_timeout_s`` the proxy's deadman; ``watch`` the services whose
    liveliness the proxy requires; ``fade_s`` the wheel's fade after ``valid_until``."""

    rig: str = "faults"
    lease_ms: int = 300
    robot_timeout_s: float = 0.25
    watch: tuple[str, ...] = ("wheel", "teleop")
    valid_for_s: float = 0.1
    fade_s: float = 0.015
    restart_delay_s: float = 0.3
    max_restarts: int = 1000
    drive_max_rate_hz: float = 200.0
    command_max_rate_hz: float = 200.0
    #: "hub": the launcher's loopback hub, services are peers (the default setup);
    #: "router": services are clients of ``router_endpoint`` (a separate router process)
    topology: str = "hub"
    router_endpoint: str | None = None


def write_setup(directory: Path, opts: RigOptions = RigOptions()) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    world = directory / "corridor.yaml"
    world.write_text(yaml.safe_dump(CORRIDOR_WORLD))
    restart = {"restart": "on-failure", "max_restarts": opts.max_restarts, "restart_delay_s": opts.restart_delay_s}
    session: dict = {"mode": "peer", "listen": ["tcp/127.0.0.1:0"], "multicast": False, "lease_ms": opts.lease_ms}
    hub = True
    if opts.topology == "router":
        session = {"mode": "client", "listen": [], "connect": [opts.router_endpoint], "multicast": False,
                   "lease_ms": opts.lease_ms}
        hub = False
    setup = {
        "rig": opts.rig,
        "session": session,
        "hub": hub,
        "services": {
            "wheel": {"kind": "wheel_pedal", "driver": "sim", **restart,
                      "params": {"rate_hz": 500, "fade_s": opts.fade_s,
                                 "command_max_rate_hz": opts.command_max_rate_hz,
                                 "operator": {"skill": "expert", "seed": 1, "world": str(world)}}},
            "teleop": {"kind": "teleop", **restart},
            "robot": {"kind": "dani", "driver": "sim", **restart,
                      "params": {"timeout_s": opts.robot_timeout_s, "watch": list(opts.watch),
                                 "drive_max_rate_hz": opts.drive_max_rate_hz,
                                 "require_router": opts.topology == "router"},
                      "device": {"world": str(world)}},
            "guidance": {"kind": "guidance", **restart, "params": _constant_guidance(opts.valid_for_s)},
        },
    }
    path = directory / "faults_setup.yaml"
    path.write_text(yaml.safe_dump(setup, sort_keys=False))
    return path


def _constant_guidance(valid_for_s: float) -> dict:
    """Params of a guidance service in ``constant`` mode (a force on both axes while driving)."""
    import dataclasses

    from lbg_net.services.guidance import GuidanceParams

    steer = {"stiffness": 4.0, "damping": 0.1, "setpoint_rad": 0.4}
    pedal = {"stiffness": 4.0, "damping": 0.05, "setpoint_rad": 0.05}
    if "wheel" in {f.name for f in dataclasses.fields(GuidanceParams)}:  # WheelGuidanceConfig layout
        return {"mode": "constant", "wheel": {"valid_for_s": valid_for_s, "steer_torque_limit_nm": 1.0,
                                              "pedal_torque_limit_nm": 0.5, "steer": steer, "pedal": pedal}}
    return {"mode": "constant", "valid_for_s": valid_for_s, "steer": {**steer, "force_limit": 1.0},
            "pedal": {**pedal, "force_limit": 0.5}}


class Observer:
    """Records robot states, wheel states and impedance commands with arrival times."""

    def __init__(self, rig: str, connect: tuple[str, ...], lease_ms: int = 300, mode: str = "peer",
                 session: SessionConfig | None = None):
        cfg = session or SessionConfig(mode=mode, listen=("tcp/127.0.0.1:0",) if mode == "peer" else (),
                                       connect=connect, lease_ms=lease_ms)
        self.bus = Bus(open_session(cfg), rig)
        self.robot: deque[RobotState] = deque(maxlen=20000)
        self.wheel: deque[WheelPedalState] = deque(maxlen=50000)
        self.commands: deque[tuple[float, ImpedanceCommand]] = deque(maxlen=20000)
        self.drive: deque[DriveCommand] = deque(maxlen=20000)
        self.bus.subscriber(DRIVE, self.drive.append)
        self.bus.subscriber(ROBOT_STATE, self.robot.append)
        self.bus.subscriber(WHEEL_STATE, self.wheel.append)
        for topic in (IMPEDANCE_STEER, IMPEDANCE_PEDAL):
            self.bus.subscriber(topic, lambda c: self.commands.append((time.monotonic(), c)))

    def close(self) -> None:
        self.bus.close()


def _wait(pred, timeout_s: float, poll_s: float = 0.005):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        out = pred()
        if out is not None:
            return out
        time.sleep(poll_s)
    return None


@dataclass
class Injection:
    service: str
    sig: str
    t_inject: float
    robot_stop_s: float | None = None      # injection -> zero commanded
    wheels_still_s: float | None = None    # injection -> wheel speeds below 10 % of before
    fade_s: float | None = None            # last valid_until -> zero torque
    fade_from_expiry_s: float | None = None  # renderer expiry (arrival + validity) -> zero torque
    servo_gap_s: float | None = None       # longest gap between wheel states around the fade (loop stalls)
    last_command_age_s: float | None = None  # injection - stamp of the last command the observer saw
    robot_gap_s: float | None = None       # longest gap between robot states before the stop (50 Hz loop)
    recovered_s: float | None = None       # resume/restart -> driving (and force) again
    notes: list[str] = field(default_factory=list)

    @property
    def machine_stalled(self) -> bool:
        """The host starved the processes around the measurement (a late last command, a
        gap in the 500 Hz servo loop or in the robot's 50 Hz loop): the time measured is
        then the scheduler's, not lbg's."""
        if self.service == "guidance":
            return ((self.last_command_age_s is not None and self.last_command_age_s > 0.03)
                    or self.servo_gap_s is None or self.servo_gap_s > 0.005)
        return self.robot_gap_s is None or self.robot_gap_s > 0.06


class FaultRig:
    """A launched fault setup plus an observer. Use as a context manager."""

    def __init__(self, directory: Path, opts: RigOptions = RigOptions(), *, verbose: bool = False):
        from lbg_net.launch import Launcher

        self.opts = opts
        self.config = write_setup(directory, opts)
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
        if self.opts.topology == "router":
            self.observer = Observer(self.opts.rig, (self.opts.router_endpoint,), self.opts.lease_ms, mode="client")
        else:
            self.observer = Observer(self.opts.rig, (self.launcher.hub_endpoint,), self.opts.lease_ms)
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
        """Wait until the robot drives (and the wheel renders a force); returns the time it took."""
        t0 = time.monotonic()
        ok = _wait(lambda: True if self.driving(t0 - 1.0) and (not force or self.forced()) else None,
                   timeout_s, 0.02)
        return time.monotonic() - t0 if ok else None

    # -- faults ---------------------------------------------------------------
    def inject(self, service: str, sig: signal.Signals) -> Injection:
        pid = self.launcher.pid(service)
        t = time.monotonic()
        os.kill(pid, sig)
        return Injection(service, sig.name, t)

    def measure_robot_stop(self, inj: Injection, timeout_s: float = 2.0) -> None:
        before = [s for s in list(self.observer.robot) if s.stamp_s < inj.t_inject][-5:]
        speed0 = max((max(abs(s.wheel_left_rad_s), abs(s.wheel_right_rad_s)) for s in before), default=0.0)

        def stopped():
            for s in list(self.observer.robot):
                if s.stamp_s >= inj.t_inject and s.stop_reason:
                    return s.stamp_s - inj.t_inject
            return None

        inj.robot_stop_s = _wait(stopped, timeout_s)
        if inj.robot_stop_s is not None:
            stamps = [s.stamp_s for s in list(self.observer.robot)
                      if inj.t_inject - 0.05 <= s.stamp_s <= inj.t_inject + inj.robot_stop_s]
            inj.robot_gap_s = max((b - a for a, b in pairwise(stamps)), default=None)

        def still():
            for s in list(self.observer.robot):
                if s.stamp_s >= inj.t_inject and max(abs(s.wheel_left_rad_s), abs(s.wheel_right_rad_s)) < 0.1 * speed0:
                    return s.stamp_s - inj.t_inject
            return None

        inj.wheels_still_s = _wait(still, timeout_s)

    def measure_fade(self, inj: Injection, timeout_s: float = 2.0) -> None:
        """After killing/stopping guidance: time from the last command's validity end to zero torque."""
        def faded():
            # only commands sent before the injection: a restarted guidance sends new ones
            cmds = [c for t, c in list(self.observer.commands) if c.stamp_s <= inj.t_inject]
            if not cmds:
                return None
            last_valid_until = max(c.valid_until_s for c in cmds)
            if time.monotonic() < last_valid_until:
                return None
            for s in list(self.observer.wheel):
                if s.stamp_s >= last_valid_until and s.steer_torque_nm == 0.0 and s.pedal_torque_nm == 0.0:
                    return s.stamp_s - last_valid_until
            return None

        inj.fade_s = _wait(faded, timeout_s)
        if inj.fade_s is not None:
            # where the time went: the command's delivery (the renderer counts validity from
            # arrival, so clocks never need to agree) or a stall of the wheel's servo loop
            recv_t, last = max((tc for tc in list(self.observer.commands) if tc[1].stamp_s <= inj.t_inject),
                               key=lambda tc: tc[1].valid_until_s)
            expiry = recv_t + (last.valid_until_s - last.stamp_s)
            t_zero = last.valid_until_s + inj.fade_s
            inj.fade_from_expiry_s = t_zero - expiry
            # > one guidance period: the observer (not necessarily the wheel) missed the final command
            inj.last_command_age_s = inj.t_inject - last.stamp_s
            stamps = [s.stamp_s for s in list(self.observer.wheel) if expiry - 0.01 <= s.stamp_s <= t_zero]
            inj.servo_gap_s = max((b - a for a, b in pairwise(stamps)), default=None)
            # a force must never reappear without a new command
            last_valid_until = last.valid_until_s
            late = [s for s in list(self.observer.wheel)
                    if s.stamp_s >= last_valid_until + inj.fade_s + 0.003
                    and (s.steer_torque_nm != 0.0 or s.pedal_torque_nm != 0.0)]
            if late and (not self.observer.commands or
                         max(c.stamp_s for _, c in self.observer.commands) < late[0].stamp_s - 0.01):
                inj.notes.append("force reappeared without a command")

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
    """``python -m lbg_net.faults observe SETUP``: print every robot state as a JSON line
    (``stamp_s``, ``stop_reason``, ``linear_m_s``), using SETUP's session (run it in
    another network namespace with ``ip netns exec``)."""
    import argparse
    import json
    import sys

    from lbg_net.config import load_setup

    p = argparse.ArgumentParser(prog="python -m lbg_net.faults")
    p.add_argument("action", choices=["observe"])
    p.add_argument("setup")
    args = p.parse_args(argv)
    setup = load_setup(args.setup, check_services=False)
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
