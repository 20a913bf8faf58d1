"""What stops a live study trial besides its end: an e-stop engage on the rig, an output
service's latch (its :class:`~lbg_net.bus.messages.EstopState`), or a service whose
health says ``estop`` or ``fault``.

:class:`HaltWatch` listens on the live executor's bus: ``since(t)`` names an engage heard
after ``t`` (a trial started at ``t`` is aborted by it even before any service has
answered with its latch), ``latched()`` names the services that hold a latch or a fault
now (the next trial does not start while there is one: the experimenter releases first).
"""

from __future__ import annotations

import threading
import time

from lbg_net.bus import catalog
from lbg_net.bus.messages import ESTOP_ENGAGE, EstopEngage, EstopState, Health, health_topic
from lbg_net.bus.transport import Bus

#: health states in which a service's outputs are not what the trial needs
HALT_STATES = ("estop", "fault")


class HaltWatch:
    """E-stop engages, latches and faults of the services of one setup (``kinds``: service
    name -> kind)."""

    def __init__(self, bus: Bus, kinds: dict[str, str], on_health=None):
        self._lock = threading.Lock()
        self._engaged: tuple[float, str] | None = None     # (monotonic time heard, who and why)
        self._latches: dict[str, str] = {}                  # service -> engaged_by, from its EstopState
        self._health: dict[str, str] = {}                   # service -> "state: detail" when halted
        self._on_health = on_health
        self._services = set(kinds)
        bus.subscriber(ESTOP_ENGAGE, self._engage)
        specs = [catalog.spec(kind) for kind in kinds.values()]
        for topic in {t for s in specs for t in s.publishes if t.message is EstopState}:
            bus.subscriber(topic, self._estop)
        for segment in {s.segment for s in specs}:
            bus.subscriber(health_topic(segment), self._health_of)

    def _engage(self, msg: EstopEngage) -> None:
        by = msg.issuer or "anonymous"
        with self._lock:
            self._engaged = (time.monotonic(), f"{by}: {msg.reason}" if msg.reason else by)

    def _estop(self, msg: EstopState) -> None:
        with self._lock:
            if msg.latched:
                self._latches[msg.service] = msg.engaged_by
            else:
                self._latches.pop(msg.service, None)

    def _health_of(self, msg: Health) -> None:
        if msg.service in self._services:
            with self._lock:
                if msg.state in HALT_STATES:
                    self._health[msg.service] = f"{msg.state}: {msg.detail}" if msg.detail else msg.state
                else:
                    self._health.pop(msg.service, None)
        if self._on_health is not None:
            self._on_health(msg)

    def since(self, t0: float) -> str | None:
        """Why a trial started at ``t0`` (monotonic) must stop now, or None."""
        with self._lock:
            if self._engaged is not None and self._engaged[0] >= t0:
                return f"e-stop engaged ({self._engaged[1]})"
        return self.latched()

    def latched(self) -> str | None:
        """The services latched or faulted now, with why, or None."""
        with self._lock:
            parts = [f"{s} e-stop latched ({by})" for s, by in sorted(self._latches.items())]
            parts += [f"{s} {state}" for s, state in sorted(self._health.items()) if s not in self._latches]
        return "; ".join(parts) or None
