"""Teleoperation mapping service: fresh wheel/pedal state -> drive command (50 Hz).

It sends nothing when the wheel state is stale, so the robot proxy's deadman stops
the robot; it never repeats an old command on its own. While an e-stop is latched
(:mod:`lbg_net.bus.estop`) it sends nothing either."""

from __future__ import annotations

from dataclasses import dataclass

from lbg_net.control.teleop import TeleopMapping
from lbg_net.bus.config import check_range
from lbg_net.bus.estop import EstopConfig, EstopLatch
from lbg_net.bus.messages import DRIVE, TELEOP_ESTOP, WHEEL_STATE, DriveCommand
from lbg_net.bus.runtime import Service


@dataclass(frozen=True)
class TeleopParams:
    rate_hz: float = 50.0
    state_timeout_s: float = 0.1
    mapping: TeleopMapping = TeleopMapping()
    estop: EstopConfig = EstopConfig()

    def __post_init__(self) -> None:
        check_range(self, 0.0, 1e4, "rate_hz", above=True)
        check_range(self, 0.0, 60.0, "state_timeout_s", above=True)


class TeleopService(Service):
    KIND = "teleop"
    Params = TeleopParams

    def setup(self) -> None:
        self.state_sub = self.bus.subscriber(WHEEL_STATE)
        self.pub = self.bus.publisher(DRIVE)
        self.estop = EstopLatch(self.bus, self.name, self.params.estop, self.bus.publisher(TELEOP_ESTOP),
                                logger=self.log)

    def step(self, now: float) -> None:
        if self.estop.latched:
            return
        s = self.state_sub.latest_if_fresh(self.params.state_timeout_s, now)
        if s is None or s.fault:
            return
        v, w = self.params.mapping.drive(s.steer_rad, s.pedal_rad)
        self.pub.put(DriveCommand(seq=self.next_seq(), stamp_s=now, linear_m_s=v, angular_rad_s=w))

    def health(self):
        return self.estop.health(super().health())
