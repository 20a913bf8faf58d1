"""Is this session still connected to a router? From Zenoh's transport events.

A lost router link is noticed when the transport closes: at once for a reset or a
closed socket, within the session lease (``SessionConfig.lease_ms``) for a cut
cable or a hung router. The robot proxy stops the robot while no router is
connected (``RobotProxyParams.require_router``)."""

from __future__ import annotations

import threading
import time

import zenoh
from lbg_net.bus.messages import alive_key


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


class AliveWatch:
    """Liveliness of named services (``lbg/<rig>/@alive/<name>``), robust to lost events.

    Zenoh reports a token's appearance and disappearance as events. When a hung peer
    resumes at about the moment its lease runs out, the events from its old and new
    transports can arrive in an order that leaves the token marked gone although it
    is there (seen in the fault suite: the robot stayed stopped after the operator
    station came back). So while a watched service is marked gone, this also asks
    Zenoh every ``recheck_s`` which tokens exist. It only ever re-marks a service
    alive that Zenoh currently lists; a dead one is still noticed from the event
    (and the robot's command timeout guards regardless). ``on_event()`` is called
    first on the delivering thread for every event (the robot proxy raises that
    thread's priority there)."""

    def __init__(self, bus, names: tuple[str, ...], recheck_s: float = 0.5, on_event=None):
        self._bus = bus
        self.recheck_s = recheck_s
        self._keys = {name: alive_key(bus.rig, name) for name in names}
        self._names = {key: name for name, key in self._keys.items()}
        self.alive = {name: False for name in names}
        self.rechecks = 0
        self._next_check = 0.0
        self._on_event = on_event
        for name in names:
            bus.watch_alive(name, lambda up, name=name: self._event(name, up))

    def _event(self, name: str, up: bool) -> None:
        if self._on_event is not None:
            self._on_event()
        self.alive[name] = up

    def missing(self, now: float) -> list[str]:
        gone = [name for name, up in self.alive.items() if not up]
        if gone and now >= self._next_check:
            self._next_check = now + self.recheck_s
            for name in gone:
                self._query(self._keys[name])
        return gone

    def _query(self, key: str) -> None:
        def on_reply(reply) -> None:
            try:
                sample = reply.ok
            except Exception:  # noqa: BLE001 - an error reply just means "not listed"
                return
            if sample is not None:
                name = self._names.get(str(sample.key_expr))
                if name is not None and not self.alive[name]:
                    self.alive[name] = True
                    self.rechecks += 1

        try:
            self._bus.session.liveliness().get(key, on_reply, timeout=self.recheck_s)
        except zenoh.ZError:
            pass  # closing session
