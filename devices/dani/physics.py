"""DaNI skid-steer robot kinematics (eq. 32-34) and its simulated body in a world.

v = r(ω_l + ω_r)/2,  φ̇ = r(−ω_l + ω_r)/(αB), with r the wheel radius, B the track
width and α ≥ 1 the expansion factor that accounts for skidding. The inverse maps a
drive command (v, φ̇) to wheel speeds, clamped to the motors' limit with the ratio
kept so the robot keeps its curvature when it saturates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lbg_net.config import positive
from lbg_net.devices.dani.world import Echo, Ultrasonic, UltrasonicParams, World


@dataclass(frozen=True)
class SkidSteerParams:
    """Defaults are the DaNI 2.0: 0.05 m wheels, 0.37 m track, α = 1.5."""

    wheel_radius_m: float = 0.05
    track_width_m: float = 0.37
    expansion: float = 1.5
    max_wheel_rad_s: float = 14.0

    def __post_init__(self) -> None:
        positive("wheel_radius_m", self.wheel_radius_m)
        positive("track_width_m", self.track_width_m)
        if self.expansion < 1.0:
            raise ValueError(f"expansion must be >= 1 (got {self.expansion})")
        positive("max_wheel_rad_s", self.max_wheel_rad_s)


def body_velocity(p: SkidSteerParams, left: float, right: float) -> tuple[float, float]:
    """(v m/s, φ̇ rad/s) from wheel speeds (rad/s), eq. 32-34."""
    r = p.wheel_radius_m
    return r * (left + right) / 2.0, r * (right - left) / (p.expansion * p.track_width_m)


def wheel_speeds(p: SkidSteerParams, v: float, omega: float) -> tuple[float, float]:
    """Inverse of :func:`body_velocity`, saturated at ``max_wheel_rad_s`` keeping the ratio."""
    r = p.wheel_radius_m
    half = omega * p.expansion * p.track_width_m / 2.0
    left, right = (v - half) / r, (v + half) / r
    peak = max(abs(left), abs(right))
    if not math.isfinite(peak):
        return 0.0, 0.0
    if peak > p.max_wheel_rad_s:
        scale = p.max_wheel_rad_s / peak
        left, right = left * scale, right * scale
    return left, right


@dataclass(frozen=True)
class SimRobotParams:
    world: str = ""  # path of the world YAML (resolved by the driver)
    kinematics: SkidSteerParams = SkidSteerParams()
    ultrasonic: UltrasonicParams = UltrasonicParams()
    wheel_time_constant_s: float = 0.05  # first-order motor response
    seed: int = 0


class SimRobotBody:
    """The simulated robot: integrates wheel commands, senses, detects collisions.

    Collisions are counted as contact events (rising edges); the robot passes
    through obstacles rather than sticking, so a run always ends and the count stays
    comparable across operators (the thesis reports the share of runs/obstacles hit)."""

    def __init__(self, world: World, params: SimRobotParams):
        self.world = world
        self.p = params
        self.sensor = Ultrasonic(params.ultrasonic, np.random.default_rng(params.seed))
        self.x, self.y, self.heading = world.spec.start
        self.left = self.right = 0.0
        self.cmd_left = self.cmd_right = 0.0
        self.collision = False
        self.collisions = 0
        self.finished = False
        self.closeness_sum = 0.0
        self.closeness_n = 0

    def command(self, left: float, right: float) -> None:
        lim = self.p.kinematics.max_wheel_rad_s
        self.cmd_left = min(max(left, -lim), lim) if math.isfinite(left) else 0.0
        self.cmd_right = min(max(right, -lim), lim) if math.isfinite(right) else 0.0

    def step(self, dt: float) -> None:
        a = min(1.0, dt / self.p.wheel_time_constant_s)
        self.left += a * (self.cmd_left - self.left)
        self.right += a * (self.cmd_right - self.right)
        v, w = body_velocity(self.p.kinematics, self.left, self.right)
        self.heading += w * dt
        self.x += v * math.cos(self.heading) * dt
        self.y += v * math.sin(self.heading) * dt
        hit = self.world.collides(np.array([self.x, self.y]))
        if hit and not self.collision:
            self.collisions += 1
        self.collision = hit
        if not self.finished and self.x >= self.world.spec.goal_x_m:
            self.finished = True

    def sense(self) -> Echo:
        echo = self.sensor.read(self.world, self.x, self.y, self.heading)
        if echo.valid and not self.finished:
            self.closeness_sum += echo.distance_m
            self.closeness_n += 1
        return echo

    @property
    def velocity(self) -> tuple[float, float]:
        return body_velocity(self.p.kinematics, self.left, self.right)
