"""`lbg-net probe DRIVER [--config YAML --service NAME]`: open one device driver, read a
few samples, say what was seen; exit 1 with what the error means when it fails.

DRIVER is a registered driver name (``can``, ``can_sim``, ``evdev``...) or
``ROLE/DRIVER`` when the name exists for several roles (``wheel/sim``). Device
settings come from a service of a setup file (``--config``/``--service``), else the
driver's defaults. A driver class may define ``probe(params) -> str``; otherwise the
device is opened, read once and closed.

Exit codes: 0 the device answered, 1 it did not (device error), 2 bad arguments/config.
"""

from __future__ import annotations

import errno
import sys
import time


def register(sub) -> None:
    p = sub.add_parser("probe", help="open a device driver, read a few samples, report what it saw")
    p.add_argument("driver", help="driver name (can, can_sim, evdev, ...) or ROLE/DRIVER (wheel/sim)")
    p.add_argument("--config", help="setup YAML to take the device settings from")
    p.add_argument("--service", help="the service in --config whose device to probe")
    p.set_defaults(func=main)


#: what an OS error from a device usually means, and what to try
ERRNO_MEANING = {
    errno.EACCES: "permission denied: add the user to the device's group or install the udev rule (docs/hardware.md)",
    errno.EPERM: "operation not permitted: see the permissions section of docs/hardware.md",
    errno.ENOENT: "no such device node: unplugged, or a different path",
    errno.ENODEV: "the device is gone or its driver is not loaded",
    errno.EBUSY: "busy: another program holds the device (grabbed, or an exclusive open)",
    errno.ENETDOWN: "the CAN interface is down: `sudo ip link set can0 type can bitrate 500000 up`",
    errno.ENOBUFS: "CAN transmit queue full: bus-off, no other node acknowledging, or a wrong bitrate",
}


def main(args) -> int:
    from lbg_net.errors import ConfigError, LbgError

    try:
        role, name, cls, params = resolve(args.driver, args.config, args.service)
    except ConfigError as exc:
        print(f"lbg-net probe: {exc}", file=sys.stderr)
        return 2
    except ImportError as exc:
        print(f"lbg-net probe: {args.driver}: driver module not available: {exc}", file=sys.stderr)
        return 2
    label = f"{role}/{name}"
    try:
        report = cls.probe(params) if hasattr(cls, "probe") else open_read_close(cls, params)
    except LbgError as exc:
        print(f"lbg-net probe: {label}: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        meaning = ERRNO_MEANING.get(exc.errno, "")
        print(f"lbg-net probe: {label}: {exc}" + (f" ({meaning})" if meaning else ""), file=sys.stderr)
        return 1
    print(f"{label}: OK")
    print(report)
    return 0


def resolve(driver: str, config: str | None, service: str | None):
    """(role, driver name, driver class, validated device params) for the command line."""
    from lbg_net.bus.config import build, read_setup
    from lbg_net.errors import ConfigError
    from lbg_net.bus import catalog
    from lbg_net.bus.registry import DRIVERS, SERVICES

    role, _, name = driver.rpartition("/")
    device: dict = {}
    file = key = None
    if config is not None:
        setup = read_setup(config)
        candidates = [service] if service else [
            n for n, e in setup.services.items() if e.driver == name]
        if not candidates or len(candidates) > 1 or candidates[0] not in setup.services:
            what = (f"no service {service!r}" if service else
                    f"no service uses driver {name!r}" if not candidates else
                    f"{len(candidates)} services use driver {name!r}: name one with --service")
            raise ConfigError(what, file=config)
        service = candidates[0]
        entry = setup.services[service]
        SERVICES.load(entry.kind, file=config, key=f"services.{service}.kind")
        service_role = catalog.spec(entry.kind).role
        if service_role is None:
            raise ConfigError(f"a {entry.kind} service has no device", file=config, key=f"services.{service}")
        if entry.driver != name or (role and role != service_role):
            raise ConfigError(f"uses driver {service_role}/{entry.driver}, not {driver}",
                              file=config, key=f"services.{service}.driver")
        role, device, file, key = service_role, entry.device, config, f"services.{service}.device"
    elif service is not None:
        raise ConfigError("--service needs --config")
    if not role:
        roles = [r for r, reg in DRIVERS.items() if name in reg.names()]
        if len(roles) != 1:
            everything = ", ".join(f"{r}/{n}" for r, reg in DRIVERS.items() for n in reg.names())
            what = "is ambiguous" if roles else "is not a driver"
            raise ConfigError(f"{name!r} {what}; say ROLE/DRIVER (known: {everything})")
        role = roles[0]
    if role not in DRIVERS:
        raise ConfigError(f"unknown device role {role!r} (known: {', '.join(DRIVERS)})")
    cls = DRIVERS[role].load(name)
    try:
        params = build(cls.Params, device, file=file, key=key or "device")
    except ConfigError as exc:
        if config is None:  # the defaults are not enough for this driver
            raise ConfigError(f"{exc.reason} (this driver needs settings: --config YAML --service NAME)",
                              key=exc.key) from None
        raise
    return role, name, cls, params


def open_read_close(cls, params) -> str:
    """Fallback probe: open, read once (``read()`` or ``poll(now)``), close."""
    dev = cls(params)
    if hasattr(dev, "open"):
        dev.open()
    try:
        if hasattr(dev, "read"):
            seen = dev.read()
        elif hasattr(dev, "poll"):
            seen = dev.poll(time.monotonic())
        else:
            seen = None
    finally:
        if hasattr(dev, "close"):
            dev.close()
    return f"{cls.__name__}: opened, read {seen!r}, closed"
