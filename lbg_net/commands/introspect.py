"""What ``lbg-net list``, ``echo``, ``hz`` and ``status`` share: joining a running setup's
bus (``--connect``, else the launcher's hub from the environment or its runtime file),
the rig, and resolving a key the user typed against the catalog."""

from __future__ import annotations

import json
import time

from lbg_net.errors import ConfigError

CONNECT_HELP = ("Zenoh endpoint of the setup's hub or router (default: the running launcher's hub, found "
                "through its runtime file)")


def add_bus_options(p) -> None:
    p.add_argument("--connect", nargs="+", default=None, metavar="ENDPOINT", help=CONNECT_HELP)
    p.add_argument("--rig", default=None, help="rig name (default: the running launcher's, or the only rig seen)")


def find_bus(connect: list[str] | None, rig: str | None) -> tuple[tuple[str, ...], str | None, str]:
    """(endpoints, rig or None, where they came from); ConfigError when there is nothing to join."""
    from lbg_net.bus.discovery import running_hubs, runtime_dir
    from lbg_net.bus.transport import hub_endpoints

    if connect:
        return tuple(connect), rig, f"--connect {' '.join(connect)}"
    if hub_endpoints():
        return hub_endpoints(), rig, f"LBG_ZENOH_HUB {','.join(hub_endpoints())}"
    hubs = [h for h in running_hubs() if rig is None or h.rig == rig]
    if not hubs:
        what = f" for rig {rig!r}" if rig else ""
        raise ConfigError(f"nothing is running{what}: no launcher hub in {runtime_dir()}; start a setup with "
                          "`lbg-net launch SETUP.yaml`, or give --connect ENDPOINT")
    if len(hubs) > 1:
        listing = "; ".join(f"rig {h.rig} at {h.endpoint} (pid {h.pid}, {h.config})" for h in hubs)
        raise ConfigError(f"several setups are running: {listing}; choose one with --rig or --connect")
    return (hubs[0].endpoint,), hubs[0].rig, f"hub {hubs[0].endpoint} of launcher pid {hubs[0].pid}, {hubs[0].config}"


def open_tool_session(endpoints: tuple[str, ...], tls=None):
    """A zenoh client of ``endpoints`` (the hub routes everything to it; ``tls``: a
    :class:`~lbg_net.bus.config.TlsConfig` for a secured router); raises ConfigError
    if none answers within 3 s."""
    import zenoh

    from lbg_net.bus.config import SessionConfig
    from lbg_net.bus.transport import zenoh_config
    from lbg_net.record.session import wait_connected

    cfg = SessionConfig(mode="client", listen=(), connect=endpoints, multicast=False, tls=tls)
    zc = zenoh_config(cfg)
    zc.insert_json5("connect/timeout_ms", json.dumps({"client": 3000}))
    zc.insert_json5("connect/exit_on_failure", json.dumps({"client": True}))
    try:
        session = zenoh.open(zc)
    except zenoh.ZError as exc:
        raise ConfigError(f"cannot reach {', '.join(endpoints)}: {exc}; is the setup running?") from None
    if not wait_connected(session, timeout_s=3.0, settle_s=0.2):
        session.close()
        raise ConfigError(f"cannot reach {', '.join(endpoints)}; is the setup running?")
    return session


def rigs_alive(session, timeout_s: float = 1.0) -> list[str]:
    """Rigs with at least one live service (liveliness tokens ``lbg/<rig>/@alive/*``)."""
    rigs = set()
    for reply in session.liveliness().get("lbg/*/@alive/*", timeout=timeout_s):
        if reply.ok is not None:
            rigs.add(str(reply.ok.key_expr).split("/")[1])
    return sorted(rigs)


def resolve_rig(session, rig: str | None) -> str:
    if rig:
        return rig
    rigs = rigs_alive(session)
    if len(rigs) == 1:
        return rigs[0]
    if not rigs:
        raise ConfigError("no service is alive on this bus (no lbg/<rig>/@alive/* tokens); is the setup running?")
    raise ConfigError(f"several rigs on this bus ({', '.join(rigs)}): choose one with --rig")


def known_keys(rig: str) -> dict[str, type]:
    """Key -> message class of every topic of the catalog, and each service's health."""
    from lbg_net.bus import catalog
    from lbg_net.bus.messages import Health

    out = {}
    for s in catalog.SPECS:
        for t in s.publishes + s.subscribes:
            out[t.key(rig)] = t.message
        out[f"lbg/{rig}/{s.segment}/health"] = Health
    return out


def resolve_key(key: str, rig: str) -> tuple[str, type | None]:
    """(full key expression, its message class or None for a wildcard). ``key`` may be
    relative to ``lbg/<rig>/`` (``wheel/state``). ConfigError for a key no service publishes."""
    full = key if key.startswith("lbg/") else f"lbg/{rig}/{key.lstrip('/')}"
    known = known_keys(rig)
    if any(ch in full for ch in "*$"):
        import zenoh

        expr = zenoh.KeyExpr(full)
        if not any(expr.intersects(zenoh.KeyExpr(k)) for k in known):
            raise ConfigError(f"{key!r} matches no known key (known: {', '.join(sorted(known))})")
        return full, None
    if full not in known:
        hint = [k for k in known if k.endswith("/" + key.rsplit("/", 1)[-1])]
        raise ConfigError(f"unknown key {full!r}" + (f" (did you mean {', '.join(sorted(hint))}?)" if hint else
                                                     f" (known: {', '.join(sorted(known))})"))
    return full, known[full]


def join(args) -> tuple[object, str, str]:
    """(zenoh session, rig, where the bus came from) for a tool's ``args``."""
    endpoints, rig, source = find_bus(args.connect, args.rig)
    session = open_tool_session(endpoints)
    try:
        return session, resolve_rig(session, rig), source
    except ConfigError:
        session.close()
        raise


def drain(channel, into: list) -> int:
    """Move what waits in a zenoh FIFO channel into ``into``; returns how many."""
    n = 0
    while True:
        s = channel.try_recv()
        if s is None:
            return n
        into.append((time.monotonic(), s))
        n += 1
