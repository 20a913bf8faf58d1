"""Zenoh sessions from config, typed publishers and subscribers, liveliness.

Control topics (``Topic.control``) are published express, at real-time priority,
with congestion control DROP: a late sample is worth less than the next one.
Subscribers either keep only the latest valid sample (a latest-value slot, read by
the service loop) or call a handler for each one. Either way a payload is decoded
and validated before anyone sees it; bad payloads are dropped and counted in a
:class:`RejectCounter`, logged once per key and kind, never raised into a loop.
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
import weakref
from collections.abc import Callable
from typing import Generic, NamedTuple, TypeVar

import zenoh

from lbg_net.bus.config import SessionConfig
from lbg_net.errors import ConfigError, DecodeError
from lbg_net.bus.messages import Message, Topic, alive_key, decoder_for, encoder_for
from lbg_net.bus.wire import encoding, schema_key, wire_schema
from lbg_net.bus.config import load_yaml
from lbg_net.bus.ratelimit import RateLimiter

log = logging.getLogger("lbg_net.bus.transport")

M = TypeVar("M", bound=Message)

#: Set by the launcher: endpoints of its local hub, appended to every session's ``connect``.
HUB_ENV = "LBG_ZENOH_HUB"

#: how long :meth:`Bus.close` retries an entity another thread is using (a put under way)
_BUSY_RETRY_S = 0.05

#: every Bus not yet closed: Zenoh runs Python callbacks on threads of its own that end
#: only when their session closes, so one open session keeps the interpreter from exiting
_OPEN_BUSES: weakref.WeakSet = weakref.WeakSet()


def zenoh_config(cfg: SessionConfig, *, extra_connect: tuple[str, ...] = ()) -> zenoh.Config:
    """Translate a :class:`SessionConfig` into a ``zenoh.Config``.

    Missing TLS or auth files are reported here, naming the file, rather than as a
    connect timeout later."""
    zc = zenoh.Config()
    if cfg.tls is not None or cfg.auth is not None:
        # lazy: the checks load `cryptography`, which a session without TLS never needs
        from lbg_net.security.preflight import check_session_security

        check_session_security(cfg)  # names the bad file instead of a later connect timeout

    def put(key: str, value: object) -> None:
        try:
            zc.insert_json5(key, json.dumps(value))
        except zenoh.ZError as exc:
            raise ConfigError(f"zenoh rejected {value!r}: {exc}", key=f"session ({key})") from None

    put("mode", cfg.mode)
    put("scouting/multicast/enabled", cfg.multicast)
    put("scouting/gossip/enabled", cfg.gossip)
    put("listen/endpoints", list(cfg.listen))
    connect = list(cfg.connect) + [e for e in extra_connect if e not in cfg.connect]
    if cfg.mode == "client" and not connect and not cfg.multicast:
        raise ConfigError("a client needs a router to connect to: list it here, or run the setup "
                          "with `lbg-net launch`, whose hub is that router", key="session.connect")
    put("connect/endpoints", connect)
    if cfg.mode != "router" and connect:
        # keep retrying a hub or router that is not up yet instead of failing at open
        put("connect/timeout_ms", {"peer": -1, "client": -1})
        put("connect/exit_on_failure", {"peer": False, "client": False})
    put("transport/link/rx/max_message_size", cfg.max_message_size)
    # every sample carries its publisher's HLC timestamp: recordings order messages from
    # several hosts by it (docs/wire.md); routers stamp by default, sessions do not
    put("timestamping/enabled", {"router": True, "peer": True, "client": True})
    # Zenoh's same-host shared-memory optimisation carries payloads over 3 KiB around the
    # link, and so around max_message_size; lbg messages are small (overrides can re-enable it)
    put("transport/shared_memory/enabled", False)
    put("transport/link/tx/lease", cfg.lease_ms)
    put("transport/link/tx/keep_alive", cfg.keep_alive)
    if cfg.tls is not None:
        tls = cfg.tls
        _require_file(tls.root_ca, "session.tls.root_ca")
        put("transport/link/tls/root_ca_certificate", str(tls.root_ca))
        if tls.cert is not None or tls.key is not None:
            if tls.cert is None or tls.key is None:
                raise ConfigError("cert and key go together", key="session.tls")
            _require_file(tls.cert, "session.tls.cert")
            _require_file(tls.key, "session.tls.key")
            for side in ("listen", "connect"):
                put(f"transport/link/tls/{side}_certificate", str(tls.cert))
                put(f"transport/link/tls/{side}_private_key", str(tls.key))
        put("transport/link/tls/enable_mtls", tls.mutual)
        put("transport/link/tls/verify_name_on_connect", tls.verify_name_on_connect)
    if cfg.auth is not None:
        auth = cfg.auth
        if auth.user is not None:
            put("transport/auth/usrpwd/user", auth.user)
            put("transport/auth/usrpwd/password", auth.password or "")
        if auth.dictionary_file is not None:
            _require_file(auth.dictionary_file, "session.auth.dictionary_file")
            put("transport/auth/usrpwd/dictionary_file", str(auth.dictionary_file))
    if cfg.access_control is not None:
        _require_file(cfg.access_control, "session.access_control")
        put("access_control", load_yaml(cfg.access_control))
    for key, value in cfg.overrides.items():
        put(key, value)
    return zc


def _require_file(path, key: str) -> None:
    if not path.is_file():
        raise ConfigError(f"file not found: {path}", key=key)


def hub_endpoints() -> tuple[str, ...]:
    raw = os.environ.get(HUB_ENV, "")
    return tuple(e for e in raw.split(",") if e)


def open_session(cfg: SessionConfig) -> zenoh.Session:
    """Open a Zenoh session, adding the launcher's hub (if any) to ``connect``."""
    return zenoh.open(zenoh_config(cfg, extra_connect=hub_endpoints()))


class RejectCounter:
    """Counts dropped inputs per ``<key>:<kind>`` and logs each pair once."""

    def __init__(self, logger: logging.Logger = log):
        self._lock = threading.Lock()
        self.counts: dict[str, int] = {}
        self._log = logger

    def add(self, where: str, kind: str, detail: str = "") -> None:
        label = f"{where}:{kind}"
        with self._lock:
            n = self.counts.get(label, 0) + 1
            self.counts[label] = n
        if n == 1:
            self._log.warning("dropped input on %s (%s): %s (further ones counted only)", where, kind, detail)

    def total(self) -> int:
        with self._lock:
            return sum(self.counts.values())

    def snapshot(self) -> dict[str, int]:
        with self._lock:
            return dict(self.counts)


def _no_encoder(msg: Message) -> bytes:
    raise TypeError("this publisher sends raw bytes only (put_bytes)")


_ENCODINGS: dict[type[Message], zenoh.Encoding] = {}


def zenoh_encoding(message: type[Message]) -> zenoh.Encoding:
    """``application/msgpack;<SCHEMA>`` as a zenoh Encoding (built once per type)."""
    enc = _ENCODINGS.get(message)
    if enc is None:
        enc = _ENCODINGS[message] = zenoh.Encoding(encoding(message))
    return enc


class Publisher(Generic[M]):
    """Typed publisher on one topic; ``put`` encodes the message. The publisher declares
    the payload's zenoh Encoding (set once here, so ``put`` pays nothing for it)."""

    def __init__(self, session: zenoh.Session, key_expr: str, control: bool, message: type[M] | None = None):
        """``message``: the type ``put`` accepts (None: raw bytes only, ``put_bytes``)."""
        self.key_expr = key_expr
        self._encode = encoder_for(message) if message is not None else _no_encoder
        enc = zenoh_encoding(message) if message is not None else None
        if control:
            self._pub = session.declare_publisher(
                key_expr,
                encoding=enc,
                congestion_control=zenoh.CongestionControl.DROP,
                priority=zenoh.Priority.REAL_TIME,
                express=True,
            )
        else:
            self._pub = session.declare_publisher(
                key_expr, encoding=enc, congestion_control=zenoh.CongestionControl.BLOCK,
                priority=zenoh.Priority.DATA,
            )

    def put(self, msg: M) -> None:
        self._pub.put(self._encode(msg))

    def put_bytes(self, payload: bytes) -> None:
        """Publish raw bytes (replay, fuzzing): receivers still validate them."""
        self._pub.put(payload)

    def undeclare(self) -> None:
        self._pub.undeclare()


def sample_source(sample: zenoh.Sample) -> str | None:
    """The Zenoh id of the session that published ``sample``: its ``source_info`` (set by
    a publisher that marks its puts, e.g. the bus fuzzer), else the id in its HLC
    timestamp (every lbg session stamps its samples, and routers keep a sample's stamp)."""
    info = sample.source_info
    if info is not None:
        return str(info.source_id.zid)
    ts = sample.timestamp
    return None if ts is None else str(ts.get_id())


class Received(NamedTuple, Generic[M]):
    """A decoded message with the local monotonic time it arrived (a tuple: built per sample)."""

    msg: M
    received_s: float


class Subscriber(Generic[M]):
    """Typed subscriber. Keeps the latest valid message (``latest``) and, if given,
    calls ``handler(msg)`` from Zenoh's thread for each one. A handler that raises is
    counted as ``handler`` rejection; it never kills the subscription. ``ignore(sample)``
    true drops a sample before anything else looks at it (not decoded, not counted as a
    reject, only in ``ignored``): an instrument's way of not hearing its own injections."""

    def __init__(
        self,
        session: zenoh.Session,
        key_expr: str,
        message: type[M],
        rejects: RejectCounter,
        handler: Callable[[M], None] | None = None,
        max_rate_hz: float | None = None,
        ignore: Callable[[zenoh.Sample], bool] | None = None,
    ):
        self.key_expr = key_expr
        self.message = message
        self.count = 0
        self.ignored = 0
        self._ignore = ignore
        self._rejects = rejects
        self._handler = handler
        self._decode = decoder_for(message)
        # a plain (msg, received_s) tuple: built per sample, and a NamedTuple's Python-level
        # __new__ costs twice as much; latest() wraps it
        self._latest: tuple[M, float] | None = None
        self._limiter = None
        if max_rate_hz is not None:
            self._limiter = RateLimiter(max_rate_hz)
        self._sub = session.declare_subscriber(key_expr, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        if self._ignore is not None and self._ignore(sample):
            self.ignored += 1
            return
        if self._limiter is not None:
            where = str(sample.key_expr)
            if not self._limiter.allow(where):
                self._rejects.add(where, "rate", f"faster than {self._limiter.rate_hz:g} Hz")
                return
        try:
            msg = self._decode(sample.payload.to_bytes())
        except DecodeError as exc:
            self._rejects.add(str(sample.key_expr), exc.kind, exc.detail)
            return
        self._latest = (msg, time.monotonic())
        self.count += 1
        if self._handler is not None:
            try:
                self._handler(msg)
            except Exception as exc:  # noqa: BLE001 - a faulty handler must not kill the bus thread
                self._rejects.add(str(sample.key_expr), "handler", repr(exc))

    def latest(self) -> Received[M] | None:
        rec = self._latest
        return None if rec is None else Received._make(rec)

    def latest_if_fresh(self, max_age_s: float, now: float | None = None) -> M | None:
        """The latest message if it arrived within ``max_age_s``, else None."""
        rec = self._latest
        if rec is None:
            return None
        msg, received_s = rec
        if (now if now is not None else time.monotonic()) - received_s > max_age_s:
            return None
        return msg

    def undeclare(self) -> None:
        self._sub.undeclare()


class Bus:
    """One rig's view of a Zenoh session: typed pub/sub on :class:`Topic` s,
    liveliness tokens, and one reject counter for everything it receives."""

    def __init__(self, session: zenoh.Session, rig: str, rejects: RejectCounter | None = None):
        self.session = session
        self.rig = rig
        self.rejects = rejects or RejectCounter()
        self._entities: list = []
        #: message types this bus publishes, whose JSON Schemas its queryable answers
        self._published: dict[str, type[Message]] = {}
        self._schema_queryable = None
        _OPEN_BUSES.add(self)

    @classmethod
    def open(cls, cfg: SessionConfig, rig: str) -> Bus:
        return cls(open_session(cfg), rig)

    def publisher(self, topic: Topic, *, rig: str | None = None) -> Publisher:
        pub = Publisher(self.session, topic.key(rig or self.rig), topic.control, topic.message)
        self._entities.append(pub)
        self._describe(topic.message)
        return pub

    def _describe(self, message: type[Message]) -> None:
        """Answer ``lbg/<rig>/@schema/<SCHEMA>`` for every type this bus publishes: the
        publisher's own build is the one that knows what its bytes mean."""
        self._published[message.SCHEMA] = message
        if self._schema_queryable is None:
            self._schema_queryable = self.session.declare_queryable(
                f"lbg/{self.rig}/@schema/**", self._answer_schema)
            self._entities.append(self._schema_queryable)

    def _answer_schema(self, query: zenoh.Query) -> None:
        wanted = query.key_expr
        for cls in list(self._published.values()):
            key = schema_key(self.rig, cls)
            if wanted.intersects(zenoh.KeyExpr(key)):
                query.reply(key, json.dumps(wire_schema(cls), sort_keys=True),
                            encoding=zenoh.Encoding.APPLICATION_JSON)

    def subscriber(
        self, topic: Topic, handler: Callable[[Message], None] | None = None, *, rig: str | None = None,
        max_rate_hz: float | None = None, ignore: Callable[[zenoh.Sample], bool] | None = None,
    ) -> Subscriber:
        """``max_rate_hz`` drops (and counts as ``rate``) samples beyond that rate per key;
        ``ignore`` drops the samples it is true for (see :class:`Subscriber`)."""
        sub = Subscriber(self.session, topic.key(rig or self.rig), topic.message, self.rejects, handler,
                         max_rate_hz, ignore)
        self._entities.append(sub)
        return sub

    def queryable(self, key_expr: str, handler: Callable[[zenoh.Query], None]):
        """A raw queryable on ``key_expr`` (undeclared with the bus); ``handler`` runs on Zenoh's thread."""
        q = self.session.declare_queryable(key_expr, handler)
        self._entities.append(q)
        return q

    def declare_alive(self, service: str):
        token = self.session.liveliness().declare_token(alive_key(self.rig, service))
        self._entities.append(token)
        return token

    def watch_alive(self, service: str, on_change: Callable[[bool], None]):
        """Call ``on_change(True/False)`` as ``service``'s liveliness token appears or goes."""

        def cb(sample: zenoh.Sample) -> None:
            on_change(sample.kind == zenoh.SampleKind.PUT)

        sub = self.session.liveliness().declare_subscriber(alive_key(self.rig, service), cb, history=True)
        self._entities.append(sub)
        return sub

    def close(self) -> None:
        """Undeclare everything (tokens first, so peers see us go) and close the session.
        The session is closed whatever an undeclare does: an open one would keep its
        callback threads, and so the process, alive."""
        try:
            for ent in reversed(self._entities):
                _undeclare(ent)
            self._entities.clear()
        finally:
            _OPEN_BUSES.discard(self)
            self.session.close()


def _undeclare(ent) -> None:
    """Undeclare one entity; one that another thread is publishing on right now
    (zenoh-python: ``RuntimeError: Already borrowed``) is retried briefly, then left to
    the session's close, which undeclares it anyway."""
    deadline = time.monotonic() + _BUSY_RETRY_S
    while True:
        try:
            ent.undeclare()
            return
        except zenoh.ZError:
            return  # already gone with a closing session
        except RuntimeError as exc:
            if "borrowed" not in str(exc) or time.monotonic() > deadline:
                log.warning("could not undeclare %r (%s); closing the session undeclares it", ent, exc)
                return
            time.sleep(0.001)


def close_open_buses() -> int:
    """Close every Bus still open (a test run's or a script's safety net at exit); returns
    how many there were."""
    left = list(_OPEN_BUSES)
    for bus in left:
        try:
            bus.close()
        except Exception as exc:  # noqa: BLE001 - close the others whatever one does
            log.warning("closing a leftover bus on rig %s: %r", bus.rig, exc)
    return len(left)
