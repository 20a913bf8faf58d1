"""Loopback Zenoh and .rrd read-back helpers for the viewer tests (fixtures only)."""

from __future__ import annotations

import socket

import pytest

from lbg_net.bus.config import SessionConfig
from lbg_net.bus.transport import Bus, open_session


@pytest.fixture
def loopback_bus():
    """``make()`` -> a Bus on a private loopback bus (first call listens)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    hub = open_session(SessionConfig(listen=(endpoint,), connect=()))
    buses = []

    def make(rig: str = "rig1") -> Bus:
        b = Bus(open_session(SessionConfig(listen=("tcp/127.0.0.1:0",), connect=(endpoint,))), rig)
        buses.append(b)
        return b

    yield make
    for b in buses:
        try:
            b.close()
        except Exception:  # noqa: BLE001 - the service closed its own bus
            pass
    hub.close()


def _read_rrd(path):
    """entity path -> column name -> values, read back with Rerun's own reader."""
    import rerun.chunk as rc

    out: dict[str, dict[str, list]] = {}
    for chunk in rc.RrdReader(str(path)).stream().to_chunks():
        cols = chunk.to_record_batch().to_pydict()
        ent = out.setdefault(chunk.entity_path, {})
        for name, values in cols.items():
            ent.setdefault(name, []).extend(values)
    return out


@pytest.fixture
def read_rrd():
    return _read_rrd
