"""The e-stop latch every output service holds (robot proxy, wheel/pedal, stylus, teleop).

* ``lbg/<rig>/estop/engage`` (:class:`EstopEngage`, no authentication): latch at once.
  The service's ``on_change(True)`` runs on the bus thread (it sets the device's latch
  flags, e.g. the compiled servo's e-stop word); its loop zeroes the outputs from its
  next cycle and stays zero while :attr:`EstopLatch.latched`.
* ``lbg/<rig>/estop/release`` (:class:`EstopRelease`): lifts the latch only if
  :class:`~lbg_net.bus.estop_auth.ReleaseVerifier` accepts it (signed by an allowed
  identity of the rig PKI, fresh, not replayed). Every refusal is counted
  (``estop/release:<kind>`` in ``Health.rejected``, and ``releases_refused``) and named
  in the health detail. Without ``estop.ca`` no release is ever accepted: only a
  restart clears the latch.
* Nothing else lifts it: the engage's publisher going away, silence, a restart of
  another service, a malformed message (dropped and counted by the subscriber).
* ``lbg/<rig>/<segment>/estop`` (:class:`EstopState`): published on every change and
  with health (2 Hz), and answered to queries. A service starting up asks every
  peer's latch (``lbg/<rig>/*/estop``) and starts latched if any is; with
  ``start: latched`` it starts latched regardless (the safe choice where a restarted
  service must never move before an experimenter says so, see docs/hardware.md).
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from lbg_net.bus.ratelimit import RateLimiter
from lbg_net.bus.messages import (ESTOP_ENGAGE, ESTOP_RELEASE, EstopEngage, EstopRelease, EstopState, Health,
                                  decoder_for, encode)
from lbg_net.bus.transport import Bus, Publisher
from lbg_net.errors import DecodeError

log = logging.getLogger("lbg_net.bus.estop")

#: engages beyond this rate per key are dropped (the first one already latched)
ENGAGE_MAX_RATE_HZ = 200.0
#: releases beyond this rate are refused unchecked (and counted as ``rate`` refusals): each
#: check costs two ECDSA verifications
RELEASE_MAX_RATE_HZ = 50.0
#: where a release is counted in ``Health.rejected``
RELEASE_WHERE = "estop/release"


@dataclass(frozen=True)
class EstopConfig:
    """A service's e-stop settings (``params.estop`` of robot, wheel, phantom, teleop).

    ca : the rig CA a release's certificate must be issued by (None: no release is
        ever accepted; only a restart clears a latch)
    release_identities : certificate common names that may release (``{rig}`` is
        replaced by the rig name)
    max_age_s : a release must be issued within this of the device's wall clock (s)
    skew_s : tolerated clock difference between issuer and device (s)
    start : ``query``: start latched if any peer reports a latch; ``latched``: always
        start latched (a release is needed after every start)
    query_timeout_s : how long the start-up query waits for peers (s)
    """

    ca: Path | None = None
    release_identities: tuple[str, ...] = ("experimenter.{rig}",)
    max_age_s: float = 30.0
    skew_s: float = 2.0
    start: Literal["query", "latched"] = "query"
    query_timeout_s: float = 0.5

    def __post_init__(self) -> None:
        if self.start not in ("query", "latched"):
            raise ValueError(f"start must be 'query' or 'latched' (got {self.start!r})")
        if not (self.max_age_s > 0 and self.skew_s >= 0 and self.query_timeout_s > 0):
            raise ValueError("max_age_s and query_timeout_s must be > 0, skew_s >= 0")
        if not self.release_identities:
            raise ValueError("release_identities names nobody")


class EstopLatch:
    """One service's latch. ``state_pub`` publishes its :class:`EstopState` (the service
    declares it, so the catalog sees the topic); ``on_change(latched)`` runs on every
    change, on the thread that caused it."""

    def __init__(self, bus: Bus, service: str, config: EstopConfig, state_pub: Publisher,
                 on_change: Callable[[bool], None] = lambda _latched: None, logger: logging.Logger = log):
        self.bus = bus
        self.service = service
        self.config = config
        self._pub = state_pub
        self._on_change = on_change
        self._log = logger
        self._lock = threading.Lock()
        self._seq = 0
        self.latched = False
        self.since_s = 0.0
        self._since_wall_s = 0.0
        self.engaged_by = ""
        self.releases_refused = 0
        self.last_refusal = ""
        self._verifier = self._make_verifier(bus.rig, config)
        self._release_limit = RateLimiter(RELEASE_MAX_RATE_HZ)
        self._queryable = bus.session.declare_queryable(state_pub.key_expr, self._answer)
        if config.start == "latched":
            self.engage("start (estop.start: latched)")
        else:
            self._learn_from_peers(bus, config.query_timeout_s)
        bus.subscriber(ESTOP_ENGAGE, self._on_engage, max_rate_hz=ENGAGE_MAX_RATE_HZ)
        bus.subscriber(ESTOP_RELEASE, self._on_release)   # rate-limited in the handler: a refusal like any other
        self.publish()

    @staticmethod
    def _make_verifier(rig: str, config: EstopConfig):
        if config.ca is None:
            return None
        # lazy: the verifier loads `cryptography`, which a service with no CA never needs
        from lbg_net.bus.estop_auth import ReleaseVerifier

        identities = tuple(i.format(rig=rig) for i in config.release_identities)
        return ReleaseVerifier(rig, config.ca, identities, max_age_s=config.max_age_s, skew_s=config.skew_s)

    # -- engage / release -----------------------------------------------------------
    def engage(self, by: str) -> None:
        with self._lock:
            if self.latched:
                return
            self.latched, self.engaged_by = True, by
            self.since_s, self._since_wall_s = time.monotonic(), time.time()
        self._log.warning("E-STOP latched (%s): outputs held at zero until a signed release", by)
        self._on_change(True)
        self.publish()

    def _on_engage(self, msg: EstopEngage) -> None:
        by = msg.issuer or "anonymous"
        self.engage(f"{by}: {msg.reason}" if msg.reason else by)

    def _on_release(self, msg: EstopRelease) -> None:
        if not self.latched:
            return   # nothing to release; the nonce is not spent
        if not self._release_limit.allow(RELEASE_WHERE):
            self._refuse("rate", f"more than {RELEASE_MAX_RATE_HZ:g} releases a second: not checked")
            return
        if self._verifier is None:
            self._refuse("no_ca", "no estop.ca configured: no release is accepted (restart to clear)")
            return
        refusal = self._verifier.check(msg, self._since_wall_s)
        if refusal is not None:
            self._refuse(refusal.kind, refusal.detail)
            return
        with self._lock:
            if not self.latched:
                return
            self.latched, self.since_s, self.engaged_by = False, 0.0, ""
        self._log.warning("E-STOP released by %s", msg.issuer)
        self._on_change(False)
        self.publish()

    def _refuse(self, kind: str, detail: str) -> None:
        with self._lock:
            self.releases_refused += 1
            self.last_refusal = f"{kind}: {detail}"
        self.bus.rejects.add(RELEASE_WHERE, kind, detail)
        self.publish()

    # -- state ------------------------------------------------------------------------
    def state(self) -> EstopState:
        with self._lock:
            self._seq += 1
            return EstopState(seq=self._seq, stamp_s=time.monotonic(), service=self.service, latched=self.latched,
                              since_s=self.since_s, engaged_by=self.engaged_by,
                              releases_refused=self.releases_refused, last_refusal=self.last_refusal)

    def publish(self) -> None:
        self._pub.put(self.state())

    def _answer(self, query) -> None:
        query.reply(self._pub.key_expr, encode(self.state()))

    def _learn_from_peers(self, bus: Bus, timeout_s: float) -> None:
        """Latch if any peer answers that it is latched (a start during an e-stop)."""
        decode = decoder_for(EstopState)
        own = self._pub.key_expr
        for reply in bus.session.get(f"lbg/{bus.rig}/*/estop", timeout=timeout_s):
            sample = reply.ok
            if sample is None or str(sample.key_expr) == own:
                continue
            try:
                peer = decode(sample.payload.to_bytes())
            except DecodeError as exc:
                bus.rejects.add(str(sample.key_expr), exc.kind, exc.detail)
                continue
            if peer.latched:
                self.engage(f"peer {peer.service} latched at start-up ({peer.engaged_by})")
                return

    def health(self, health: Health) -> Health:
        """``health`` with state ``estop`` and the latch in the detail while latched, and
        the refusals in the detail whenever there were any; publishes the latch state
        too (so it goes out with every health message)."""
        self.publish()
        parts = []
        if self.latched:
            parts.append(f"E-STOP latched ({self.engaged_by})")
        if self.releases_refused:
            parts.append(f"{self.releases_refused} releases refused (last {self.last_refusal})")
        if not parts:
            return health
        state = "estop" if self.latched and health.state == "running" else health.state
        detail = "; ".join(parts + ([health.detail] if health.detail else []))
        return dataclasses.replace(health, state=state, detail=detail)
