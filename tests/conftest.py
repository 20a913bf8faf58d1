import time

import pytest

from lbg_net.testing import connector_config, listener_config, wait_for  # noqa: F401
from lbg_net.bus.transport import Bus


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
