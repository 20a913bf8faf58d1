"""Zenoh services: each wraps a device or a model and speaks the bus contract.

:func:`resolve_service` turns a config entry into the service class with validated
params (and its driver with validated device params); :func:`run_service` runs one
in this process until SIGINT/SIGTERM or a duration.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from dataclasses import dataclass
from typing import Any

from lbg_net.bus.config import ServiceEntry, SessionConfig, SetupConfig, build, read_setup
from lbg_net.errors import ConfigError
from lbg_net.bus import catalog
from lbg_net.bus.registry import DRIVERS, SERVICES
from lbg_net.bus.runtime import LAUNCHER_PID_ENV
from lbg_net.bus.transport import Bus


@dataclass(frozen=True)
class ResolvedService:
    cls: type
    params: Any
    driver_cls: type | None
    device_params: Any

    def open_device(self):
        if self.driver_cls is None:
            return None
        return self.driver_cls(self.device_params)


def resolve_service(entry: ServiceEntry, *, file: str | None = None, key: str = "") -> ResolvedService:
    cls = SERVICES.load(entry.kind, file=file, key=f"{key}.kind")
    params = build(cls.Params, entry.params, file=file, key=f"{key}.params")
    driver_cls = device_params = None
    role = catalog.spec(entry.kind).role
    if role is not None:
        if entry.driver is None:
            raise ConfigError(f"a {entry.kind} service needs a driver (known: {', '.join(DRIVERS[role].names())})",
                              file=file, key=f"{key}.driver")
        driver_cls = DRIVERS[role].load(entry.driver, file=file, key=f"{key}.driver")
        device_params = build(driver_cls.Params, entry.device, file=file, key=f"{key}.device")
        try:
            cls.check_device(params, driver_cls, device_params)   # e.g. a torque ceiling above the device's
        except ValueError as exc:
            raise ConfigError(str(exc), file=file, key=f"{key}.params") from None
    elif entry.driver is not None or entry.device:
        raise ConfigError(f"a {entry.kind} service has no device", file=file, key=f"{key}.driver")
    return ResolvedService(cls, params, driver_cls, device_params)


def load_setup(path: str | Path) -> SetupConfig:
    """Load and validate a setup YAML: every service kind, driver, params and device
    mapping is checked now, so a typo stops ``launch`` before any process starts."""
    setup = read_setup(path)
    for name, entry in setup.services.items():
        resolve_service(entry, file=str(path), key=f"services.{name}")
    return setup


def run_service(name: str, entry: ServiceEntry, rig: str, session: SessionConfig, *,
                duration_s: float | None = None, file: str | None = None, signals: bool = True,
                freeze_heap: bool = True) -> int:
    """Run one service in this process; returns its exit code (0 clean, 1 fault).
    ``freeze_heap``: the process lives for this service (:attr:`Service.freeze_heap`)."""
    resolved = resolve_service(entry, file=file, key=f"services.{name}")
    bus = Bus.open(session, rig)
    try:
        device = resolved.open_device()
    except Exception:
        bus.close()
        raise
    service = resolved.cls(name, rig, resolved.params, bus, device)
    service.freeze_heap = freeze_heap
    if signals:
        service.install_signal_handlers()
    launcher_pid = os.environ.get(LAUNCHER_PID_ENV)
    if launcher_pid:
        service.stop_when_orphaned(int(launcher_pid))
    logging.getLogger(f"lbg_net.{name}").info("running (%s)", entry.kind)
    service.run(duration_s)
    return 1 if service.fault_detail and getattr(service, "exit_on_fault", False) else 0
