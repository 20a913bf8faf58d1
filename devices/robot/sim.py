"""In-process simulated DaNI: the robot body of :mod:`physics` behind the robot link
interface, advanced by wall-clock time at each poll."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from lbg_net.devices.robot.base import RobotFeedback, RobotLink
from lbg_net.sim.world.robot import OdometryParams, SimRobotBody, SimRobotParams
from lbg_net.control.skid_steer import SkidSteerParams
from lbg_net.sim.world.obstacles import UltrasonicParams, World
from lbg_net.bus.config import existing_file


@dataclass(frozen=True)
class SimRobotLinkParams:
    world: Path
    kinematics: SkidSteerParams = SkidSteerParams()
    ultrasonic: UltrasonicParams = UltrasonicParams()
    wheel_time_constant_s: float = 0.05
    seed: int = 0
    odometry: OdometryParams = OdometryParams()

    def __post_init__(self) -> None:
        existing_file("world", self.world)


class SimRobotLink(RobotLink):
    Params = SimRobotLinkParams
    resets_world = True

    def __init__(self, params: SimRobotLinkParams):
        self.params = params
        self.kinematics = params.kinematics
        self.world = World.load(params.world)
        self.body = SimRobotBody(
            self.world,
            SimRobotParams(str(params.world), params.kinematics, params.ultrasonic,
                           params.wheel_time_constant_s, params.seed, params.odometry),
        )
        self._last = None
        self._echo = None  # the last poll's echo (true_state is None before the first poll)

    def _send(self, left_rad_s: float, right_rad_s: float) -> None:
        self.body.command(left_rad_s, right_rad_s)

    def reset_world(self) -> None:
        self.body.reset()

    def poll(self, now: float) -> RobotFeedback:
        if self._last is not None:
            self.body.step(min(now - self._last, 0.1))
        self._last = now
        b = self.body
        echo = b.sense()
        x, y, heading, _, _ = b.odometry  # the robot reports its dead-reckoned pose
        self._echo = echo
        return RobotFeedback(x, y, heading, b.left, b.right, echo.distance_m, echo.angle_rad,
                             echo.valid, b.p.ultrasonic.range_m, b.collision, b.collisions, b.finished)

    def true_state(self) -> tuple[RobotFeedback, float, float] | None:
        b, echo = self.body, self._echo
        if echo is None:
            return None
        v, w = b.velocity
        return RobotFeedback(b.x, b.y, b.heading, b.left, b.right, echo.distance_m, echo.angle_rad, echo.valid,
                             b.p.ultrasonic.range_m, b.collision, b.collisions, b.finished), v, w
