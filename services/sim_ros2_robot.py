"""A service that runs the stand-in ROS 2 robot (:mod:`lbg_net.devices.robot.ros2_sim`)
next to the robot proxy, so one setup file starts a whole ROS 2 robot loopback
(``configs/sim_teleop_ros2.yaml``). On the lbg bus it only has a liveliness token and a
health message; its robot talk is ROS 2 over rmw_zenoh on its own session."""

from __future__ import annotations

import dataclasses

from lbg_net.bus.runtime import Service
from lbg_net.devices.robot.ros2_sim import Ros2SimRobot, Ros2SimRobotParams


class SimRos2RobotService(Service):
    KIND = "sim_ros2_robot"
    Params = Ros2SimRobotParams

    def setup(self) -> None:
        self.robot = Ros2SimRobot(self.params)
        self.robot.open()

    def step(self, now: float) -> None:
        self.robot.tick(now)

    def health_detail(self) -> str:
        if getattr(self, "robot", None) is None:
            return self.fault_detail
        return "deadman (stopped)" if self.robot.deadman else "driving"

    def health(self):
        h = super().health()
        if getattr(self, "robot", None) is None:
            return h
        return dataclasses.replace(h, rejected={**h.rejected, **{f"ros2:{k}": v for k, v in self.robot.rejects.snapshot().items()}})

    def safe_stop(self) -> None:
        if getattr(self, "robot", None) is not None:
            self.robot.close()
