"""Is this session still connected to a router? From Zenoh's transport events.

A lost router link is noticed when the transport closes: at once for a reset or a
closed socket, within the session lease (``SessionConfig.lease_ms``) for a cut
cable or a hung router. The robot proxy stops the robot while no router is
connected (``DaniParams.require_router``)."""

from __future__ import annotations

import threading
import time

import zenoh


class RouterLink:
    """Tracks the routers this session has a transport to."""

    def __init__(self, session: zenoh.Session):
        self._lock = threading.Lock()
        self._routers: set[str] = set()
        self.lost_at: float | None = time.monotonic()
        self.losses = 0
        self._listener = session.info.declare_transport_events_listener(self._on_event, history=True)

    def _on_event(self, event) -> None:
        if event.transport.whatami != zenoh.WhatAmI.ROUTER:
            return
        zid = str(event.transport.zid)
        with self._lock:
            if event.kind == zenoh.SampleKind.PUT:
                self._routers.add(zid)
                self.lost_at = None
            else:
                self._routers.discard(zid)
                if not self._routers:
                    self.lost_at = time.monotonic()
                    self.losses += 1

    def connected(self) -> bool:
        with self._lock:
            return bool(self._routers)

    def undeclare(self) -> None:
        try:
            self._listener.undeclare()
        except zenoh.ZError:
            pass  # the session is already closed
