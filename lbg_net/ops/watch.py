"""Watch a running setup from the outside: robot progress, collisions, closeness and
every service's health. Used by the demo, the experiments and the tests."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

from lbg_net.bus.config import SessionConfig
from lbg_net.bus.messages import ROBOT_STATE, ULTRASONIC, Health, RobotState, UltrasonicReading, decode
from lbg_net.errors import DecodeError
from lbg_net.bus.transport import Bus, open_session


@dataclass
class RunObservation:
    started_s: float | None = None      # first time the robot moved
    finished_s: float | None = None
    last_state: RobotState | None = None
    collisions: int = 0
    closeness_sum: float = 0.0
    closeness_n: int = 0
    trail: list[tuple[float, float, float]] = field(default_factory=list)
    health: dict[str, Health] = field(default_factory=dict)
    stopped_at: float | None = None

    @property
    def completion_time_s(self) -> float | None:
        if self.started_s is None or self.finished_s is None:
            return None
        return self.finished_s - self.started_s

    @property
    def mean_closeness_m(self) -> float | None:
        return self.closeness_sum / self.closeness_n if self.closeness_n else None


class SetupWatcher:
    """Subscribes to a rig's robot state, ultrasonic and ``lbg/<rig>/*/health``."""

    def __init__(self, rig: str, endpoint: str):
        cfg = SessionConfig(mode="client", listen=(), connect=(endpoint,))  # of the launcher's hub
        self.bus = Bus(open_session(cfg), rig)
        self.obs = RunObservation()
        self.finished = threading.Event()
        self.bus.subscriber(ROBOT_STATE, self._on_state)
        self.bus.subscriber(ULTRASONIC, self._on_echo)
        self._health_sub = self.bus.session.declare_subscriber(f"lbg/{rig}/*/health", self._on_health)

    def _on_state(self, s: RobotState) -> None:
        o = self.obs
        now = time.monotonic()
        if o.started_s is None and abs(s.linear_m_s) > 0.02:
            o.started_s = now
        o.last_state = s
        o.collisions = s.collisions
        o.trail.append((now, s.x_m, s.y_m))
        if s.finished and o.finished_s is None:
            o.finished_s = now
            self.finished.set()

    def _on_echo(self, e: UltrasonicReading) -> None:
        if e.valid and self.obs.started_s is not None and self.obs.finished_s is None:
            self.obs.closeness_sum += e.distance_m
            self.obs.closeness_n += 1

    def _on_health(self, sample) -> None:
        try:
            h = decode(sample.payload.to_bytes(), Health)
        except DecodeError:
            return
        self.obs.health[h.service] = h

    def close(self) -> None:
        self._health_sub.undeclare()
        self.bus.close()
