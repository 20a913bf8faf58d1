"""Live device output limits over real Zenoh on loopback (docs/parameters.md): the simulated
wheel's steer/pedal torque ceiling and the simulated stylus's force ceiling change on a
running device service (compiled and Python servo), what the device renders follows, a
value above the device's maximum is refused in the loader's words and changes nothing, the
energy tank is not live; and the device services publish their tank level (state, health)."""

from __future__ import annotations

import re
import threading
import time

import numpy as np
import pytest
import yaml

from lbg_net.bus import messages as m
from lbg_net.bus.params import ParamClient, ParamRefused, ParamTimeout
from lbg_net.bus.transport import Bus
from lbg_net.control.passivity import STYLUS_TANK, WHEEL_TANK, TankParams
from lbg_net.devices.phantom.sim import SimStylus
from lbg_net.devices.wheel.sim import SimWheelPedal
from lbg_net.errors import ConfigError
from lbg_net.services import load_setup
from lbg_net.services.phantom import PhantomParams, PhantomService
from lbg_net.services.wheel import WheelPedalParams, WheelPedalService
from lbg_net.testing import connector_config, wait_for

RIG = "test"


class Commander(threading.Thread):
    """Publishes an impedance command built by ``make(now)`` every 20 ms (a guidance service)."""

    def __init__(self, bus: Bus, topic, make):
        super().__init__(daemon=True)
        self.pub, self.make = bus.publisher(topic), make
        self.halt = threading.Event()

    def run(self) -> None:
        while not self.halt.wait(0.02):
            self.pub.put(self.make(time.monotonic()))

    def stop(self) -> None:
        self.halt.set()
        self.join(2)


def steer_beyond_the_stop(now: float) -> m.ImpedanceCommand:
    # a spring to 3 rad, past the 2.5 rad end stop: the torque saturates at the device's ceiling
    return m.ImpedanceCommand(seq=1, stamp_s=now, axis="steer", stiffness=30.0, damping=0.0, setpoint_rad=3.0,
                              setpoint_rate_rad_s=0.0, force_limit=100.0, valid_until_s=now + 0.1)


def stylus_beyond_the_workspace(now: float) -> m.StylusImpedanceCommand:
    # a path point past the workspace's +x wall (0.08 m): the force saturates at the ceiling
    return m.StylusImpedanceCommand(seq=1, stamp_s=now, stiffness=200.0, damping=0.0, force_limit=100.0,
                                    valid_until_s=now + 0.1, path_m=(0.2, 0.0, 0.0))


def _swing(now: float, amplitude: float) -> float:
    """A set-point that jumps between +-amplitude every 0.25 s: guidance that keeps injecting.

    The tank accounts a late servo cycle at one period, so under load a single step's
    injection is spread over fewer cycles and drains less; a target that keeps moving drains
    it at any loop rate (drain and refill both count per cycle)."""
    return amplitude if int(now / 0.25) % 2 == 0 else -amplitude


class Running:
    """A device service on its own bus in a thread, observed (states, health) and commanded."""

    def __init__(self, bus_pair, svc_cls, name: str, params, device, state_topic):
        observer, _, endpoint = bus_pair
        self.states: list = []
        observer.subscriber(state_topic, self.states.append)
        self.healths = observer.subscriber(m.health_topic(name))
        self.svc = svc_cls(name, RIG, params, Bus.open(connector_config(endpoint), RIG), device)
        self.thread = threading.Thread(target=self.svc.run, daemon=True)
        self.thread.start()
        self.client = ParamClient(observer, RIG, source="test")
        self.observer = observer
        self.name = name
        assert wait_for(lambda: len(self.states) > 10, timeout=15)
        assert wait_for(self._answers, timeout=10)

    def _answers(self) -> bool:
        try:
            return self.client.get(self.name) is not None
        except ParamTimeout:
            return False

    def since(self, t0: float) -> list:
        return [s for s in list(self.states) if s.stamp_s > t0]

    def stop(self) -> None:
        self.svc.request_stop()
        self.thread.join(10)
        assert not self.thread.is_alive()


def _yaml_error(tmp_path, kind: str, params: dict) -> str:
    path = tmp_path / "setup.yaml"
    path.write_text(yaml.safe_dump({"rig": RIG, "services": {kind: {"kind": kind, "driver": "sim",
                                                                   "params": params}}}))
    with pytest.raises(ConfigError) as info:
        load_setup(path)
    return str(info.value).removeprefix(f"{path}: ")


def _startup_error(svc_cls, name: str, params, device) -> str:
    """What the service says when its setup file asks for ``params`` (before it opens anything)."""
    with pytest.raises(ConfigError) as info:
        svc_cls(name, RIG, params, None, device).setup()
    return str(info.value)


@pytest.mark.parametrize("servo", ["compiled", "python"])
def test_the_wheel_torque_ceiling_changes_live(bus_pair, tmp_path, servo):
    run = Running(bus_pair, WheelPedalService, "wheel", WheelPedalParams(servo=servo, passivity="none"),
                  SimWheelPedal(), m.WHEEL_STATE)
    cmd = Commander(run.observer, m.IMPEDANCE_STEER, steer_beyond_the_stop)
    cmd.start()
    try:
        assert wait_for(lambda: any(abs(s.steer_torque_nm) > 2.99 for s in run.states[-20:]), timeout=10), \
            "the device's own 3 N·m ceiling never reached"
        t0 = time.monotonic()
        assert run.client.set("wheel", "steer_torque_limit_nm", 0.5) == 0.5
        t_set = time.monotonic()
        assert wait_for(lambda: len(run.since(t_set + 0.05)) > 50, timeout=10)
        after = run.since(t_set + 0.02)
        assert max(abs(s.steer_torque_nm) for s in after) <= 0.5 + 1e-9
        assert np.median([abs(s.steer_torque_nm) for s in after]) == pytest.approx(0.5, abs=1e-6)  # saturated
        assert run.svc.device.live_torque_max_nm == (0.5, 2.0) and run.svc.params.steer_torque_limit_nm == 0.5
        first = next(s.stamp_s for s in run.since(t0) if abs(s.steer_torque_nm) <= 0.5 + 1e-9)
        print(f"\n{servo}: set round trip {(t_set - t0) * 1e3:.1f} ms, first state under the new ceiling "
              f"{(first - t0) * 1e3:.1f} ms after the set call")

        # above the device's 3 N·m: refused in the words the setup file would get, nothing changed
        with pytest.raises(ParamRefused) as info:
            run.client.set("wheel", "steer_torque_limit_nm", 5.0)
        assert str(info.value) == _startup_error(WheelPedalService, "wheel", WheelPedalParams(
            steer_torque_limit_nm=5.0), SimWheelPedal())
        assert str(info.value) == _yaml_error(tmp_path, "wheel", {"steer_torque_limit_nm": 5.0})
        assert re.fullmatch(r"services\.wheel\.params: steer_torque_limit_nm must be in \[0, 3\] \(got 5\.0; 3 N·m "
                            r"is the device's maximum\)", str(info.value)), str(info.value)
        with pytest.raises(ParamRefused) as info:   # negative: the loader itself refuses it, as in the YAML
            run.client.set("wheel", "pedal_torque_limit_nm", -1.0)
        assert str(info.value) == _yaml_error(tmp_path, "wheel", {"pedal_torque_limit_nm": -1.0})
        assert run.svc.device.live_torque_max_nm == (0.5, 2.0)
        assert run.svc.bus.rejects.snapshot()["@param/wheel:refused"] == 2

        # null restores the device's own ceiling (for the next command)
        assert run.client.set("wheel", "steer_torque_limit_nm", None) is None
        t_set = time.monotonic()
        assert wait_for(lambda: any(abs(s.steer_torque_nm) > 2.99 for s in run.since(t_set)), timeout=10)
    finally:
        cmd.stop()
        run.stop()


@pytest.mark.parametrize("servo", ["compiled", "python"])
def test_the_stylus_force_ceiling_changes_live(bus_pair, tmp_path, servo):
    run = Running(bus_pair, PhantomService, "phantom", PhantomParams(servo=servo, passivity="none"), SimStylus(),
                  m.STYLUS_STATE)
    cmd = Commander(run.observer, m.IMPEDANCE_STYLUS, stylus_beyond_the_workspace)
    cmd.start()

    def norm(s) -> float:
        return float(np.linalg.norm(s.force_n))

    try:
        assert wait_for(lambda: any(norm(s) > 3.29 for s in run.states[-20:]), timeout=10)
        assert run.client.set("phantom", "force_limit_n", 1.2) == 1.2
        t_set = time.monotonic()
        assert wait_for(lambda: len(run.since(t_set + 0.05)) > 100, timeout=10)
        after = run.since(t_set + 0.02)
        assert max(norm(s) for s in after) <= 1.2 + 1e-9
        assert np.median([norm(s) for s in after]) == pytest.approx(1.2, abs=1e-6)
        with pytest.raises(ParamRefused) as info:
            run.client.set("phantom", "force_limit_n", 3.5)
        assert str(info.value) == _startup_error(PhantomService, "phantom", PhantomParams(force_limit_n=3.5),
                                                 SimStylus())
        assert str(info.value) == _yaml_error(tmp_path, "phantom", {"force_limit_n": 3.5})
        assert "force_limit_n must be in [0, 3.3] (got 3.5; 3.3 N is the device's maximum)" in str(info.value)
        assert run.svc.device.live_force_max_n == 1.2 and run.svc.params.force_limit_n == 1.2
        assert max(norm(s) for s in run.since(time.monotonic() - 0.05)) <= 1.2 + 1e-9
    finally:
        cmd.stop()
        run.stop()


def test_the_loader_checks_a_ceiling_against_the_devices_own_params(tmp_path):
    """A smaller simulated wheel (``device: {steer_torque_max_nm: 1.5}``): 2 N·m is above it."""
    path = tmp_path / "setup.yaml"
    path.write_text(yaml.safe_dump({"rig": RIG, "services": {"wheel": {
        "kind": "wheel", "driver": "sim", "device": {"steer_torque_max_nm": 1.5},
        "params": {"steer_torque_limit_nm": 2.0}}}}))
    with pytest.raises(ConfigError, match=re.escape(
            f"{path}: services.wheel.params: steer_torque_limit_nm must be in [0, 1.5] (got 2.0; 1.5 N·m is the "
            "device's maximum)")):
        load_setup(path)
    path.write_text(path.read_text().replace("2.0", "1.5"))
    assert load_setup(path).services["wheel"].params == {"steer_torque_limit_nm": 1.5}


def test_a_service_whose_start_is_refused_stops_cleanly(bus_pair):
    """The ceiling check refuses the start before the device opens; the service still puts
    its outputs in the safe state and closes its bus (no error of its own on the way out)."""
    _, _, endpoint = bus_pair
    svc = WheelPedalService("wheel", RIG, WheelPedalParams(steer_torque_limit_nm=4.0),
                            Bus.open(connector_config(endpoint), RIG), SimWheelPedal())
    with pytest.raises(ConfigError, match=r"steer_torque_limit_nm must be in \[0, 3\]"):
        svc.run()
    assert svc.state == "stopping" and svc.device.servo_loop is None


@pytest.mark.parametrize("path,value", [("tank.initial_j", 0.5), ("tank", {"initial_j": 0.5, "max_j": 0.5}),
                                        ("passivity", "none")])
def test_the_energy_tank_is_not_live(bus_pair, path, value):
    """A new tank size (or passivity off) on a running device would refill the tank: refused."""
    run = Running(bus_pair, WheelPedalService, "wheel", WheelPedalParams(tank=TankParams(0.2, 0.5)),
                  SimWheelPedal(), m.WHEEL_STATE)
    try:
        with pytest.raises(ParamRefused, match=rf"services\.wheel\.params\.{path.split('.')[0]}[.a-z_]*: not "
                                               r"live-changeable \(live: steer_torque_limit_nm, "
                                               r"pedal_torque_limit_nm\)"):
            run.client.set("wheel", path, value)
        assert run.svc.params.tank.initial_j == 0.2 and run.svc.params.passivity == "tank"
        time.sleep(0.1)
        assert 0.0 <= run.states[-1].steer_tank_j <= 0.2 + 1e-12    # E(0) = 0.2 J: never refilled past it
    finally:
        run.stop()


def _tank_words(detail: str) -> dict[str, float]:
    return {g: float(v) for g, v in re.findall(r"(steer|pedal|stylus) ([0-9.e+-]+) J", detail)}


@pytest.mark.parametrize("servo", ["compiled", "python"])
def test_the_wheel_publishes_its_tank_level_and_it_falls_when_guidance_injects(bus_pair, servo):
    """A spring to 0.6 rad pulls the wheel from rest: that is energy into the operator's
    hand, paid from the steer tank; the pedal's, without a command, stays full."""
    run = Running(bus_pair, WheelPedalService, "wheel", WheelPedalParams(servo=servo), SimWheelPedal(),
                  m.WHEEL_STATE)
    cmd = None
    try:
        before = run.states[-1]
        assert before.steer_tank_j == pytest.approx(WHEEL_TANK.initial_j)
        assert before.pedal_tank_j == pytest.approx(WHEEL_TANK.initial_j)
        assert wait_for(lambda: _tank_words(run.healths.latest().msg.detail) if run.healths.count else False,
                        timeout=5)
        assert _tank_words(run.healths.latest().msg.detail) == pytest.approx(
            {"steer": WHEEL_TANK.initial_j, "pedal": WHEEL_TANK.initial_j})
        cmd = Commander(run.observer, m.IMPEDANCE_STEER, lambda now: m.ImpedanceCommand(
            seq=1, stamp_s=now, axis="steer", stiffness=10.0, damping=0.0, setpoint_rad=_swing(now, 0.6),
            setpoint_rate_rad_s=0.0, force_limit=3.0, valid_until_s=now + 0.1))
        t0 = time.monotonic()
        cmd.start()
        assert wait_for(lambda: any(s.steer_tank_j < 0.4 for s in run.since(t0)), timeout=10)
        t1 = time.monotonic()
        assert wait_for(lambda: run.healths.latest().msg.stamp_s > t1 + 0.1, timeout=5)
        words = _tank_words(run.healths.latest().msg.detail)
        assert words["steer"] < 0.45 and words["pedal"] == pytest.approx(WHEEL_TANK.initial_j)
        for s in run.states:
            assert 0.0 <= s.steer_tank_j <= WHEEL_TANK.max_j + 1e-12
            assert s.pedal_tank_j == pytest.approx(WHEEL_TANK.initial_j)
        assert max(abs(s.steer_rad) for s in run.since(t0)) > 0.1   # it did move the wheel
    finally:
        if cmd is not None:
            cmd.stop()
        run.stop()


@pytest.mark.parametrize("servo", ["compiled", "python"])
def test_the_stylus_publishes_its_tank_level_and_it_falls_when_guidance_injects(bus_pair, servo):
    run = Running(bus_pair, PhantomService, "phantom", PhantomParams(servo=servo), SimStylus(), m.STYLUS_STATE)
    cmd = None
    try:
        assert run.states[-1].tank_j == pytest.approx(STYLUS_TANK.initial_j)
        assert wait_for(lambda: _tank_words(run.healths.latest().msg.detail) if run.healths.count else False,
                        timeout=5)
        assert _tank_words(run.healths.latest().msg.detail) == pytest.approx({"stylus": STYLUS_TANK.initial_j})
        cmd = Commander(run.observer, m.IMPEDANCE_STYLUS, lambda now: m.StylusImpedanceCommand(
            seq=1, stamp_s=now, stiffness=150.0, damping=0.0, force_limit=3.0, valid_until_s=now + 0.1,
            path_m=(_swing(now, 0.03), 0.0, 0.0)))
        t0 = time.monotonic()
        cmd.start()
        low = 0.5 * STYLUS_TANK.initial_j
        assert wait_for(lambda: any(s.tank_j < low for s in run.since(t0)), timeout=10)
        t1 = time.monotonic()
        assert wait_for(lambda: run.healths.latest().msg.stamp_s > t1 + 0.1, timeout=5)
        assert _tank_words(run.healths.latest().msg.detail)["stylus"] < 0.9 * STYLUS_TANK.initial_j
        assert all(0.0 <= s.tank_j <= STYLUS_TANK.max_j + 1e-12 for s in run.states)
        assert max(abs(s.position_m[0]) for s in run.since(t0)) > 0.005   # pulled towards the point
    finally:
        if cmd is not None:
            cmd.stop()
        run.stop()


def test_no_tank_is_published_as_minus_one(bus_pair):
    run = Running(bus_pair, WheelPedalService, "wheel", WheelPedalParams(passivity="none"), SimWheelPedal(),
                  m.WHEEL_STATE)
    try:
        assert run.states[-1].steer_tank_j == m.NO_TANK_J and run.states[-1].pedal_tank_j == m.NO_TANK_J
        assert wait_for(lambda: run.healths.count > 0, timeout=5)
        assert "tank" not in run.healths.latest().msg.detail
    finally:
        run.stop()
