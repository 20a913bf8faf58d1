"""A rig PKI for e-stop tests (rig ``test``): the authorised experimenter, an operator
(a valid leaf of the rig CA that may not release), and an experimenter of another CA."""

from __future__ import annotations

import time

import pytest

from lbg_net.bus.transport import Bus
from lbg_net.security.certs import init_dev_pki
from lbg_net.testing import connector_config, listener_config

RIG = "test"


@pytest.fixture(scope="session")
def pki(tmp_path_factory):
    root = tmp_path_factory.mktemp("estop_pki")
    rig = init_dev_pki(root / "rig", leaves={"experimenter": f"experimenter.{RIG}", "operator": f"operator.{RIG}"})
    rogue = init_dev_pki(root / "rogue", leaves={"experimenter": f"experimenter.{RIG}"})
    return {"ca": root / "rig" / "ca.crt", "dir": root / "rig", **rig, "rogue": rogue["experimenter"]}


@pytest.fixture
def buses():
    """(device side, controller side) Buses of rig ``test`` joined over loopback."""
    cfg, endpoint = listener_config()
    a = Bus.open(cfg, RIG)
    b = Bus.open(connector_config(endpoint), RIG)
    time.sleep(0.3)
    yield a, b, endpoint
    b.close()
    a.close()
