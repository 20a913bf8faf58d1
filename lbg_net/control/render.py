"""Local impedance rendering: what a device does with an impedance command at its
servo rate. No network hop sits inside this: the command arrives asynchronously,
the servo loop only reads the latest one.

Fade-out: a command is valid for ``valid_until_s - stamp_s`` seconds after it was
*received* (so clocks of different hosts never need to agree); after that the
torque ramps linearly to zero over ``fade_s`` and stays zero until a new command.
"""

from __future__ import annotations

import math

from lbg_net.control.limits import AxisLimits, clamp_scalar_force
from lbg_net.messages import ImpedanceCommand


class ImpedanceRenderer:
    """Renders the latest :class:`ImpedanceCommand` for one axis."""

    def __init__(self, limits: AxisLimits, fade_s: float = 0.01):
        self.limits = limits
        self.fade_s = fade_s
        self._cmd: ImpedanceCommand | None = None
        self._expires_s = -math.inf
        self.last_torque = 0.0

    def set_command(self, cmd: ImpedanceCommand, received_s: float) -> None:
        lim = self.limits
        valid_for = max(0.0, cmd.valid_until_s - cmd.stamp_s)
        self._cmd = ImpedanceCommand(
            seq=cmd.seq, stamp_s=cmd.stamp_s, axis=cmd.axis,
            stiffness=min(cmd.stiffness, lim.k_max),
            damping=min(cmd.damping, lim.b_max),
            setpoint_rad=cmd.setpoint_rad, setpoint_rate_rad_s=cmd.setpoint_rate_rad_s,
            force_limit=min(cmd.force_limit, lim.force_max),
            valid_until_s=cmd.valid_until_s,
        )
        self._expires_s = received_s + valid_for

    def clear(self) -> None:
        self._cmd = None
        self._expires_s = -math.inf

    def fade_gain(self, now: float) -> float:
        """1 while the command is valid, ramping to 0 over ``fade_s`` after it expires."""
        if self._cmd is None:
            return 0.0
        over = now - self._expires_s
        if over <= 0.0:
            return 1.0
        if over >= self.fade_s:
            return 0.0
        return 1.0 - over / self.fade_s

    def torque(self, angle: float, rate: float, now: float) -> float:
        cmd = self._cmd
        gain = self.fade_gain(now)
        if cmd is None or gain == 0.0:
            self.last_torque = 0.0
            return 0.0
        raw = -cmd.stiffness * (angle - cmd.setpoint_rad) - cmd.damping * (rate - cmd.setpoint_rate_rad_s)
        self.last_torque = clamp_scalar_force(gain * raw, cmd.force_limit)
        return self.last_torque
