"""Skid-steer robot kinematics (eq. 32-34), shared by the robot drivers, the robot
proxy and the simulated robot body.

v = r(ω_l + ω_r)/2,  φ̇ = r(−ω_l + ω_r)/(αB), with r the wheel radius, B the track
width and α ≥ 1 the expansion factor that accounts for skidding. The inverse maps a
drive command (v, φ̇) to wheel speeds, clamped to the motors' limit with the ratio
kept so the robot keeps its curvature when it saturates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from lbg_net.bus.config import positive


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
