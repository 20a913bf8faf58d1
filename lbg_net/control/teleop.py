"""Teleoperation mapping: steering angle -> heading rate, pedal angle -> forward speed."""

from __future__ import annotations

import math
from dataclasses import dataclass

from lbg_net.bus.config import positive


@dataclass(frozen=True)
class TeleopMapping:
    """ω = clamp(steer_gain·θ_s), v = clamp(pedal_gain·θ_p); a dead band on each
    input ignores sensor noise around rest. Gains in (rad/s)/rad and (m/s)/rad."""

    steer_gain: float = 1.2
    pedal_gain: float = 1.6
    max_angular_rad_s: float = 1.8
    max_linear_m_s: float = 0.55
    steer_deadband_rad: float = 0.005
    pedal_deadband_rad: float = 0.005
    reverse: bool = False

    def __post_init__(self) -> None:
        for name in ("steer_gain", "pedal_gain", "max_angular_rad_s", "max_linear_m_s"):
            positive(name, getattr(self, name))

    def drive(self, steer_rad: float, pedal_rad: float) -> tuple[float, float]:
        """(linear m/s, angular rad/s); non-finite inputs give (0, 0)."""
        if not (math.isfinite(steer_rad) and math.isfinite(pedal_rad)):
            return 0.0, 0.0
        s = 0.0 if abs(steer_rad) < self.steer_deadband_rad else steer_rad
        p = 0.0 if abs(pedal_rad) < self.pedal_deadband_rad else pedal_rad
        v = self.pedal_gain * p
        v = min(max(v, -self.max_linear_m_s if self.reverse else 0.0), self.max_linear_m_s)
        w = min(max(self.steer_gain * s, -self.max_angular_rad_s), self.max_angular_rad_s)
        return v, w

    def steer_for(self, angular_rad_s: float) -> float:
        return angular_rad_s / self.steer_gain

    def pedal_for(self, linear_m_s: float) -> float:
        return linear_m_s / self.pedal_gain
