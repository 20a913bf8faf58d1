"""The robot device role: a link from the robot proxy to a skid-steer robot
(simulated in-process, or the DaNI over UDP)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

from lbg_net.control.limits import EstopLatchable
from lbg_net.control.skid_steer import SkidSteerParams
from lbg_net.errors import DeviceError


@dataclass(frozen=True)
class RobotFeedback:
    """What the robot reports: pose (m, m, rad; NaN-free, zeros when unknown),
    wheel speeds (rad/s), the ultrasonic echo (distance m, bearing rad, valid),
    collision flag/count and goal flag where the robot knows them."""

    x_m: float
    y_m: float
    heading_rad: float
    wheel_left_rad_s: float
    wheel_right_rad_s: float
    distance_m: float
    angle_rad: float
    echo_valid: bool
    range_m: float
    collision: bool = False
    collisions: int = 0
    finished: bool = False


class RobotLink(EstopLatchable, ABC):
    """Base class of robot drivers. :meth:`send_wheel_speeds` clamps at the device, and
    sends zero while the e-stop latch is set (:meth:`set_estop`)."""

    Params: ClassVar[type]
    kinematics: SkidSteerParams
    #: whether :meth:`reset_world` can put the robot back at its world's start: a simulated
    #: robot can; a real one is carried back by the experimenter (docs/studies.md)
    resets_world: ClassVar[bool] = False

    def reset_world(self) -> None:
        """Put the robot back at its world's start, standing (a new run of a study trial)."""
        raise DeviceError(f"{type(self).__name__} drives a real robot: the experimenter puts it back at the start")

    def open(self) -> None:
        """Connect to the robot."""

    def close(self) -> None:
        """Stop the motors and disconnect. Safe to call twice."""
        self.send_wheel_speeds(0.0, 0.0)

    def send_wheel_speeds(self, left_rad_s: float, right_rad_s: float) -> None:
        if self.estop_latched:
            left_rad_s = right_rad_s = 0.0
        lim = self.kinematics.max_wheel_rad_s
        left = min(max(left_rad_s, -lim), lim) if left_rad_s == left_rad_s else 0.0
        right = min(max(right_rad_s, -lim), lim) if right_rad_s == right_rad_s else 0.0
        self._send(left, right)

    @abstractmethod
    def _send(self, left_rad_s: float, right_rad_s: float) -> None:
        """Transmit clamped wheel speeds."""

    @abstractmethod
    def poll(self, now: float) -> RobotFeedback | None:
        """Newest feedback, or None while the link has nothing fresh (link lost)."""

    def true_state(self) -> tuple[RobotFeedback, float, float] | None:
        """(the simulator's true body as of the last :meth:`poll`, its linear m/s, its
        angular rad/s), published as ``robot/truth``; None for a robot whose truth nobody
        knows (every real one, and a simulator behind a real interface)."""
        return None
