"""What ``lbg-net list``, ``echo``, ``hz``, ``status``, ``param`` and ``estop`` share: joining a
running setup's bus (``--connect``, else the launcher's hub from the environment or its
runtime file), as an identity of the rig on a secured router (``--pki``, ``--identity``,
``--user``: :func:`add_identity_options`), the rig, and resolving a key the user typed
against the catalog."""

from __future__ import annotations

import json
import time

from lbg_net.errors import ConfigError

CONNECT_HELP = ("Zenoh endpoint of the setup's hub or router (default: the running launcher's hub, found "
                "through its runtime file)")


def add_bus_options(p) -> None:
    p.add_argument("--connect", nargs="+", default=None, metavar="ENDPOINT", help=CONNECT_HELP)
    p.add_argument("--rig", default=None, help="rig name (default: the running launcher's, or the only rig seen)")


#: where a tool reads ``--user``'s password when no ``--password-file`` is given
PASSWORD_ENV = "LBG_ZENOH_PASSWORD"


def add_identity_options(p, *, identity_default: str | None = None,
                         identity_help: str = "this tool's leaf in --pki (mutual TLS)") -> None:
    """``--pki``, ``--identity``, ``--user``, ``--password-file``: who a tool is on a secured
    router (``--connect tls/...``; docs/security.md). Read by :func:`tool_security`."""
    p.add_argument("--pki", default=None, metavar="DIR",
                   help="the rig PKI folder: its ca.crt verifies a tls/ router, --identity's leaf is in it")
    p.add_argument("--identity", default=identity_default, metavar="NAME",
                   help=f"{identity_help}: a file stem (experimenter: experimenter.crt/.key) or a "
                        "certificate's common name (experimenter.rig1)")
    p.add_argument("--user", default=None, help="user name on a user/password router (e.g. experimenter-rig1)")
    p.add_argument("--password-file", default=None, metavar="FILE",
                   help=f"file holding --user's password (default: the {PASSWORD_ENV} environment variable)")


def identity_files(pki, identity: str):
    """(certificate, key) of ``identity`` in the PKI folder ``pki``: ``<identity>.crt`` /
    ``.key``, else the leaf whose certificate's common name is ``identity``; ConfigError
    naming what was looked for otherwise."""
    from pathlib import Path

    pki = Path(pki)
    if (pki / f"{identity}.crt").is_file():
        return pki / f"{identity}.crt", pki / f"{identity}.key"
    if not pki.is_dir():
        raise ConfigError(f"--pki {pki}: no such folder")
    from lbg_net.security.certs import common_name

    leaves = sorted(c for c in pki.glob("*.crt") if c.stem != "ca")
    for cert in leaves:
        if common_name(cert) == identity:
            return cert, cert.with_suffix(".key")
    have = ", ".join(f"{c.stem} ({common_name(c)})" for c in leaves) or "none"
    raise ConfigError(f"--identity {identity!r}: neither {pki / (identity + '.crt')} nor a certificate with that "
                      f"common name in {pki} (leaves: {have})")


def tool_security(args, endpoints: tuple[str, ...]):
    """(TlsConfig or None, AuthConfig or None) from a tool's :func:`add_identity_options`:
    TLS with ``--pki``'s CA when an endpoint is ``tls/`` (mutual with ``--identity``'s
    leaf), user/password with ``--user``. ConfigError for what cannot work (a tls/ endpoint
    without --pki, --user without a password)."""
    from pathlib import Path

    from lbg_net.bus.config import AuthConfig, TlsConfig

    pki, identity, user = (getattr(args, a, None) for a in ("pki", "identity", "user"))
    tls = None
    if any(e.startswith("tls/") for e in endpoints):
        if pki is None:
            raise ConfigError(f"{', '.join(endpoints)}: a TLS endpoint needs --pki DIR (the rig PKI, with the "
                              "ca.crt that verifies the router)")
        cert, key = identity_files(pki, identity) if identity else (None, None)
        tls = TlsConfig(root_ca=Path(pki) / "ca.crt", cert=cert, key=key, mutual=cert is not None)
    auth = AuthConfig(user=user, password=_password(args)) if user else None
    return tls, auth


def _password(args) -> str:
    import os
    from pathlib import Path

    path = getattr(args, "password_file", None)
    if path is not None:
        try:
            return Path(path).read_text().strip()
        except OSError as exc:
            raise ConfigError(f"--password-file {path}: {exc.strerror}") from None
    if os.environ.get(PASSWORD_ENV):
        return os.environ[PASSWORD_ENV]
    raise ConfigError(f"--user {args.user} needs a password: --password-file FILE or {PASSWORD_ENV}")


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


def open_tool_session(endpoints: tuple[str, ...], tls=None, auth=None):
    """A zenoh client of ``endpoints`` (the hub routes everything to it; ``tls``, ``auth``:
    a :class:`~lbg_net.bus.config.TlsConfig` / ``AuthConfig`` for a secured router); raises
    ConfigError if none answers within 3 s (a secured router also refuses an identity it
    does not accept this way)."""
    import zenoh

    from lbg_net.bus.config import SessionConfig
    from lbg_net.bus.transport import zenoh_config
    from lbg_net.record.session import wait_connected

    cfg = SessionConfig(mode="client", listen=(), connect=endpoints, multicast=False, tls=tls, auth=auth)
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
    """Key -> message class of every topic of the catalog, and each service's health and
    live parameter changes."""
    from lbg_net.bus import catalog
    from lbg_net.bus.messages import health_topic, param_topic

    out = {}
    for s in catalog.SPECS:
        for t in (*s.publishes, *s.subscribes, health_topic(s.segment), param_topic(s.segment)):
            out[t.key(rig)] = t.message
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
    """(zenoh session, rig, where the bus came from) for a tool's ``args`` (its identity
    options too, if it has them)."""
    endpoints, rig, source = find_bus(args.connect, args.rig)
    session = open_tool_session(endpoints, *tool_security(args, endpoints))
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
