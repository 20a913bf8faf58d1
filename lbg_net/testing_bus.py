"""Loopback Zenoh sessions for tests and benchmarks: peer mode, multicast off,
a listener on a free 127.0.0.1 port and sessions that connect to it."""

from __future__ import annotations

from lbg_net.config import SessionConfig
from lbg_net.launch import free_port


def listener_config() -> tuple[SessionConfig, str]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    return SessionConfig(mode="peer", listen=(endpoint,)), endpoint


def connector_config(endpoint: str) -> SessionConfig:
    return SessionConfig(mode="peer", listen=("tcp/127.0.0.1:0",), connect=(endpoint,))


def wait_for(pred, timeout: float = 5.0, period: float = 0.01) -> bool:
    """Poll ``pred`` until it is true or ``timeout`` passes; returns its last value."""
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(period)
    return bool(pred())
