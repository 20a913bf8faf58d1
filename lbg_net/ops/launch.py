"""Start the services of a setup file as processes, forward their logs, apply the
restart policy, stop them all cleanly.

Each service runs as ``python -m lbg_net.cli run CONFIG NAME``. With ``hub: true``
(the default) the launcher opens a Zenoh router on a loopback port and tells the
children where it is (``LBG_ZENOH_HUB``, added to their ``connect``). The shipped
single-host setups are ``mode: client`` of it, so the hub routes every message and
its threads run at SCHED_FIFO ``hub_realtime_priority``: peers (``mode: peer``)
would meet there and then talk directly by gossip, but a peer mesh did not always
heal after a hung peer resumed (docs/reliability.md), while a client always
reconnects to its router. Multi-host setups name a real router in
``session.connect`` and set ``hub: false``.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

from lbg_net.bus.config import SessionConfig, SetupConfig
from lbg_net.bus.discovery import remove_hub, write_hub
from lbg_net.services import load_setup
from lbg_net.errors import ConfigError
from lbg_net.bus.runtime import LAUNCHER_PID_ENV, set_realtime
from lbg_net.bus.transport import HUB_ENV

log = logging.getLogger("lbg_net.ops.launch")

STOP_GRACE_S = 3.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def open_hub(session: SessionConfig, port: int = 0):
    """A Zenoh router on loopback ``port`` (0: a free one); returns (session, endpoint)."""
    import dataclasses

    from lbg_net.bus.transport import zenoh_config
    import zenoh

    endpoint = f"tcp/127.0.0.1:{port or free_port()}"
    cfg = dataclasses.replace(session, mode="router", listen=(endpoint,), connect=())
    return zenoh.open(zenoh_config(cfg)), endpoint


#: names (before the ``-N``) of the threads of Zenoh's runtimes: receive, transmit,
#: network tasks, link acceptor, application
ZENOH_THREADS = ("rx", "tx", "net", "acc", "app")


class ZenohThreadBoost:
    """Raises this process's Zenoh runtime threads to SCHED_FIFO ``priority``. Zenoh
    starts them lazily (rx/tx with the first link), so :meth:`scan` is called again
    while the process runs; each thread is raised once. Warns once if not permitted."""

    def __init__(self, priority: int, logger: logging.Logger = log):
        self.priority = priority
        self.raised: set[int] = set()
        self._log = logger
        self._seen: set[int] = set()
        self._refused = False

    def scan(self) -> int:
        """Raise the Zenoh threads not seen before; returns how many were raised now."""
        if not self.priority or self._refused:
            return 0
        n = 0
        for entry in os.listdir("/proc/self/task"):
            tid = int(entry)
            if tid in self._seen:
                continue
            try:
                name = Path(f"/proc/self/task/{entry}/comm").read_text().strip()
            except OSError:
                continue  # the thread ended
            self._seen.add(tid)
            if name.rsplit("-", 1)[0] not in ZENOH_THREADS:
                continue
            if not set_realtime(self.priority, self._log, tid):
                self._refused = True
                return n
            self.raised.add(tid)
            n += 1
        return n

    def restore(self) -> None:
        """Normal scheduling again for the threads raised (Zenoh's runtime outlives a
        session: it serves every later session of this process)."""
        for tid in self.raised:
            try:
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
            except OSError:
                pass  # the thread ended
        self.raised.clear()


def describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with code {code}"


@dataclass
class Child:
    name: str
    argv: list[str]
    required: bool
    restart: str
    max_restarts: int
    restart_delay_s: float
    proc: subprocess.Popen | None = None
    restarts: int = 0
    exit_codes: list[int] = field(default_factory=list)
    restart_at: float | None = None
    done: bool = False


class Launcher:
    """Runs a subset of a setup's services. ``on_line(name, line)`` receives their
    log lines (default: printed with a ``[name]`` prefix)."""

    def __init__(
        self,
        config_path: str | Path,
        *,
        only: Iterable[str] | None = None,
        duration_s: float | None = None,
        on_line: Callable[[str, str], None] | None = None,
        extra_env: dict[str, str] | None = None,
    ):
        self.config_path = Path(config_path)
        self.setup: SetupConfig = load_setup(self.config_path)
        names = list(self.setup.services)
        if only:
            unknown = [n for n in only if n not in self.setup.services]
            if unknown:
                raise ConfigError(f"no service {unknown[0]!r} (known: {', '.join(names)})",
                                  file=str(self.config_path), key="--only")
            names = [n for n in names if n in set(only)]
        self.duration_s = duration_s
        self.on_line = on_line or (lambda name, line: print(f"[{name}] {line}", flush=True))
        self.env = dict(os.environ, PYTHONUNBUFFERED="1", **(extra_env or {}))
        self.env[LAUNCHER_PID_ENV] = str(os.getpid())
        self.hub = None
        self.hub_endpoint: str | None = None
        self._hub_file: Path | None = None
        self.hub_boost: ZenohThreadBoost | None = None
        self.events: list[str] = []
        self.failed: list[str] = []
        self.children = []
        for name in names:
            entry = self.setup.services[name]
            argv = [sys.executable, "-m", "lbg_net.cli", "run", str(self.config_path), name]
            if duration_s:
                argv += ["--duration", str(duration_s)]
            self.children.append(Child(name, argv, entry.required, entry.restart, entry.max_restarts,
                                       entry.restart_delay_s))
        self._stopping = threading.Event()

    # -- lifecycle -----------------------------------------------------------
    def start(self) -> None:
        """Open the hub (if any), announce it, spawn every service; on a failure part-way,
        stop what was started and raise."""
        try:
            self._start()
        except BaseException:
            self.stop()
            raise

    def _start(self) -> None:
        if self.setup.hub:
            self.hub, self.hub_endpoint = open_hub(self.setup.session, self.setup.hub_port)
            self.env[HUB_ENV] = self.hub_endpoint
            self.hub_boost = ZenohThreadBoost(self.setup.hub_realtime_priority)
            self.hub_boost.scan()
            self.event(f"hub (Zenoh router) at {self.hub_endpoint}")
            # where `lbg-net list/echo/hz/status` find it (lbg_net.bus.discovery)
            self._hub_file = write_hub(self.setup.rig, self.hub_endpoint, self.config_path.resolve())
        for child in self.children:
            self._spawn(child)

    def _spawn(self, child: Child) -> None:
        child.proc = subprocess.Popen(
            child.argv, env=self.env, stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1,
        )
        threading.Thread(target=self._forward, args=(child.name, child.proc), daemon=True).start()

    def _forward(self, name: str, proc: subprocess.Popen) -> None:
        with proc.stdout:   # closed at the child's EOF: an unclosed pipe warns when collected
            for line in proc.stdout:
                self.on_line(name, line.rstrip("\n"))

    def event(self, text: str) -> None:
        self.events.append(text)
        self.on_line("launch", text)

    def poll(self) -> bool:
        """Check children once: report deaths, restart per policy. False when all are done."""
        now = time.monotonic()
        if self.hub_boost is not None:
            self.hub_boost.scan()  # threads the hub started for new links
        for child in self.children:
            if child.done:
                continue
            if child.restart_at is not None:
                if now >= child.restart_at:
                    child.restart_at = None
                    child.restarts += 1
                    self.event(f"restarting {child.name} ({child.restarts}/{child.max_restarts})")
                    self._spawn(child)
                continue
            code = child.proc.poll()
            if code is None:
                continue
            child.exit_codes.append(code)
            if self._stopping.is_set():
                child.done = True
                continue
            clean = code == 0
            if clean and self.duration_s:
                child.done = True
                continue
            self.event(f"service {child.name} {describe_exit(code)}")
            wants = child.restart == "always" or (child.restart == "on-failure" and not clean)
            if wants and child.restarts < child.max_restarts:
                child.restart_at = now + child.restart_delay_s
                continue
            child.done = True
            if child.required:
                self.failed.append(child.name)
        return not all(c.done for c in self.children)

    def pid(self, name: str) -> int:
        return next(c for c in self.children if c.name == name).proc.pid

    def stop(self) -> None:
        """SIGTERM every child, SIGKILL those still running after the grace period."""
        self._stopping.set()
        live = [c.proc for c in self.children if c.proc is not None and c.proc.poll() is None]
        for proc in live:
            proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + STOP_GRACE_S
        for proc in live:
            try:
                proc.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.event(f"pid {proc.pid} ignored SIGTERM; killing it")
                proc.kill()
                proc.wait()
        for c in self.children:
            if c.proc is not None and c.proc.returncode is not None and not c.done:
                c.exit_codes.append(c.proc.returncode)
                c.done = True
        if self._hub_file is not None:
            remove_hub(self._hub_file)
            self._hub_file = None
        if self.hub is not None:
            self.hub.close()
            self.hub = None
        if self.hub_boost is not None:
            self.hub_boost.restore()
            self.hub_boost = None

    def run(self, should_stop: Callable[[], bool] = lambda: False) -> int:
        """Start, supervise until all children end, a required one fails, Ctrl-C, or
        ``should_stop()``; stop; return the exit code (1 if a required service failed)."""
        previous = None
        if threading.current_thread() is threading.main_thread():
            # SIGTERM (systemd, a supervisor, a test) stops the services like Ctrl-C does
            previous = signal.signal(signal.SIGTERM, _raise_interrupt)
        self.start()
        try:
            while self.poll():
                if self.failed:
                    self.event(f"required service {self.failed[0]} failed; stopping")
                    break
                if should_stop():
                    break
                time.sleep(0.05)
        except KeyboardInterrupt:
            self.event("interrupted; stopping services")
        finally:
            self.stop()
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)
        return 1 if self.failed else 0


def _raise_interrupt(*_: object) -> None:
    raise KeyboardInterrupt
