"""Live parameters: get and set a running service's params over Zenoh (docs/parameters.md).

Each service answers ``lbg/<rig>/@param/<service>/**`` through a :class:`ParamServer`
(declared by :meth:`lbg_net.bus.runtime.Service.run`):

* a query without payload is a *get*: the reply is the service's current params, or the
  sub-tree the rest of the key names (``.../@param/guidance/wheel/steer_torque_limit_nm``),
  as JSON;
* a query with a JSON payload *sets* that sub-tree. The new params are built by
  :func:`lbg_net.bus.config.build`, the loader of the setup YAML, from the current ones
  with the sub-tree replaced, so a bad value is refused with the loader's own message
  (``services.<service>.params.<path>: <reason>``, the setup file's name aside) and
  changes nothing. A change of a field the service does not declare live
  (``Service.LIVE_PARAMS``) is refused too. An accepted set is prepared off the service
  loop (``Service.prepare_params``, e.g. loading models), handed to the loop thread,
  which applies it before its next cycle (``Service.apply_params``), then answered with
  the applied value, logged, and published as :class:`~lbg_net.bus.messages.ParamChange`
  on ``lbg/<rig>/<segment>/param``, where the recorder records it. Refusals are error
  replies carrying the reason, counted in the service's health (``@param/<service>:refused``).

:class:`ParamClient` is the caller's side (``lbg-net param``, the study runner).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import queue
import threading
import time
from collections import deque
from typing import Any

import zenoh

from lbg_net.bus import catalog
from lbg_net.bus.config import build, to_plain
from lbg_net.bus.messages import ParamChange, param_topic
from lbg_net.errors import ConfigError, LbgError

log = logging.getLogger("lbg_net.bus.params")

#: how long a set waits for the service loop to take it, at least (and 5 loop periods)
APPLY_TIMEOUT_S = 2.0


class ParamRefused(LbgError):
    """A set (or get) the service refused; the message says what and why."""


class ParamTimeout(LbgError):
    """No service answered a parameter query in time."""


def param_key(rig: str, service: str, path: str = "") -> str:
    """``lbg/<rig>/@param/<service>[/<path with dots as slashes>]``."""
    parts = split_path(path)
    for label, part in (("rig", rig), ("service", service), *(("path", p) for p in parts)):
        if not part or any(ch in part for ch in "*$?#/"):
            raise ValueError(f"bad {label} {part!r} for a parameter key")
    return "/".join(("lbg", rig, "@param", service, *parts))


def split_path(path: str) -> list[str]:
    """``wheel.steer`` or ``wheel/steer`` -> ``["wheel", "steer"]`` (empty: the whole params)."""
    return [p for p in path.replace("/", ".").split(".") if p] if path else []


def live_fields(prefix: str, cls: type, *, exclude: tuple[str, ...] = ()) -> tuple[str, ...]:
    """``prefix.<field>`` for each init field of dataclass ``cls`` not in ``exclude``
    (for a service's ``LIVE_PARAMS``)."""
    return tuple(f"{prefix}.{f.name}" for f in dataclasses.fields(cls) if f.init and f.name not in exclude)


def is_live(path: str, live: tuple[str, ...]) -> bool:
    return any(path == p or path.startswith(p + ".") for p in live)


def changed_paths(old: Any, new: Any, prefix: str = "") -> list[str]:
    """Dotted paths of the leaves that differ between two plain trees (a mapping that
    appears or goes counts at its own path)."""
    if isinstance(old, dict) and isinstance(new, dict):
        out: list[str] = []
        for k in sorted(set(old) | set(new), key=str):
            sub = f"{prefix}.{k}" if prefix else str(k)
            if k not in old or k not in new:
                out.append(sub)
            else:
                out.extend(changed_paths(old[k], new[k], sub))
        return out
    return [] if old == new else [prefix]


def _where(service: str, parts: list[str]) -> str:
    return ".".join(("services", service, "params", *parts))


def subtree(plain: Any, parts: list[str], service: str) -> Any:
    """The value at ``parts`` of a plain params tree; ConfigError naming the key if absent."""
    node = plain
    for i, part in enumerate(parts):
        if not isinstance(node, dict) or part not in node:
            known = f" (known: {', '.join(sorted(node))})" if isinstance(node, dict) else ""
            raise ConfigError(f"unknown key{known}", key=_where(service, parts[: i + 1]))
        node = node[part]
    return node


def value_at(plain: Any, parts: list[str]) -> Any:
    """The value at ``parts``, or None where there is none."""
    for part in parts:
        plain = plain.get(part) if isinstance(plain, dict) else None
    return plain


def with_value(plain: dict, parts: list[str], value: Any, service: str) -> Any:
    """A copy of ``plain`` with the sub-tree at ``parts`` replaced by ``value`` (a missing
    key is added, for the loader to refuse as unknown)."""
    if not parts:
        return value
    head, rest = parts[0], parts[1:]
    node = plain.get(head) if isinstance(plain, dict) else None
    if rest and node is not None and not isinstance(node, dict):
        raise ConfigError(f"has no sub-keys (it is {node!r})", key=_where(service, parts[:1]))
    return {**plain, head: with_value(node or {}, rest, value, service) if rest else value}


class _Handover:
    """One accepted set on its way to the service loop."""

    __slots__ = ("new", "prepared", "done", "error")

    def __init__(self, new: Any, prepared: Any):
        self.new, self.prepared = new, prepared
        self.done = threading.Event()
        self.error: str | None = None


class ParamServer:
    """Answers the parameter queries of one service (see the module docstring).

    ``service`` is a :class:`lbg_net.bus.runtime.Service` (duck-typed: ``name``, ``rig``,
    ``KIND``, ``bus``, ``params``, ``Params``, ``LIVE_PARAMS``, ``prepare_params``,
    ``apply_params``, ``loop.period``, ``log``). Gets are answered on Zenoh's thread;
    sets on a worker thread of their own, one at a time, so a slow prepare (model
    loading) blocks neither Zenoh nor the service loop."""

    def __init__(self, service: Any):
        self.service = service
        self.key = param_key(service.rig, service.name)
        segment = catalog.spec(service.KIND).segment if service.KIND else service.name
        self._pub = service.bus.publisher(param_topic(segment))
        self.pending: deque[_Handover] = deque()
        self._lock = threading.Lock()
        self._sets: queue.SimpleQueue = queue.SimpleQueue()
        self._closed = False
        self.accepted = 0
        self.refused = 0
        self._worker = threading.Thread(target=self._serve_sets, name=f"{service.name}-params", daemon=True)
        self._worker.start()
        service.bus.queryable(f"{self.key}/**", self._on_query)

    # -- Zenoh's thread -------------------------------------------------------
    def _on_query(self, query: zenoh.Query) -> None:
        wanted = str(query.key_expr)
        if query.payload is not None:
            self._sets.put(query)  # replied (and dropped) by the worker
            return
        try:
            if wanted == self.key or wanted.startswith(self.key + "/"):
                reply_key, parts = wanted, split_path(wanted[len(self.key) + 1:])
            else:  # a wildcard get (lbg/<rig>/@param/**): the whole params, on our own key
                reply_key, parts = self.key, []
            value = subtree(to_plain(self.service.params), parts, self.service.name)
            query.reply(reply_key, json.dumps(value), encoding=zenoh.Encoding.APPLICATION_JSON)
        except ConfigError as exc:
            self._refuse(query, str(exc))
        finally:
            query.drop()

    # -- the worker -----------------------------------------------------------
    def _serve_sets(self) -> None:
        while True:
            query = self._sets.get()
            if query is None:
                return
            try:
                self._set(query)
            except LbgError as exc:  # a bad value, a non-live field, a model file that does not load
                self._refuse(query, str(exc))
            except Exception as exc:  # noqa: BLE001 - a failed prepare must refuse the set, not kill the worker
                self.service.log.exception("live parameter set failed")
                self._refuse(query, f"{self.service.name}: the set failed: {exc!r}")
            finally:
                query.drop()

    def _set(self, query: zenoh.Query) -> None:
        svc = self.service
        wanted = str(query.key_expr)
        if not (wanted == self.key or wanted.startswith(self.key + "/")):
            raise ParamRefused(f"{svc.name}: a set names one service and key, not {wanted!r}")
        parts = split_path(wanted[len(self.key) + 1:])
        try:
            value = json.loads(query.payload.to_bytes())
        except (ValueError, UnicodeDecodeError) as exc:
            raise ConfigError(f"the value is not JSON ({exc})", key=_where(svc.name, parts)) from None
        old = svc.params
        old_plain = to_plain(old)
        where = _where(svc.name, [])
        new = build(svc.Params, with_value(old_plain, parts, value, svc.name), key=where)
        not_live = [p for p in changed_paths(old_plain, to_plain(new)) if not is_live(p, svc.LIVE_PARAMS)]
        if not_live:
            live = ", ".join(svc.LIVE_PARAMS) or "none"
            raise ParamRefused(f"{where}.{not_live[0]}: not live-changeable (live: {live}); change it in the "
                               "setup file and restart the service")
        applied = self._hand_over(new, svc.prepare_params(new))
        applied_value = subtree(to_plain(applied), parts, svc.name)
        query.reply(wanted, json.dumps(applied_value), encoding=zenoh.Encoding.APPLICATION_JSON)
        self._announce(".".join(parts), applied_value, value_at(old_plain, parts), query)

    def _hand_over(self, new: Any, prepared: Any) -> Any:
        """Queue ``new`` for the loop and wait until it applied it; the params it applied."""
        item = _Handover(new, prepared)
        with self._lock:
            if self._closed:
                raise ParamRefused(f"{self.service.name}: stopping, nothing changed")
            self.pending.append(item)
        timeout = max(APPLY_TIMEOUT_S, 5 * self.service.loop.period)
        if not item.done.wait(timeout):
            with self._lock:
                if item in self.pending:  # never taken: withdraw it
                    self.pending.remove(item)
                    raise ParamRefused(f"{self.service.name}: its loop did not take the change within "
                                       f"{timeout:g} s (stalled or not running); nothing changed")
            item.done.wait()  # being applied right now
        if item.error is not None:
            raise ParamRefused(item.error)
        return self.service.params

    def _announce(self, path: str, value: Any, previous: Any, query: zenoh.Query) -> None:
        svc = self.service
        source = query.attachment.to_string() if query.attachment is not None else ""
        self.accepted += 1
        svc.log.info("live parameter %s = %s (was %s), set by %s", path or "(all)", json.dumps(value),
                     json.dumps(previous), source or "an unnamed client")
        self._pub.put(ParamChange(seq=svc.next_seq(), stamp_s=time.monotonic(), service=svc.name, path=path,
                                  value_json=json.dumps(value), previous_json=json.dumps(previous),
                                  source=source))

    def _refuse(self, query: zenoh.Query, message: str) -> None:
        self.refused += 1
        self.service.bus.rejects.add(f"@param/{self.service.name}", "refused", message)
        self.service.log.warning("live parameter query refused: %s", message)
        try:
            query.reply_err(message)
        except zenoh.ZError:
            pass  # the querier is gone

    # -- the service loop thread ----------------------------------------------
    def apply_pending(self) -> None:
        """Apply the sets waiting for the loop (call it between cycles, on the loop thread)."""
        while True:
            with self._lock:
                if not self.pending:
                    return
                item = self.pending.popleft()
            try:
                self.service.apply_params(item.new, item.prepared)
            except (ConfigError, ParamRefused, ValueError) as exc:
                item.error = str(exc)
            except Exception as exc:  # noqa: BLE001 - a failed apply refuses the set; the loop goes on
                self.service.log.exception("applying a live parameter set failed")
                item.error = f"{self.service.name}: applying the set failed: {exc!r}"
            item.done.set()

    def close(self) -> None:
        """Refuse what waits for the loop and stop the worker (the bus undeclares the queryable)."""
        with self._lock:
            self._closed = True
            waiting = list(self.pending)
            self.pending.clear()
        for item in waiting:
            item.error = f"{self.service.name}: stopped before applying the change; nothing changed"
            item.done.set()
        self._sets.put(None)


class ParamClient:
    """Get and set the live parameters of a rig's services.

    ``session_or_bus`` is a ``zenoh.Session`` or a :class:`lbg_net.bus.transport.Bus`;
    ``source`` names the caller in the services' logs and the recorded
    :class:`~lbg_net.bus.messages.ParamChange` (self-declared: the ACL decides who may)."""

    def __init__(self, session_or_bus: Any, rig: str, *, timeout_s: float = 5.0, source: str = ""):
        self.session = getattr(session_or_bus, "session", session_or_bus)
        self.rig = rig
        self.timeout_s = timeout_s
        self.source = source

    def get(self, service: str, path: str = "") -> Any:
        """The current value of ``path`` (dotted; empty: all params) of ``service``, as plain data."""
        return self._query(service, path, None)

    def set(self, service: str, path: str, value: Any) -> Any:
        """Set ``path`` of ``service`` to ``value`` (plain data, as in the setup YAML); returns the
        applied value once the service applied it. Raises :class:`ParamRefused` with the
        service's reason (nothing changed), :class:`ParamTimeout` if no service answered."""
        return self._query(service, path, json.dumps(value))

    def _query(self, service: str, path: str, payload: str | None) -> Any:
        key = param_key(self.rig, service, path)
        replies = self.session.get(key, payload=payload, timeout=self.timeout_s,
                                   attachment=self.source or None)
        for reply in replies:
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_bytes())
            raise ParamRefused(reply.err.payload.to_string())
        what = "set" if payload is not None else "get"
        raise ParamTimeout(f"no answer to the {what} of {key} within {self.timeout_s:g} s: is service "
                           f"{service!r} running on rig {self.rig!r}? (on a secured rig only the experimenter "
                           "identity may query lbg/*/@param/**)")
