"""The robot proxy drives a ROS 2 robot over rmw_zenoh: the stand-in robot (the DaNI world
behind cmd_vel / odom / scan) on its own zenoh session, the real proxy service with the
ros2 driver, a teleop on the lbg bus. Safety is the proxy's, unchanged."""

from __future__ import annotations

import threading
import time

import pytest

from lbg_net.bus.messages import ROBOT_STATE, health_topic
from lbg_net.bus.transport import Bus
from lbg_net.configs import __file__ as configs_init
from lbg_net.devices.robot.ros2 import Ros2RobotLink, Ros2RobotParams
from lbg_net.devices.robot.ros2_sim import Ros2SimRobot, Ros2SimRobotParams
from lbg_net.ros2 import rmw
from lbg_net.ros2.node import typestore
from lbg_net.services.robot import RobotProxyParams, RobotProxyService
from lbg_net.testing import DrivePublisher, connector_config, listener_config, stop_timing, wait_for

WORLD = __import__("pathlib").Path(configs_init).parent / "worlds" / "slalom.yaml"


class Ticker(threading.Thread):
    def __init__(self, robot: Ros2SimRobot):
        super().__init__(daemon=True)
        self.robot, self.stop = robot, threading.Event()

    def run(self) -> None:
        while not self.stop.wait(0.02):
            self.robot.tick(time.monotonic())


@pytest.fixture
def rig():
    cfg, endpoint = listener_config()
    lbg = Bus.open(cfg, "t")
    robot = Ros2SimRobot(Ros2SimRobotParams(world=WORLD, session=connector_config(endpoint), deadman_s=5.0))
    robot.open()
    ticker = Ticker(robot)
    ticker.start()
    link = Ros2RobotLink(Ros2RobotParams(session=connector_config(endpoint), course=WORLD))
    proxy = RobotProxyService("robot", "t", RobotProxyParams(timeout_s=0.25, watch=("teleop",)),
                              Bus.open(connector_config(endpoint), "t"), link)
    thread = threading.Thread(target=proxy.run, daemon=True)
    thread.start()
    yield lbg, robot, link, proxy, endpoint
    proxy.stop_event.set()
    thread.join(5)
    ticker.stop.set()
    ticker.join(2)
    robot.close()
    lbg.close()


def test_drives_and_stops_within_the_deadman_when_teleop_dies(rig):
    lbg, robot, link, proxy, endpoint = rig
    teleop_bus = Bus.open(connector_config(endpoint), "t")
    teleop = DrivePublisher(teleop_bus, 0.3, alive=True)
    teleop.start()
    states = []
    state = lbg.subscriber(ROBOT_STATE, states.append)
    # the Twist the ROS 2 robot is told: 0.3 m/s ahead; its odometry comes back as robot state
    assert wait_for(lambda: robot.received and abs(robot.received[-1][1] - 0.3) < 1e-9, 30.0)
    assert wait_for(lambda: (s := state.latest()) is not None and s.msg.linear_m_s > 0.2 and s.msg.x_m > 0.05, 30.0)
    teleop.stop.set()
    teleop.join()
    t_dead = time.monotonic()
    teleop_bus.close()  # the process dies: its liveliness token goes
    # timed on the proxy's stamps: the cycle that stopped it comes within the deadman's
    # timeout + 3 cycles + the proxy loop's own stall, and it drove until then
    assert wait_for(lambda: stop_timing(states, t_dead, 0.25, RobotProxyParams().rate_hz) is not None, 30.0)
    timing = stop_timing(states, t_dead, 0.25, RobotProxyParams().rate_hz)
    assert timing.within, timing
    # and that cycle's zero Twist reaches the ROS 2 robot, however late (its arrival is this host's)
    assert wait_for(lambda: any(t > t_dead and v == 0.0 and w == 0.0 for t, v, w in robot.received), 30.0)


def test_no_odometry_or_bad_cdr_stops_the_robot_and_is_counted(rig):
    lbg, robot, link, proxy, endpoint = rig
    health = lbg.subscriber(health_topic("robot"))
    teleop_bus = Bus.open(connector_config(endpoint), "t")
    teleop = DrivePublisher(teleop_bus, 0.3, alive=True)
    teleop.start()
    try:
        assert wait_for(lambda: robot.received and robot.received[-1][1] > 0.2, 10.0)
        odom_key = rmw.topic_key(0, "/odom", "nav_msgs/msg/Odometry", typestore().hash_rihs01("nav_msgs/msg/Odometry"))
        robot.publish_odometry = False  # the robot stops publishing odometry...
        garbage = lbg.session.declare_publisher(odom_key)
        for _ in range(20):  # ...and something else sends bytes that are not CDR odometry
            garbage.put(b"\x00\x01 not cdr")
            time.sleep(0.01)
        assert wait_for(lambda: (h := health.latest()) is not None and h.msg.state == "fault"
                        and h.msg.detail == "robot link silent", 3.0)
        assert link.rejects.get("/odom:cdr", 0) >= 1
        assert wait_for(lambda: (h := health.latest()).msg.rejected.get("robot_link:/odom:cdr", 0) >= 1, 3.0)
        t_silent = time.monotonic()
        time.sleep(0.3)
        assert robot.received[-1][1] == 0.0  # zero Twist while the robot's odometry is missing
        assert all(v == 0.0 for t, v, w in robot.received if t > t_silent)
    finally:
        teleop.stop.set()
        teleop.join()
        teleop_bus.close()
