import time

import pytest

from lbg_net.testing_bus import connector_config, listener_config
from lbg_net.transport import Bus


@pytest.fixture
def bus_pair():
    """Two Buses on rig 'test' joined over loopback (peer mode, no multicast)."""
    cfg, endpoint = listener_config()
    a = Bus.open(cfg, "test")
    b = Bus.open(connector_config(endpoint), "test")
    time.sleep(0.3)
    yield a, b, endpoint
    b.close()
    a.close()


def wait_for(pred, timeout=5.0, period=0.01):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(period)
    return pred()
