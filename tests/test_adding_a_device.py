"""The worked example of docs/adding_a_device.md runs as written: the driver module from
the doc, registered by name, resolved from a setup entry and probed like any driver."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

from lbg_net.bus.config import ServiceEntry
from lbg_net.bus.registry import DRIVERS
from lbg_net.devices.wheel.base import probe_device
from lbg_net.errors import ConfigError
from lbg_net.services import resolve_service

DOC = Path(__file__).resolve().parents[1] / "docs" / "adding_a_device.md"


@pytest.fixture
def held_driver(tmp_path, monkeypatch):
    code = re.search(r"```python\n(.*?)```", DOC.read_text(), re.S).group(1)
    (tmp_path / "held_example.py").write_text(code)
    monkeypatch.syspath_prepend(str(tmp_path))
    DRIVERS["wheel"].register("held", "held_example:HeldWheelPedal")
    yield
    DRIVERS["wheel"]._entries.pop("held", None)
    sys.modules.pop("held_example", None)


def test_the_documented_driver_resolves_probes_and_is_clamped(held_driver):
    entry = ServiceEntry(kind="wheel", driver="held", device={"steer_rad": 0.3, "torque_max_nm": 1.5})
    resolved = resolve_service(entry, file="setup.yaml", key="services.wheel")
    dev = resolved.open_device()
    assert dev.read().steer_rad == 0.3
    assert dev.write_torque(5.0, float("nan")) == (1.5, 0.0)  # clamped at the device by the base class
    assert dev.sent[-1] == (1.5, 0.0)
    report = probe_device(dev, samples=3, period_s=0.0)
    assert "HeldWheelPedal: 3 samples" in report and "steer +0.3000 rad" in report


def test_its_params_are_checked_at_load(held_driver):
    with pytest.raises(ConfigError, match="torque_max_nm"):
        resolve_service(ServiceEntry(kind="wheel", driver="held", device={"torque_max_nm": -1.0}),
                        file="setup.yaml", key="services.wheel")
