"""Live parameters over real Zenoh on loopback: get the running values, switch the wheel
guidance mode on a running service (and see the published commands change), refusals
with the YAML loader's own message, non-live fields, the recorded ParamChange, the CLI."""

from __future__ import annotations

import json
import threading
import time

import pytest
import yaml

from lbg_net.bus import messages as m
from lbg_net.bus.config import to_plain
from lbg_net.bus.params import ParamClient, ParamRefused, ParamTimeout
from lbg_net.cli import main
from lbg_net.errors import ConfigError
from lbg_net.guidance.wheel import ConstantAxis, WheelGuidanceConfig
from lbg_net.services import load_setup
from lbg_net.services.wheel_guidance import WheelGuidanceParams, WheelGuidanceService
from lbg_net.testing import LoopbackHub, wait_for

RIG = "rig1"
STIFFNESS = 3.0


@pytest.fixture
def rig():
    r = LoopbackHub(RIG)
    yield r
    r.close()


class Running:
    """A wheel guidance service ('guidance') running in a thread, and what it publishes."""

    def __init__(self, rig: LoopbackHub, mode: str = "none"):
        self.rig = rig
        wheel = WheelGuidanceConfig(steer=ConstantAxis(stiffness=STIFFNESS, damping=0.1))
        self.params = WheelGuidanceParams(mode=mode, rate_hz=50.0, wheel=wheel)
        self.svc = WheelGuidanceService("guidance", RIG, self.params, rig.bus())
        self.observer = rig.bus()
        self.steer: list[tuple[float, m.ImpedanceCommand]] = []
        self.changes: list[m.ParamChange] = []
        self.observer.subscriber(m.IMPEDANCE_STEER, lambda c: self.steer.append((time.monotonic(), c)))
        self.observer.subscriber(m.param_topic("guidance"), self.changes.append)
        self.thread = threading.Thread(target=self.svc.run, daemon=True)
        self.thread.start()
        self.client = ParamClient(self.observer, RIG, source="test")
        assert wait_for(lambda: len(self.steer) > 3, timeout=10)
        assert wait_for(self._answers, timeout=10)

    def _answers(self) -> bool:
        try:
            return self.client.get("guidance", "mode") is not None
        except ParamTimeout:
            return False

    def stop(self) -> None:
        self.svc.request_stop()
        self.thread.join(10)
        assert not self.thread.is_alive()


@pytest.fixture
def running(rig):
    r = Running(rig)
    yield r
    r.stop()


def test_get_returns_the_running_values(running):
    c = running.client
    assert c.get("guidance") == to_plain(running.params)
    assert c.get("guidance", "mode") == "none"
    assert c.get("guidance", "wheel.steer.stiffness") == STIFFNESS
    assert c.get("guidance", "wheel/steer") == {"stiffness": STIFFNESS, "damping": 0.1, "setpoint_rad": 0.0}
    with pytest.raises(ParamRefused, match=r"services\.guidance\.params\.wheel\.nope: unknown key \(known: .*"
                                           r"steer_torque_limit_nm"):
        c.get("guidance", "wheel.nope")


def test_a_mode_switch_changes_the_published_commands(running):
    """none <-> constant a few times: each set answers with the applied mode, every change
    is announced, and every steering command stamped from a change's announcement until
    the next set was sent carries that change's stiffness (a set is applied between
    cycles, then announced). How soon (the 50 ms target) is measured by
    bench/bench_param_switch.py."""
    windows = []  # (stiffness, announced at, next set sent at)
    for i in range(8):
        mode, want = ("constant", STIFFNESS) if i % 2 == 0 else ("none", 0.0)
        t0 = time.monotonic()
        if windows:
            windows[-1] = (*windows[-1][:2], t0)
        assert running.client.set("guidance", "mode", mode) == mode
        assert running.svc.params.mode == mode and running.svc.law.cfg.mode == mode
        assert wait_for(lambda i=i: len(running.changes) > i, timeout=30), running.changes
        announced = running.changes[i].stamp_s
        assert wait_for(lambda: any(c.stamp_s >= announced for _, c in list(running.steer)), timeout=30)
        windows.append((want, announced, float("inf")))
    assert [json.loads(ch.value_json) for ch in running.changes] == ["constant", "none"] * 4
    assert running.changes[0].previous_json == '"none"' and running.changes[0].source == "test"
    assert running.changes[0].service == "guidance" and running.changes[0].path == "mode"
    commands = [c for _, c in list(running.steer)]
    for want, start, end in windows:
        between = [c.stiffness for c in commands if start <= c.stamp_s < end]
        assert between and set(between) == {want}, (want, between)


def test_gains_and_limits_change_live(running):
    c = running.client
    c.set("guidance", "mode", "constant")
    t0 = time.monotonic()
    assert c.set("guidance", "wheel.steer", {"stiffness": 7.5, "damping": 0.2}) == {
        "stiffness": 7.5, "damping": 0.2, "setpoint_rad": 0.0}
    assert c.set("guidance", "wheel.steer_torque_limit_nm", 0.5) == 0.5
    assert wait_for(lambda: any(t >= t0 and cmd.stiffness == 7.5 and cmd.force_limit == 0.5
                                for t, cmd in running.steer), timeout=5)


def _yaml_error(tmp_path, params: dict) -> str:
    path = tmp_path / "setup.yaml"
    path.write_text(yaml.safe_dump({"rig": RIG, "services": {"guidance": {"kind": "wheel_guidance",
                                                                         "params": params}}}))
    with pytest.raises(ConfigError) as info:
        load_setup(path)
    return str(info.value).removeprefix(f"{path}: ")


@pytest.mark.parametrize("path,value,yaml_params", [
    ("wheel.steer_torque_limit_nm", -1.0, {"wheel": {"steer_torque_limit_nm": -1.0}}),   # out of range
    ("wheel.steer.stiffness", 2e5, {"wheel": {"steer": {"stiffness": 2e5}}}),             # out of range
    ("wheel.steer_torque_limit", 1.0, {"wheel": {"steer_torque_limit": 1.0}}),            # unknown key
    ("mode", "sgvic", {"mode": "sgvic"}),                                                # not a mode
    ("stale_s", "soon", {"stale_s": "soon"}),                                            # wrong type
    ("wheel.steer", 3.0, {"wheel": {"steer": 3.0}}),                                     # wrong shape
])
def test_a_bad_value_is_refused_with_the_loaders_message_and_changes_nothing(running, tmp_path, path, value,
                                                                           yaml_params):
    before = running.client.get("guidance")
    with pytest.raises(ParamRefused) as info:
        running.client.set("guidance", path, value)
    assert str(info.value) == _yaml_error(tmp_path, yaml_params)
    assert str(info.value).startswith("services.guidance.params.")
    assert running.client.get("guidance") == before and running.svc.params == running.params
    assert running.changes == []
    assert running.svc.bus.rejects.snapshot()["@param/guidance:refused"] == 1  # counted in its health


@pytest.mark.parametrize("path,value", [("rate_hz", 10.0), ("trigger", "state"), ("wheel.mode", "sg_vic")])
def test_a_field_that_is_not_live_is_refused(running, path, value):
    with pytest.raises(ParamRefused, match=rf"services\.guidance\.params\.{path}: not live-changeable "
                                           r"\(live: mode, stale_s, wheel\.valid_for_s"):
        running.client.set("guidance", path, value)
    assert running.svc.params == running.params and running.svc.loop.period == pytest.approx(0.02)


def test_a_service_that_does_not_run_is_a_clear_timeout(rig):
    client = ParamClient(rig.bus(), RIG, timeout_s=0.3)
    with pytest.raises(ParamTimeout, match=r"no answer to the set of lbg/rig1/@param/nobody/mode within 0.3 s"):
        client.set("nobody", "mode", "none")


def test_the_recorder_records_the_change(rig, tmp_path):
    from lbg_net.record.reader import RecordingReader
    from lbg_net.services.recorder import RecorderParams, RecorderService

    path = tmp_path / "s.mcap"
    rec = RecorderService("recorder", RIG, RecorderParams(path=path), rig.bus())
    rec_thread = threading.Thread(target=rec.run, daemon=True)
    rec_thread.start()
    assert wait_for(lambda: hasattr(rec, "recorder"), timeout=10)
    r = Running(rig)
    try:
        written = rec.recorder.stats().written
        assert wait_for(lambda: rec.recorder.stats().written > written + 20, timeout=10)  # it hears the service
        r.client.set("guidance", "mode", "constant")
        assert wait_for(lambda: len(r.changes) == 1, timeout=5)
        time.sleep(0.3)
    finally:
        r.stop()
        rec.request_stop()
        rec_thread.join(10)
    changes = [m.decode(msg.data, m.ParamChange) for msg in RecordingReader(path).messages()
               if msg.channel.topic == "lbg/rig1/guidance/param"]
    assert [(c.service, c.path, c.value_json, c.previous_json, c.source) for c in changes] == [
        ("guidance", "mode", '"constant"', '"none"', "test")]


def test_cli_param_get_and_set(running, rig, capsys):
    bus = ["--connect", rig.endpoint, "--rig", RIG]
    assert main(["param", "get", "guidance", "wheel.steer", *bus]) == 0
    assert json.loads(capsys.readouterr().out) == {"stiffness": STIFFNESS, "damping": 0.1, "setpoint_rad": 0.0}
    assert main(["param", "set", "guidance", "mode", "constant", *bus]) == 0
    assert "constant" in capsys.readouterr().out and running.svc.params.mode == "constant"
    assert main(["param", "set", "guidance", "wheel.steer", "{stiffness: 5.0}", *bus]) == 0
    capsys.readouterr()
    assert running.svc.params.wheel.steer == ConstantAxis(stiffness=5.0)
    assert main(["param", "set", "guidance", "wheel.steer_torque_limit_nm", "-3", *bus]) == 2
    err = capsys.readouterr().err
    assert "lbg-net param: services.guidance.params.wheel: steer_torque_limit_nm must be in [0, 100] (got -3.0)" in err
    assert running.svc.params.wheel.steer_torque_limit_nm == 2.0
    assert main(["param", "set", "guidance", "stale_s", "-1", *bus]) == 2   # every numeric param has a range
    assert "lbg-net param: services.guidance.params: stale_s must be in (0, 60] (got -1.0)" in capsys.readouterr().err
    assert running.svc.params.stale_s == 0.1
