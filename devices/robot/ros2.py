"""Any ROS 2 mobile robot over rmw_zenoh (no ROS installation needed): wheel speeds go
out as ``geometry_msgs/msg/Twist`` on ``cmd_vel``; ``nav_msgs/msg/Odometry`` gives the
pose and speed, and the nearest return of a ``sensor_msgs/msg/LaserScan`` within the
beam (or a ``sensor_msgs/msg/Range``) stands in for the DaNI's ultrasonic sensor.

Frames follow REP 103/105: odometry in ``odom`` with the robot's ``base_link`` x forward,
y left, yaw counter-clockwise; a scan angle of 0 is straight ahead. The proxy's safety
is unchanged: no odometry younger than ``odom_timeout_s`` makes :meth:`poll` return None,
so the proxy stops the robot and reports the link silent. NaN/inf odometry and range
readings are counted in :attr:`rejects` and ignored.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from lbg_net.bus.config import SessionConfig, existing_file, positive
from lbg_net.bus.transport import RejectCounter, open_session
from lbg_net.control.skid_steer import SkidSteerParams, body_velocity, wheel_speeds
from lbg_net.devices.robot.base import RobotFeedback, RobotLink
from lbg_net.ros2 import rmw
from lbg_net.ros2.node import Ros2Node, check_type, typestore
from lbg_net.sim.world.obstacles import World


@dataclass(frozen=True)
class Ros2RobotParams:
    """``session``: how to reach the ROS 2 system's zenoh router (``rmw_zenohd``, e.g.
    ``connect: [tcp/127.0.0.1:7447]``); with no ``connect``, the launcher's hub.
    ``course``: an optional obstacle world, only to report collisions and the goal from
    the odometry pose (study metrics); the robot itself knows nothing of it."""

    session: SessionConfig = field(default_factory=lambda: SessionConfig(mode="client"))
    domain_id: int = 0
    namespace: str = "/"
    node_name: str = "lbg_robot_proxy"
    cmd_vel: str = "/cmd_vel"
    odom: str = "/odom"
    range_source: Literal["laserscan", "range"] = "laserscan"
    range_topic: str = "/scan"
    beam_width_rad: float = 1.0
    range_m: float = 3.0
    odom_timeout_s: float = 0.25
    kinematics: SkidSteerParams = SkidSteerParams()
    course: Path | None = None

    def __post_init__(self) -> None:
        positive("beam_width_rad", self.beam_width_rad)
        positive("range_m", self.range_m)
        positive("odom_timeout_s", self.odom_timeout_s)
        if not 0 <= self.domain_id <= 232:
            raise ValueError(f"domain_id must be in [0, 232] (got {self.domain_id})")
        if self.course is not None:
            existing_file("course", self.course)


def yaw_of(q) -> float:
    """Yaw (rad) of a geometry_msgs/Quaternion."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def nearest_return(scan, half_width: float) -> tuple[float, float] | None:
    """(distance m, angle rad) of the nearest valid return within ±``half_width``, or None."""
    r = np.asarray(scan.ranges, dtype=float)
    angles = scan.angle_min + scan.angle_increment * np.arange(r.size)
    ok = np.isfinite(r) & (r >= scan.range_min) & (r <= scan.range_max) & (np.abs(angles) <= half_width)
    if not ok.any():
        return None
    i = int(np.argmin(np.where(ok, r, np.inf)))
    return float(r[i]), float(angles[i])


class Ros2RobotLink(RobotLink):
    Params = Ros2RobotParams

    def __init__(self, params: Ros2RobotParams):
        for t in ("geometry_msgs/msg/Twist", "nav_msgs/msg/Odometry", "sensor_msgs/msg/LaserScan"):
            check_type(t)
        self.params = params
        self.kinematics = params.kinematics
        self.course = World.load(params.course) if params.course is not None else None
        self.reject_counter = RejectCounter()
        self._lock = threading.Lock()
        self._odom: tuple[float, float, float, float, float, float] | None = None  # x, y, yaw, v, w, t
        self._echo: tuple[float, float, float] | None = None  # d, angle, t
        self._collision = False
        self._collisions = 0
        self._finished = False
        self.session = self.node = self._cmd = None

    @property
    def rejects(self) -> dict[str, int]:
        return self.reject_counter.snapshot()

    def open(self) -> None:
        p = self.params
        self.session = open_session(p.session)
        self.node = Ros2Node(self.session, rmw.NodeName(p.node_name, p.namespace, domain_id=p.domain_id),
                             self.reject_counter)
        self._cmd = self.node.publisher(p.cmd_vel, "geometry_msgs/msg/Twist")
        self.node.subscription(p.odom, "nav_msgs/msg/Odometry", self._on_odom, rmw.SENSOR_DATA)
        if p.range_source == "laserscan":
            self.node.subscription(p.range_topic, "sensor_msgs/msg/LaserScan", self._on_scan, rmw.SENSOR_DATA)
        else:
            self.node.subscription(p.range_topic, "sensor_msgs/msg/Range", self._on_range, rmw.SENSOR_DATA)

    def _on_odom(self, msg) -> None:
        pos, tw = msg.pose.pose.position, msg.twist.twist
        vals = (pos.x, pos.y, yaw_of(msg.pose.pose.orientation), tw.linear.x, tw.angular.z)
        if not all(math.isfinite(v) for v in vals):
            self.reject_counter.add(self.params.odom, "nan", "odometry with NaN/inf")
            return
        with self._lock:
            self._odom = (*vals, time.monotonic())

    def _on_scan(self, msg) -> None:
        hit = nearest_return(msg, self.params.beam_width_rad / 2)
        with self._lock:
            self._echo = (*hit, time.monotonic()) if hit is not None else None

    def _on_range(self, msg) -> None:
        if not math.isfinite(msg.range):
            # REP 117: +inf is "nothing in range", -inf "too close", NaN an error
            if math.isnan(msg.range):
                self.reject_counter.add(self.params.range_topic, "nan", "range NaN")
            with self._lock:
                self._echo = (msg.min_range, 0.0, time.monotonic()) if msg.range < 0 else None
            return
        with self._lock:
            self._echo = (msg.range, 0.0, time.monotonic()) if msg.min_range <= msg.range <= msg.max_range else None

    def _send(self, left_rad_s: float, right_rad_s: float) -> None:
        if self._cmd is None:
            return
        v, w = body_velocity(self.kinematics, left_rad_s, right_rad_s)
        ts = typestore()
        vec = ts.types["geometry_msgs/msg/Vector3"]
        self._cmd.put(ts.types["geometry_msgs/msg/Twist"](linear=vec(x=v, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=w)))

    def poll(self, now: float) -> RobotFeedback | None:
        p = self.params
        with self._lock:
            odom, echo = self._odom, self._echo
        if odom is None or now - odom[5] > p.odom_timeout_s:
            return None
        x, y, yaw, v, w, _ = odom
        left, right = wheel_speeds(self.kinematics, v, w)
        fresh = echo is not None and now - echo[2] <= p.odom_timeout_s
        d, a = (echo[0], echo[1]) if fresh else (p.range_m, 0.0)
        if self.course is not None:
            hit = self.course.collides(np.array([x, y]))
            self._collisions += hit and not self._collision
            self._collision = hit
            self._finished = self._finished or x >= self.course.spec.goal_x_m
        return RobotFeedback(x, y, yaw, left, right, d, a, fresh, p.range_m, self._collision, self._collisions,
                             self._finished)

    def close(self) -> None:
        if self._cmd is not None:
            super().close()  # zero Twist before the node goes
        if self.node is not None:
            self.node.close()
            self.node = self._cmd = None
        if self.session is not None:
            self.session.close()
            self.session = None
