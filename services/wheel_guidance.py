"""Wheel and pedal guidance service (chapter 4): inference output + the robot's view of
obstacles -> steering and pedal impedance commands, through
:class:`lbg_net.guidance.wheel.WheelGuidance` (modes none, constant, sg_vic, mg_vic).
Timer/trigger and staleness: :mod:`lbg_net.services.guidance_base`."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from lbg_net.bus.params import live_fields
from lbg_net.bus.messages import IMPEDANCE_PEDAL, IMPEDANCE_STEER, ROBOT_STATE, SETPOINTS, SIMILARITY, ULTRASONIC, \
    WHEEL_STATE
from lbg_net.control.laws import AxisReading, ObstacleView, WheelPedalObservation
from lbg_net.guidance.wheel import Mode, WheelGuidance, WheelGuidanceConfig
from lbg_net.services.guidance_base import GuidanceService, GuidanceTiming, output_of

STILL = AxisReading(0.0)


@dataclass(frozen=True)
class WheelGuidanceParams(GuidanceTiming):
    """``mode`` overrides ``wheel.mode``; ``wheel`` holds the laws' gains and limits."""

    mode: Mode = "none"
    wheel: WheelGuidanceConfig = WheelGuidanceConfig()


class WheelGuidanceService(GuidanceService):
    KIND = "wheel_guidance"
    Params = WheelGuidanceParams
    # the mode, the laws' gains and limits, staleness; not wheel.mode (``mode`` overrides it)
    LIVE_PARAMS = ("mode", "stale_s", *live_fields("wheel", WheelGuidanceConfig, exclude=("mode",)))

    def make_law(self, params: WheelGuidanceParams) -> WheelGuidance:
        return WheelGuidance(dataclasses.replace(params.wheel, mode=params.mode))

    def setup(self) -> None:
        self.law = self.make_law(self.params)
        self.sim_sub = self.bus.subscriber(SIMILARITY)
        self.sp_sub = self.bus.subscriber(SETPOINTS)
        self.wheel_sub = self.bus.subscriber(WHEEL_STATE, self.state_callback())
        self.echo_sub = self.bus.subscriber(ULTRASONIC)
        self.robot_sub = self.bus.subscriber(ROBOT_STATE)
        self.pubs = (self.bus.publisher(IMPEDANCE_STEER), self.bus.publisher(IMPEDANCE_PEDAL))

    def guide(self, now: float) -> None:
        stale = self.params.stale_s
        out = output_of(self.sim_sub.latest_if_fresh(stale, now), self.sp_sub.latest_if_fresh(stale, now))
        wheel = self.wheel_sub.latest_if_fresh(stale, now)
        echo = self.echo_sub.latest_if_fresh(stale, now)
        robot = self.robot_sub.latest_if_fresh(stale, now)
        if wheel is None:
            out = None  # no state to guide: zero gains
            steer = pedal = STILL
        else:
            steer = AxisReading(wheel.steer_rad, wheel.steer_rate_rad_s)
            pedal = AxisReading(wheel.pedal_rad, wheel.pedal_rate_rad_s)
        obstacle = ObstacleView(echo.distance_m, echo.angle_rad, echo.valid) if echo is not None else ObstacleView()
        speed = abs(robot.linear_m_s) if robot is not None else 0.0
        cs, cp = self.law.commands(now, self.next_seq(), out, WheelPedalObservation(steer, pedal, obstacle, speed))
        self.pubs[0].put(cs)
        self.pubs[1].put(cp)
