"""Which bus a command-line tool joins: a setup file's session (``--config``), an
explicit endpoint (``--connect``), or the launcher's hub from the environment."""

from __future__ import annotations

import dataclasses

from lbg_net.bus.config import SessionConfig, read_setup
from lbg_net.errors import ConfigError
from lbg_net.bus.transport import hub_endpoints


def session_config(
    config: str | None, connect: list[str] | None
) -> tuple[SessionConfig, str | None]:
    """(session config, rig or None). ``connect`` endpoints are added to the setup's
    own; with neither a setup nor an endpoint nor a hub there is no bus to join."""
    rig = None
    if config:
        setup = read_setup(config)
        cfg, rig = setup.session, setup.rig
    else:
        cfg = SessionConfig(mode="peer", listen=("tcp/127.0.0.1:0",), multicast=False)
    if connect:
        cfg = dataclasses.replace(cfg, connect=tuple(cfg.connect) + tuple(connect))
    if not config and not connect and not hub_endpoints():
        raise ConfigError(
            "no bus to join: give --config SETUP.yaml or --connect ENDPOINT "
            "(e.g. tcp/127.0.0.1:7447)"
        )
    return cfg, rig


def wait_connected(session, timeout_s: float = 5.0, settle_s: float = 0.3) -> bool:
    """Wait until ``session`` has a peer or router, then ``settle_s`` more so the
    other side's subscriptions are known (a put before that reaches no one)."""
    import time

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if list(session.info.peers_zid()) or list(session.info.routers_zid()):
            time.sleep(settle_s)
            return True
        time.sleep(0.02)
    return False
