"""Session configs of the security profiles (as in configs/security/), built in code
for tests, benchmarks and scripts that make their own PKI.

Profiles: ``tls`` (server authentication), ``mtls`` (mutual TLS), ``usrpwd``
(TLS + user/password), ``mtls_acl`` and ``usrpwd_acl`` (the same + the rig's
access-control policy, :func:`lbg_net.security.acl.dev_spec`)."""

from __future__ import annotations

from pathlib import Path

from lbg_net.bus.config import AuthConfig, SessionConfig, TlsConfig
from lbg_net.security.acl import build_acl, dev_spec
from lbg_net.bus.messages import DRIVE, DriveCommand, encode
from lbg_net.bus.transport import zenoh_config

PROFILES = ("tls", "mtls", "usrpwd", "mtls_acl", "usrpwd_acl")

#: development users (as in configs/security/users.txt)
DEV_USERS = {f"{role}-rig1": f"dev-{role}-pw" for role in ("operator", "compute", "robot", "monitor",
                                                            "experimenter")}


def write_users(path: Path, users: dict[str, str] = DEV_USERS) -> Path:
    path.write_text("".join(f"{u}:{p}\n" for u, p in users.items()))
    return path


def router_session(profile: str, pki: Path, endpoint: str, *, users_file: Path | None = None,
                   lease_ms: int = 500, rig: str = "rig1") -> SessionConfig:
    if profile not in PROFILES:
        raise ValueError(f"unknown profile {profile!r} (known: {', '.join(PROFILES)})")
    mutual = profile.startswith("mtls")
    tls = TlsConfig(root_ca=pki / "ca.crt", cert=pki / "router.crt", key=pki / "router.key", mutual=mutual)
    auth = None
    if profile.startswith("usrpwd"):
        auth = AuthConfig(dictionary_file=users_file or write_users(pki / "users.txt"))
    overrides = {}
    if profile.endswith("_acl"):
        overrides["access_control"] = build_acl(dev_spec(rig, certificates=mutual, users=not mutual))
    return SessionConfig(mode="router", listen=(endpoint,), gossip=False, tls=tls, auth=auth,
                         lease_ms=lease_ms, overrides=overrides)


def client_session(profile: str, pki: Path, endpoint: str, identity: str | None = None, *,
                   ca: Path | None = None, user: str | None = None, password: str | None = None,
                   lease_ms: int = 500, wait_for_router: bool = True) -> SessionConfig:
    """A client of a ``profile`` router. ``identity`` is a leaf stem in ``pki`` (mutual
    TLS); ``ca`` overrides the CA the client trusts; ``user``/``password`` log in.
    ``wait_for_router=False`` returns at once even if the router refuses us (attack tests)."""
    mutual = profile.startswith("mtls")
    cert = key = None
    if mutual and identity is not None:
        cert, key = pki / f"{identity}.crt", pki / f"{identity}.key"
    tls = TlsConfig(root_ca=ca or pki / "ca.crt", cert=cert, key=key, mutual=mutual and cert is not None)
    auth = AuthConfig(user=user, password=password) if user is not None else None
    # a client cannot open without a router; a peer opens at once and keeps retrying the
    # connection in the background, publishing into the void meanwhile (an attacker's view)
    return SessionConfig(mode="client" if wait_for_router else "peer", listen=(), connect=(endpoint,),
                         multicast=False, gossip=wait_for_router, tls=tls, auth=auth, lease_ms=lease_ms)


def try_drive_commands(receiver, sender_cfg: SessionConfig, n: int, *, rig: str = "rig1",
                       settle_s: float = 3.0, drain_s: float = 0.3) -> tuple[int, bool]:
    """Open a session with ``sender_cfg``, publish ``n`` valid drive commands on the
    rig's drive key, return (how many ``receiver`` got, whether the sender ever had a
    router). ``receiver`` is a :class:`DeliveryCounter` already subscribed.

    Publishing starts once the publisher sees a matching subscriber, or after ``settle_s``
    (a loaded machine can take a second for the TLS handshake and the route); a sender the
    router refuses never sees one and so waits the whole ``settle_s``."""
    import time

    import zenoh


    session = zenoh.open(zenoh_config(sender_cfg))
    try:
        pub = session.declare_publisher(DRIVE.key(rig), congestion_control=zenoh.CongestionControl.BLOCK)
        deadline = time.monotonic() + settle_s
        while not pub.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.02)
        time.sleep(0.05)  # the route to every matching subscriber, not just the first
        connected = bool(session.info.routers_zid())
        before = receiver.count
        for i in range(n):
            pub.put(encode(DriveCommand(seq=i, stamp_s=time.monotonic(), linear_m_s=0.3, angular_rad_s=0.0)))
            connected = connected or (i % 100 == 0 and bool(session.info.routers_zid()))
        time.sleep(drain_s)
        return receiver.count - before, connected
    finally:
        session.close()


class DeliveryCounter:
    """Counts drive commands arriving at a session (the robot's view of the bus)."""

    def __init__(self, session_cfg: SessionConfig, rig: str = "rig1"):
        import zenoh


        self.count = 0
        self.session = zenoh.open(zenoh_config(session_cfg))
        self._sub = self.session.declare_subscriber(DRIVE.key(rig), self._on)

    def _on(self, _sample) -> None:
        self.count += 1

    def close(self) -> None:
        self._sub.undeclare()
        self.session.close()
