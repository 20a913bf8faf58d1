"""YAML setup files -> typed, validated config objects.

A small dataclass validator instead of a schema library: every config object is a
frozen dataclass, :func:`build` checks keys and types against its annotations, and
every error names the file, the key path and the reason
(``sim.yaml: services.robot.params.timeout_s: expected a number, got 'soon'``).
Paths in a config are resolved relative to the file that names them.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from lbg_net.errors import ConfigError

# --------------------------------------------------------------------------- generic builder


def build(cls: type, data: Any, *, file: str | None = None, key: str = "") -> Any:
    """Build dataclass ``cls`` from plain data, checking every key and type.

    ``Path`` fields are resolved relative to the directory of ``file``."""
    return _convert(cls, data, file, key)


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _convert(tp: Any, value: Any, file: str | None, key: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(arg, value, file, key)
            except ConfigError as exc:
                errors.append(exc.reason)
        raise ConfigError("; ".join(errors), file=file, key=key or None)
    if origin is Literal:
        if value not in args:
            raise ConfigError(f"must be one of {list(args)}, got {value!r}", file=file, key=key or None)
        return value
    if dataclasses.is_dataclass(tp):
        return _convert_dataclass(tp, value, file, key)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"expected true/false, got {value!r}", file=file, key=key or None)
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"expected an integer, got {value!r}", file=file, key=key or None)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"expected a number, got {value!r}", file=file, key=key or None)
        if not math.isfinite(value):
            raise ConfigError(f"must be finite, got {value!r}", file=file, key=key or None)
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"expected a string, got {value!r}", file=file, key=key or None)
        return value
    if tp is Path:
        if not isinstance(value, str) or not value:
            raise ConfigError(f"expected a file path, got {value!r}", file=file, key=key or None)
        path = Path(value).expanduser()
        if not path.is_absolute() and file:
            path = Path(file).resolve().parent / path
        return path
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"expected a list, got {value!r}", file=file, key=key or None)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, file, f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"expected {len(args)} items, got {len(value)}", file=file, key=key or None)
        return tuple(_convert(a, v, file, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"expected a mapping, got {value!r}", file=file, key=key or None)
        ktype, vtype = args
        return {
            _convert(ktype, k, file, key): _convert(vtype, v, file, f"{key}.{k}" if key else str(k))
            for k, v in value.items()
        }
    raise TypeError(f"config type {tp!r} not supported")  # a programming error, not user input


def _convert_dataclass(cls: type, value: Any, file: str | None, key: str) -> Any:
    if value is None:
        value = {}
    if not isinstance(value, dict):
        raise ConfigError(f"expected a mapping for {cls.__name__}, got {value!r}", file=file, key=key or None)
    hints = typing.get_type_hints(cls)
    known = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(map(str, value)) - set(known))
    if unknown:
        where = f"{key}.{unknown[0]}" if key else unknown[0]
        raise ConfigError(f"unknown key (known: {', '.join(sorted(known))})", file=file, key=where)
    kwargs = {}
    for name, f in known.items():
        sub = f"{key}.{name}" if key else name
        if name in value:
            kwargs[name] = _convert(hints[name], value[name], file, sub)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError("required key is missing", file=file, key=sub)
    try:
        obj = cls(**kwargs)
    except ConfigError as exc:
        raise ConfigError(exc.reason, file=file, key=f"{key}.{exc.key}" if key and exc.key else key or exc.key) from None
    except ValueError as exc:  # __post_init__ range checks
        raise ConfigError(str(exc), file=file, key=key or None) from None
    return obj


def to_plain(obj: Any) -> Any:
    """The plain data (YAML/JSON-ready) that :func:`build` turns back into ``obj``: dataclasses
    become mappings of their init fields, tuples lists, paths strings."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.init}
    if isinstance(obj, (tuple, list)):
        return [to_plain(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_plain(v) for k, v in obj.items()}
    if isinstance(obj, Path):
        return str(obj)
    return obj


def load_yaml(path: str | Path) -> Any:
    """Read a YAML file; a missing or malformed file raises ConfigError naming it."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError("file not found", file=str(path)) from None
    except OSError as exc:
        raise ConfigError(f"cannot read: {exc.strerror}", file=str(path)) from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(f"{where}bad YAML: {problem}", file=str(path)) from None


def positive(name: str, value: float) -> None:
    """Raise ValueError unless ``value`` > 0 (for ``__post_init__`` checks)."""
    if not value > 0:
        raise ValueError(f"{name} must be > 0 (got {value})")


def check_range(owner: object, lo: float, hi: float, *names: str, above: bool = False) -> None:
    """Raise ValueError unless each named field of ``owner`` is in [lo, hi] (``above``: in
    (lo, hi]); NaN is out of every range. For ``__post_init__`` checks of params: the
    setup loader and a live set then refuse the value with the file/key and this reason."""
    for name in names:
        v = getattr(owner, name)
        if not ((lo < v if above else lo <= v) and v <= hi):
            raise ValueError(f"{name} must be in {'(' if above else '['}{lo:g}, {hi:g}] (got {v})")


def check_realtime_priority(priority: int, name: str = "realtime_priority") -> None:
    """Raise ValueError unless ``priority`` is a SCHED_FIFO priority or 0 (off); for ``__post_init__``."""
    if not 0 <= priority <= 99:
        raise ValueError(f"{name} must be in [0, 99] (got {priority})")


def existing_file(name: str, path: Path | None) -> None:
    """Raise ValueError unless ``path`` names an existing file (for ``__post_init__``)."""
    if path is not None and not Path(path).is_file():
        raise ValueError(f"{name} file not found: {path}")


# --------------------------------------------------------------------------- setup files


@dataclass(frozen=True)
class TlsConfig:
    """TLS for the Zenoh session. ``root_ca`` verifies the peer; ``cert``/``key`` are
    this node's own (required for a listener, and for mutual TLS on both sides)."""

    root_ca: Path
    cert: Path | None = None
    key: Path | None = None
    mutual: bool = False
    verify_name_on_connect: bool = True


@dataclass(frozen=True)
class AuthConfig:
    """User/password authentication. ``user`` and ``password`` identify this node;
    ``dictionary_file`` (``user:password`` lines) is what a listener accepts."""

    user: str | None = None
    password: str | None = None
    dictionary_file: Path | None = None


@dataclass(frozen=True)
class SessionConfig:
    """How a service opens its Zenoh session.

    The default is a peer on loopback with multicast scouting off. The launcher adds its
    local hub (a router, see :mod:`lbg_net.ops.launch`) to ``connect``: the shipped
    single-host setups are ``mode: client`` of that hub, peers would meet there and
    then connect directly by gossip.
    ``lease_ms`` bounds how fast a dead *or hung* peer is noticed; ``overrides`` sets
    any other Zenoh config key (JSON values) for what this object does not name."""

    mode: Literal["peer", "client", "router"] = "peer"
    listen: tuple[str, ...] = ("tcp/127.0.0.1:0",)
    connect: tuple[str, ...] = ()
    multicast: bool = False
    gossip: bool = True
    tls: TlsConfig | None = None
    auth: AuthConfig | None = None
    access_control: Path | None = None
    max_message_size: int = 1 << 20
    lease_ms: int = 200
    keep_alive: int = 4
    overrides: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        positive("max_message_size", self.max_message_size)
        positive("lease_ms", self.lease_ms)
        positive("keep_alive", self.keep_alive)


@dataclass(frozen=True)
class ServiceEntry:
    """One service of a setup: its ``kind`` (a registered service type), its device
    ``driver`` where it has one, and the raw ``params``/``device`` mappings, which the
    service and driver validate against their own typed Params (see :func:`lbg_net.services.load_setup`)."""

    kind: str
    driver: str | None = None
    params: dict[str, Any] = field(default_factory=dict)
    device: dict[str, Any] = field(default_factory=dict)
    required: bool = True
    restart: Literal["never", "on-failure", "always"] = "never"
    max_restarts: int = 3
    restart_delay_s: float = 0.5


@dataclass(frozen=True)
class SetupConfig:
    """A whole setup file: rig name, session, services. ``hub`` makes the launcher
    run a Zenoh router on a free loopback port (``hub_port``: 0) for the services to
    connect to; its routing threads run at SCHED_FIFO ``hub_realtime_priority`` where
    permitted (0: normal scheduling), as every message of a client setup crosses them."""

    rig: str
    services: dict[str, ServiceEntry]
    session: SessionConfig = SessionConfig()
    hub: bool = True
    hub_port: int = 0
    hub_realtime_priority: int = 15
    source: Path | None = None

    def __post_init__(self) -> None:
        if not 0 <= self.hub_port <= 65535:
            raise ValueError(f"hub_port must be in [0, 65535] (got {self.hub_port})")
        check_realtime_priority(self.hub_realtime_priority, "hub_realtime_priority")


def read_setup(path: str | Path) -> SetupConfig:
    """Load a setup YAML and check its shape (rig, session, services with their fields).
    The services' own params are checked by :func:`lbg_net.services.load_setup`, which
    knows the service types; this layer does not."""
    path = Path(path)
    data = load_yaml(path)
    if not isinstance(data, dict):
        raise ConfigError("expected a mapping with rig, session and services", file=str(path))
    return build(SetupConfig, {**data, "source": str(path)}, file=str(path))


def service_params(path: str | Path, kind: str, params_cls: type) -> Any:
    """The params of the first service of ``kind`` in the setup at ``path`` (the defaults,
    ``params_cls()``, if it has none), checked like ``launch`` checks them."""
    setup = read_setup(path)
    for name, entry in setup.services.items():
        if entry.kind == kind:
            return build(params_cls, entry.params, file=str(path), key=f"services.{name}.params")
    return params_cls()
