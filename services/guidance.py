"""Guidance service: inference output (+ the robot's view of obstacles, or the
stylus position) -> impedance commands at 50 Hz, each valid for ``valid_for_s``.

``trigger: state`` computes and sends the commands from each device state sample as it
arrives instead (the device's own rate, lowest latency); the timer then does nothing, and
when the device stops publishing no commands are sent, so they expire on the device.

``device: wheel`` runs :class:`lbg_net.guidance.wheel.WheelGuidance` (none, constant,
sg_vic, mg_vic); ``device: stylus`` runs
:class:`lbg_net.guidance.stylus.StylusGuidance` (none, constant, hmm, hcrf).
Similarity and set-points older than ``stale_s`` count as absent: the learned
modes then send zero gains. Commands expire on the device, so a dead guidance
service means no force.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any, Literal

from lbg_net.guidance.wheel import WheelGuidance, WheelGuidanceConfig
from lbg_net.guidance.inference import InferenceOutput
from lbg_net.bus.messages import (IMPEDANCE_PEDAL, IMPEDANCE_STEER, IMPEDANCE_STYLUS, ROBOT_STATE, SETPOINTS, SIMILARITY,
                              STYLUS_STATE, ULTRASONIC, WHEEL_STATE)
from lbg_net.bus.runtime import Service


WHEEL_MODES = ("none", "constant", "sg_vic", "mg_vic")
STYLUS_MODES = ("none", "constant", "hmm", "hcrf")


@dataclass(frozen=True)
class GuidanceParams:
    mode: Literal["none", "constant", "sg_vic", "mg_vic", "hmm", "hcrf"] = "none"
    device: Literal["wheel", "stylus"] = "wheel"
    rate_hz: float = 50.0
    stale_s: float = 0.1
    trigger: Literal["timer", "state"] = "timer"
    wheel: WheelGuidanceConfig = WheelGuidanceConfig()
    stylus: dict[str, Any] | None = None  # StylusGuidanceConfig, validated in setup (module loaded lazily)

    def __post_init__(self) -> None:
        modes = WHEEL_MODES if self.device == "wheel" else STYLUS_MODES
        if self.mode not in modes:
            raise ValueError(f"mode {self.mode!r} is not a {self.device} mode (known: {', '.join(modes)})")


def output_of(sim, sp) -> InferenceOutput | None:
    if sim is None:
        return None
    setpoints = {}
    if sp is not None:
        setpoints = {"steer": (sp.steer_rad, sp.steer_rate_rad_s), "pedal": (sp.pedal_rad, sp.pedal_rate_rad_s)}
    return InferenceOutput(sim.models, sim.scores, sim.stiffness, sim.damping, setpoints)


class GuidanceService(Service):
    KIND = "guidance"
    Params = GuidanceParams
    SEGMENT = "guidance"

    def setup(self) -> None:
        p = self.params
        self.sim_sub = self.bus.subscriber(SIMILARITY)
        if p.device == "wheel":
            self.law = WheelGuidance(dataclasses.replace(p.wheel, mode=p.mode))
            self.sp_sub = self.bus.subscriber(SETPOINTS)
            self.wheel_sub = self.bus.subscriber(WHEEL_STATE, self._on_state if p.trigger == "state" else None)
            self.echo_sub = self.bus.subscriber(ULTRASONIC)
            self.robot_sub = self.bus.subscriber(ROBOT_STATE)
            self.pubs = (self.bus.publisher(IMPEDANCE_STEER), self.bus.publisher(IMPEDANCE_PEDAL))
        else:
            from lbg_net.bus.config import build
            from lbg_net.guidance.stylus import StylusGuidance, StylusGuidanceConfig

            self.law = StylusGuidance(build(StylusGuidanceConfig, {**(p.stylus or {}), "mode": p.mode},
                                            key="params.stylus"))
            self.stylus_sub = self.bus.subscriber(STYLUS_STATE, self._on_state if p.trigger == "state" else None)
            self.stylus_pub = self.bus.publisher(IMPEDANCE_STYLUS)

    def step(self, now: float) -> None:
        if self.params.trigger == "timer":
            self._guide(now)

    def _on_state(self, _msg) -> None:
        # runs on the subscriber's callback thread, after the sample became its latest
        self._guide(time.monotonic())

    def _guide(self, now: float) -> None:
        p = self.params
        sim = self.sim_sub.latest_if_fresh(p.stale_s, now)
        if p.device == "stylus":
            cmd = self.law.command(now, self.next_seq(), output_of(sim, None),
                                   self.stylus_sub.latest_if_fresh(p.stale_s, now))
            if cmd is not None:
                self.stylus_pub.put(cmd)
            return
        out = output_of(sim, self.sp_sub.latest_if_fresh(p.stale_s, now))
        wheel = self.wheel_sub.latest_if_fresh(p.stale_s, now)
        echo = self.echo_sub.latest_if_fresh(p.stale_s, now)
        robot = self.robot_sub.latest_if_fresh(p.stale_s, now)
        if wheel is None:
            out = None  # no state to guide: zero gains
            steer = pedal = (0.0, 0.0)
        else:
            steer, pedal = (wheel.steer_rad, wheel.steer_rate_rad_s), (wheel.pedal_rad, wheel.pedal_rate_rad_s)
        valid = echo is not None and echo.valid
        speed = abs(robot.linear_m_s) if robot is not None else 0.0
        cs, cp = self.law.commands(now, self.next_seq(), out, steer, pedal,
                                   echo.distance_m if echo else float("nan"), echo.angle_rad if echo else 0.0,
                                   valid, speed)
        self.pubs[0].put(cs)
        self.pubs[1].put(cp)
