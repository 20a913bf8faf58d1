"""A Zenoh router run from Python (``lbg-net router CONFIG``)."""

from __future__ import annotations

import dataclasses
import logging
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from lbg_net.bus.config import SessionConfig, build, load_yaml
from lbg_net.errors import ConfigError
from lbg_net.bus.transport import zenoh_config

log = logging.getLogger("lbg_net.router")


@dataclass(frozen=True)
class RouterFile:
    """A router YAML: its ``session`` (mode is forced to router)."""

    session: SessionConfig


def load_router_config(path: str | Path) -> SessionConfig:
    data = load_yaml(path)
    if not isinstance(data, dict):
        raise ConfigError("expected a mapping with a `session:` key", file=str(path))
    rf = build(RouterFile, data, file=str(path))
    return dataclasses.replace(rf.session, mode="router")


def open_router(cfg: SessionConfig, *, source: str | None = None):
    """Open a router session; security files are checked first (errors name them)."""
    import zenoh


    try:
        zc = zenoh_config(cfg)
    except ConfigError as exc:
        raise ConfigError(exc.reason, file=exc.file or source, key=exc.key) from None
    try:
        return zenoh.open(zc)
    except zenoh.ZError as exc:
        raise ConfigError(f"zenoh could not open the router: {exc}", file=source, key="session.listen") from None


def run_router(path: str | Path, *, duration_s: float | None = None) -> int:
    cfg = load_router_config(path)
    session = open_router(cfg, source=str(path))
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    # the line tests and scripts wait for
    print(f"lbg-net router: listening on {', '.join(cfg.listen)} (zid {session.zid()})", flush=True)
    until = time.monotonic() + duration_s if duration_s else None
    try:
        while not stop.is_set():
            stop.wait(0.2 if until is None else max(0.0, min(0.2, until - time.monotonic())))
            if until is not None and time.monotonic() >= until:
                break
    finally:
        session.close()
    log.info("router stopped")
    return 0
