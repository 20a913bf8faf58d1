"""Each live study trial starts from the world's start (docs/studies.md, the live executor):
the simulated robot goes back there when its live ``episode`` changes (the robot proxy's sim
link, the UDP robot simulator), a real robot refuses (the experimenter carries it), and the
simulated operator drives from each "start" it hears to the next "stop", afresh each time,
hearing nothing else of the study's markers. Over real Zenoh on loopback."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest

from lbg_net.bus import messages as m
from lbg_net.bus.params import ParamRefused
from lbg_net.bus.transport import Bus
from lbg_net.control.teleop import TeleopMapping
from lbg_net.devices.robot.robot_sim import RobotSimParams, RobotSimulator
from lbg_net.devices.robot.sim import SimRobotLink, SimRobotLinkParams
from lbg_net.devices.wheel.sim import SimWheelPedal
from lbg_net.services.robot import RobotProxyParams, RobotProxyService
from lbg_net.services.wheel import OperatorConfig, WheelPedalParams, WheelPedalService
from lbg_net.sim.operators.cue import CuedDriver, heard
from lbg_net.sim.operators.driver import DriverOperator, preset
from lbg_net.sim.world.obstacles import World
from lbg_net.testing import ServiceThread, connector_config, standing_robot, wait_for

RIG = "test"
WORLD = Path(__file__).resolve().parents[2] / "configs" / "worlds" / "slalom.yaml"


def marker(phase: str, condition: str = "CG", guidance: str = "constant") -> m.StudyTrial:
    return m.StudyTrial(seq=1, stamp_s=0.0, study="s", subject="S01", condition=condition, guidance=guidance,
                        task="", study_phase="test", index=0, repetition=0, phase=phase, end_reason="")


def in_thread(bus_pair, make) -> ServiceThread:
    """The service ``make(bus)`` on its own bus, in a thread, answering its params."""
    observer, _, endpoint = bus_pair
    return ServiceThread(make(Bus.open(connector_config(endpoint), RIG)), observer)


def test_the_sim_robot_goes_back_to_the_start_on_a_new_episode(bus_pair):
    observer = bus_pair[0]
    states = observer.subscriber(m.ROBOT_STATE)
    drive = observer.publisher(m.DRIVE)
    link = SimRobotLink(SimRobotLinkParams(world=WORLD))
    served = in_thread(bus_pair, lambda bus: RobotProxyService("robot", RIG, RobotProxyParams(realtime_priority=0), bus,
                                                            link))
    try:
        def driven_away() -> bool:
            drive.put(m.DriveCommand(seq=1, stamp_s=time.monotonic(), linear_m_s=0.5, angular_rad_s=0.3))
            s = states.latest()
            return s is not None and s.msg.x_m > 0.5
        assert wait_for(driven_away, timeout=15, period=0.02)
        time.sleep(0.5)   # past the proxy's 0.25 s command timeout: the robot is told to stand
        assert served.client.set("robot", "episode", 1) == 1
        applied = states.latest().msg.seq
        assert wait_for(lambda: states.latest().msg.seq > applied + 1, timeout=5)
        s = states.latest().msg
        start = World.load(WORLD).spec.start
        # back at the start, and standing: no drive command came since
        assert (s.x_m, s.y_m, s.heading_rad) == pytest.approx(start, abs=1e-9)
        assert s.linear_m_s == 0.0 and not s.finished and s.collisions == 0
    finally:
        served.stop()


def test_a_real_robot_refuses_a_new_episode(bus_pair):
    served = in_thread(bus_pair, lambda bus: RobotProxyService("robot", RIG, RobotProxyParams(realtime_priority=0), bus,
                                                            standing_robot()))
    try:
        with pytest.raises(ParamRefused, match=r"services\.robot\.params\.episode.*experimenter"):
            served.client.set("robot", "episode", 1)
        assert served.client.get("robot", "episode") == 0   # nothing changed
    finally:
        served.stop()


def test_the_udp_robot_simulator_resets_its_body():
    sim = RobotSimulator(RobotSimParams(world=WORLD, port=0))
    sim.body.command(5.0, 5.0)
    for _ in range(100):
        sim.body.step(0.02)
    assert sim.body.x > 0.3
    sim.reset_world()
    b = sim.body
    assert (b.x, b.y, b.heading, b.left, b.right, b.cmd_left, b.finished, b.collisions) == (0, 0, 0, 0, 0, 0, False, 0)
    sim.body.step(0.02)
    assert sim.body.x == 0.0   # the old command is gone too


def test_the_cued_driver_hears_only_start_and_stop():
    assert [heard(marker(p)) for p in ("start", "end", "aborted")] == ["start", "stop", "stop"]
    # the same words whatever the condition or the guidance: nothing else of the marker is read
    assert heard(marker("start", "NG", "none")) == heard(marker("start", "MG-VIC", "mg_vic")) == "start"
    assert heard(type("Spoken", (), {"phase": "start"})()) == "start"


def test_the_cued_driver_drives_afresh_from_each_start():
    world, mapping = World.load(WORLD), TeleopMapping()
    person = preset("novice", 3)
    cued = CuedDriver(lambda: DriverOperator(person, world, mapping))

    def drive_a_while(op, t0: float) -> list[tuple[float, float]]:
        out = []
        for k in range(100):
            t = t0 + 0.02 * k
            op.observe(t, 0.01 * k, 0.0, 0.0)
            op.plan(t)
            out.append(op.limb_torques(0.0, 0.0, 0.0, 0.0))
        return out

    # before the first start: hand and foot relaxed to zero (the robot stays where it is)
    held = drive_a_while(cued, 0.0)
    assert not cued.driving and held == [(0.0, 0.0)] * 100
    assert cued.limb_torques(0.2, 0.0, 0.1, 0.0) == pytest.approx(
        (-person.hand_stiffness * 0.2, -person.foot_stiffness * 0.1))
    cued.hear("start")
    first = drive_a_while(cued, 10.0)
    assert max(f for _, f in first) > 1.0          # the foot pushes the pedal
    cued.hear("stop")
    assert not cued.driving
    cued.hear("start")
    # a new drive of the same person: the same plan and noise as the first, not a continuation
    again = drive_a_while(cued, 10.0)
    assert again == first and cued.starts == 2
    assert again == drive_a_while(DriverOperator(person, world, mapping), 10.0)


def test_the_wheel_services_operator_waits_for_the_study_start(bus_pair):
    observer = bus_pair[0]
    wheel = observer.subscriber(m.WHEEL_STATE)
    robot = observer.publisher(m.ROBOT_STATE)
    markers = observer.publisher(m.STUDY_TRIAL)
    params = WheelPedalParams(operator=OperatorConfig(skill="novice", seed=3, world=WORLD, cue="study"))
    served = in_thread(bus_pair, lambda bus: WheelPedalService("wheel", RIG, params, bus, SimWheelPedal()))
    stop = threading.Event()

    def robot_at_start() -> None:   # the robot as the operator sees it: standing at the start
        while not stop.wait(0.02):
            robot.put(m.RobotState(seq=1, stamp_s=time.monotonic(), x_m=0.0, y_m=0.0, heading_rad=0.0,
                                   linear_m_s=0.0, angular_rad_s=0.0, wheel_left_rad_s=0.0, wheel_right_rad_s=0.0,
                                   collision=False, collisions=0, finished=False, stop_reason=""))

    sender = threading.Thread(target=robot_at_start, daemon=True)
    sender.start()
    try:
        assert wait_for(lambda: wheel.latest() is not None, timeout=120)   # the servo may compile first
        time.sleep(1.5)
        assert abs(wheel.latest().msg.pedal_rad) < TeleopMapping().pedal_deadband_rad   # waits: no speed asked
        markers.put(marker("start"))
        assert wait_for(lambda: wheel.latest().msg.pedal_rad > 0.05, timeout=5)    # "start": it drives
        markers.put(marker("end"))
        assert wait_for(lambda: abs(wheel.latest().msg.pedal_rad) < TeleopMapping().pedal_deadband_rad, timeout=5)
        assert np.isfinite(wheel.latest().msg.steer_rad)
    finally:
        stop.set()
        sender.join(2)
        served.stop()
