"""The drivers' e-stop latch on the Python paths (the base class of each role): zero
output whatever is asked while latched, the asked output again once released; a
compiled servo loop honours the same latch inside its kernel."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from lbg_net.bus.messages import ImpedanceCommand
from lbg_net.control.servo.config import ServoConfig
from lbg_net.devices.phantom.sim import SimStylus
from lbg_net.devices.robot.sim import SimRobotLink
from lbg_net.devices.wheel.sim import SimWheelPedal
from lbg_net.testing import wait_for


def test_wheel_base_sends_zero_torque_while_latched():
    dev = SimWheelPedal()
    assert dev.write_torque(1.0, 0.5) == (1.0, 0.5)
    dev.set_estop(True)
    assert dev.write_torque(1.0, 0.5) == (0.0, 0.0)
    dev.set_estop(False)
    assert dev.write_torque(1.0, 0.5) == (1.0, 0.5)


def test_stylus_base_sends_zero_force_while_latched():
    dev = SimStylus()
    f = np.array([1.0, 0.0, -0.5])
    assert np.allclose(dev.write_force(f), f)
    dev.set_estop(True)
    assert not dev.write_force(f).any() and not dev.last_force_n.any()
    dev.set_estop(False)
    assert np.allclose(dev.write_force(f), f)


def test_robot_link_sends_zero_wheel_speed_while_latched():
    world = Path(__file__).resolve().parents[2] / "configs" / "worlds" / "slalom.yaml"
    dev = SimRobotLink(SimRobotLink.Params(world=world))
    sent = []
    dev._send = lambda left, right: sent.append((left, right))
    dev.send_wheel_speeds(3.0, -2.0)
    dev.set_estop(True)
    dev.send_wheel_speeds(3.0, -2.0)
    assert sent == [(3.0, -2.0), (0.0, 0.0)]


def test_compiled_wheel_loop_renders_zero_while_latched():
    dev = SimWheelPedal()
    dev.use_compiled_servo(ServoConfig(rate_hz=500.0))
    dev.open()
    try:
        def push() -> float:
            now = time.monotonic()
            dev.command_slots["steer"].set_command(ImpedanceCommand(
                seq=1, stamp_s=now, axis="steer", stiffness=20.0, damping=0.0, setpoint_rad=2.0,
                setpoint_rate_rad_s=0.0, force_limit=1.0, valid_until_s=now + 0.2), now)
            time.sleep(0.01)
            dev.read()
            return dev.last_torques[0]

        assert wait_for(lambda: push() > 0.5, timeout=3)
        dev.set_estop(True)
        assert wait_for(lambda: push() == 0.0, timeout=1)
        assert all(push() == 0.0 for _ in range(20))   # fresh commands keep coming: still zero
        dev.set_estop(False)
        assert wait_for(lambda: push() > 0.5, timeout=1)
    finally:
        dev.close()
