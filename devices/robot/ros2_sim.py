"""A stand-in ROS 2 mobile robot, simulated: the DaNI body in an obstacle world behind
the topics a ROS 2 base offers over rmw_zenoh — it subscribes ``geometry_msgs/msg/Twist``
on ``cmd_vel`` and publishes ``nav_msgs/msg/Odometry`` (``odom`` -> ``base_link``) and a
``sensor_msgs/msg/LaserScan`` across the ultrasonic beam. Like a real base it stops on
its own when ``cmd_vel`` falls silent for ``deadman_s``. It records every Twist it
receives (:attr:`received`), so tests can see what a ROS 2 robot would have been told."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lbg_net.bus.config import SessionConfig, existing_file, positive
from lbg_net.bus.transport import RejectCounter, open_session
from lbg_net.control.skid_steer import SkidSteerParams, wheel_speeds
from lbg_net.ros2 import rmw
from lbg_net.ros2.node import Ros2Node, typestore
from lbg_net.sim.world.obstacles import UltrasonicParams, World
from lbg_net.sim.world.robot import OdometryParams, SimRobotBody, SimRobotParams


@dataclass(frozen=True)
class Ros2SimRobotParams:
    world: Path
    session: SessionConfig = field(default_factory=lambda: SessionConfig(mode="client"))
    domain_id: int = 0
    namespace: str = "/"
    node_name: str = "sim_robot"
    rate_hz: float = 50.0
    deadman_s: float = 0.5
    kinematics: SkidSteerParams = SkidSteerParams()
    ultrasonic: UltrasonicParams = UltrasonicParams()
    seed: int = 0
    odometry: OdometryParams = OdometryParams()

    def __post_init__(self) -> None:
        existing_file("world", self.world)
        positive("rate_hz", self.rate_hz)
        positive("deadman_s", self.deadman_s)


class Ros2SimRobot:
    Params = Ros2SimRobotParams

    def __init__(self, params: Ros2SimRobotParams):
        self.params = params
        self.world = World.load(params.world)
        self.body = SimRobotBody(self.world, SimRobotParams(str(params.world), params.kinematics, params.ultrasonic,
                                                            0.05, params.seed, params.odometry))
        self.rng = np.random.default_rng(params.seed)
        u = params.ultrasonic
        half = u.beam_width_rad / 2
        self.beam = np.linspace(-half, half, u.rays) if u.rays > 1 else np.zeros(1)
        self.rejects = RejectCounter()
        self.received: list[tuple[float, float, float]] = []  # (monotonic s, v m/s, w rad/s)
        self._lock = threading.Lock()
        self._last_cmd = -math.inf
        self._last_step: float | None = None
        #: False plays a robot whose odometry stopped (a dead localisation node)
        self.publish_odometry = True
        self.session = self.node = None

    def open(self) -> None:
        p = self.params
        self.session = open_session(p.session)
        self.node = Ros2Node(self.session, rmw.NodeName(p.node_name, p.namespace, domain_id=p.domain_id),
                             self.rejects)
        self.node.subscription("/cmd_vel", "geometry_msgs/msg/Twist", self._on_twist)
        self.odom_pub = self.node.publisher("/odom", "nav_msgs/msg/Odometry", rmw.SENSOR_DATA)
        self.scan_pub = self.node.publisher("/scan", "sensor_msgs/msg/LaserScan", rmw.SENSOR_DATA)

    def _on_twist(self, msg) -> None:
        v, w = msg.linear.x, msg.angular.z
        if not (math.isfinite(v) and math.isfinite(w)):
            self.rejects.add("/cmd_vel", "nan", "Twist with NaN/inf")
            return
        now = time.monotonic()
        with self._lock:
            self.received.append((now, v, w))
            self._last_cmd = now
            self.body.command(*wheel_speeds(self.params.kinematics, v, w))

    @property
    def deadman(self) -> bool:
        return time.monotonic() - self._last_cmd > self.params.deadman_s

    def tick(self, now: float) -> None:
        """Advance the body to ``now`` (monotonic s) and publish odometry and a scan."""
        with self._lock:
            if self.deadman:
                self.body.command(0.0, 0.0)
            if self._last_step is not None:
                self.body.step(min(now - self._last_step, 0.1))
            self._last_step = now
            b = self.body
            x, y, yaw = b.x, b.y, b.heading  # the true body: what the scan sees from
            odom = b.odometry  # what the robot reports: dead-reckoned
        if self.publish_odometry:
            self.odom_pub.put(self._odometry(now, *odom))
        self.scan_pub.put(self._scan(now, x, y, yaw))

    def _header(self, now: float, frame: str):
        ts = typestore().types
        sec, nsec = divmod(time.time_ns(), 1_000_000_000)
        return ts["std_msgs/msg/Header"](stamp=ts["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                                         frame_id=frame)

    def _odometry(self, now, x, y, yaw, v, w):
        t = typestore().types
        cov = np.zeros(36)
        pose = t["geometry_msgs/msg/PoseWithCovariance"](
            pose=t["geometry_msgs/msg/Pose"](
                position=t["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))),
            covariance=cov)
        vec = t["geometry_msgs/msg/Vector3"]
        twist = t["geometry_msgs/msg/TwistWithCovariance"](
            twist=t["geometry_msgs/msg/Twist"](linear=vec(x=v, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=w)),
            covariance=cov)
        return t["nav_msgs/msg/Odometry"](header=self._header(now, "odom"), child_frame_id="base_link", pose=pose,
                                          twist=twist)

    def _scan(self, now, x, y, yaw):
        u = self.params.ultrasonic
        hits = self.world.raycast(np.array([x, y]), yaw + self.beam, u.range_m)
        ranges = np.where(hits >= u.range_m, np.inf, hits + u.noise_m * self.rng.standard_normal(hits.size))
        ranges = np.clip(ranges, u.min_range_m, np.inf).astype(np.float32)
        inc = float(self.beam[1] - self.beam[0]) if self.beam.size > 1 else 0.0
        return typestore().types["sensor_msgs/msg/LaserScan"](
            header=self._header(now, "base_link"), angle_min=float(self.beam[0]), angle_max=float(self.beam[-1]),
            angle_increment=inc, time_increment=0.0, scan_time=1.0 / self.params.rate_hz,
            range_min=u.min_range_m, range_max=u.range_m, ranges=ranges, intensities=np.zeros(0, np.float32))

    def close(self) -> None:
        if self.node is not None:
            self.node.close()
            self.node = None
        if self.session is not None:
            self.session.close()
            self.session = None
