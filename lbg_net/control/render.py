"""Local impedance rendering: what a device does with an impedance command at its
servo rate. No network hop sits inside this: the command arrives asynchronously,
the servo loop only reads the latest one.

Validity, on the device's own clock (:class:`CommandClock`): a command is valid
until its ``valid_until_s`` converted to the device's clock, never longer than
``max_valid_s`` after it arrived; after that the torque ramps linearly to zero over
``fade_s`` and stays zero until a new command (``valid_until_s = inf``, which only
an in-process caller can pass, means "until replaced"). So a dead or hung sender's force is
gone ``fade_s`` (+ one servo cycle) after the validity it promised ran out, however
late its last command was delivered and whatever horizon it claimed.

The conversion uses the smallest ``received - stamp`` seen over the last second:
the sender's clock offset plus the fastest delivery. Clocks of different hosts
never need to agree, and a command that arrives late (a stalled sender, a queue)
is not valid any longer than one that came on time — the old rule, validity
counted from arrival, let the force outlive the promise by the delivery delay.
"""

from __future__ import annotations

import math

from lbg_net.control.limits import AxisLimits, clamp_scalar_force
from lbg_net.control.passivity import WHEEL_TANK, EnergyTank, TankParams, tank_level
from lbg_net.bus.messages import ImpedanceCommand

#: no command is rendered longer than this after it arrived, whatever it claims (s)
MAX_VALID_S = 1.0
#: the clock offset is the minimum over one to two of these windows (s)
OFFSET_WINDOW_S = 1.0


class CommandClock:
    """When a sender's command stops being valid, on this device's clock.

    ``offset_s`` is the smallest ``received_s - stamp_s`` over the last
    ``window_s``..``2 window_s`` (two buckets, O(1) per command): the sender's clock
    offset plus the fastest delivery. Only a smaller offset can enter at once, so a
    late command cannot stretch validity; a sender whose clock jumps back (a
    restarted host) sees its commands expire early for at most two windows — no
    force, never a longer one. (A replay slower than real time makes the stamps
    fall behind; its commands then expire early too.)
    """

    def __init__(self, max_valid_s: float = MAX_VALID_S, window_s: float = OFFSET_WINDOW_S):
        if not max_valid_s > 0 or not window_s > 0:
            raise ValueError(f"max_valid_s and window_s must be > 0 (got {max_valid_s}, {window_s})")
        self.max_valid_s = max_valid_s
        self.window_s = window_s
        self._current = math.inf
        self._previous = math.inf
        self._bucket_start = -math.inf
        self.offset_s = math.inf

    def expiry(self, stamp_s: float, valid_until_s: float, received_s: float) -> float:
        """Local time (s) at which a command stamped ``stamp_s`` with ``valid_until_s``
        (sender's clock), received at local ``received_s``, expires."""
        since = received_s - self._bucket_start
        if since >= self.window_s:
            # after a silence of two windows the old minimum says nothing about the sender
            self._previous = self._current if since < 2 * self.window_s else math.inf
            self._current = math.inf
            self._bucket_start = received_s
        self._current = min(self._current, received_s - stamp_s)
        self.offset_s = min(self._current, self._previous)
        # valid_until_s + offset_s <= received_s + (valid_until_s - stamp_s): never later than
        # the duration counted from arrival
        if math.isinf(valid_until_s):
            # "until replaced": only an in-process owner of the device (a lock-step
            # simulation) can say so; the bus codec rejects non-finite values
            return math.inf
        return min(valid_until_s + self.offset_s, received_s + self.max_valid_s)


def fade_gain(expires_s: float, fade_s: float, now: float) -> float:
    """1 until ``expires_s``, then a linear ramp to 0 over ``fade_s``."""
    over = now - expires_s
    if over <= 0.0:
        return 1.0
    if over >= fade_s:
        return 0.0
    return 1.0 - over / fade_s


class ImpedanceRenderer:
    """Renders the latest :class:`ImpedanceCommand` for one axis.

    Passivity: with ``tank`` (default :data:`~lbg_net.control.passivity.WHEEL_TANK`)
    the torque passes an :class:`~lbg_net.control.passivity.EnergyTank` sized for a
    servo period ``period_s``; ``tank=None`` renders the law as is. The tank lives as
    long as the renderer: a new command or :meth:`clear` does not refill it.

    Threading: :meth:`set_command` may run on the bus thread while :meth:`torque`
    runs in the servo loop; the command and its expiry are one tuple swapped in a
    single assignment, so the loop never pairs a new command with an old expiry."""

    def __init__(self, limits: AxisLimits, fade_s: float = 0.01, max_valid_s: float = MAX_VALID_S,
                 tank: TankParams | None = WHEEL_TANK, period_s: float = 0.002):
        if not fade_s >= 0:
            raise ValueError(f"fade_s must be >= 0 (got {fade_s})")
        self.limits = limits
        self.fade_s = fade_s
        self.clock = CommandClock(max_valid_s)
        self.tank = None if tank is None else EnergyTank(tank, period_s)
        self._active: tuple[ImpedanceCommand, float] | None = None
        self.last_torque = 0.0

    def set_command(self, cmd: ImpedanceCommand, received_s: float) -> None:
        lim = self.limits
        clamped = ImpedanceCommand(
            seq=cmd.seq, stamp_s=cmd.stamp_s, axis=cmd.axis,
            stiffness=min(cmd.stiffness, lim.k_max),
            damping=min(cmd.damping, lim.b_max),
            setpoint_rad=cmd.setpoint_rad, setpoint_rate_rad_s=cmd.setpoint_rate_rad_s,
            force_limit=min(cmd.force_limit, lim.force_max),
            valid_until_s=cmd.valid_until_s,
        )
        self._active = (clamped, self.clock.expiry(cmd.stamp_s, max(cmd.valid_until_s, cmd.stamp_s), received_s))

    def clear(self) -> None:
        self._active = None

    def set_limits(self, limits: AxisLimits) -> None:
        """Render within ``limits`` from the next cycle (a device's live torque ceiling,
        docs/parameters.md): a lower force ceiling holds for the current command at once
        (it is clamped every cycle), a higher one from the next command; gains are clipped
        to the new ``k_max``/``b_max`` from the next command. One reference swap (any thread)."""
        self.limits = limits

    @property
    def expires_s(self) -> float:
        """Local time at which the current command expires (-inf without one)."""
        active = self._active
        return -math.inf if active is None else active[1]

    def fade_gain(self, now: float) -> float:
        """1 while the command is valid, ramping to 0 over ``fade_s`` after it expires."""
        active = self._active
        return 0.0 if active is None else fade_gain(active[1], self.fade_s, now)

    @property
    def tank_j(self) -> float:
        """Energy left in the tank (J); NaN without one."""
        return tank_level(self.tank)

    def torque(self, angle: float, rate: float, now: float) -> float:
        active = self._active
        gain = 0.0 if active is None else fade_gain(active[1], self.fade_s, now)
        torque = 0.0
        if gain != 0.0:
            cmd = active[0]
            raw = -cmd.stiffness * (angle - cmd.setpoint_rad) - cmd.damping * (rate - cmd.setpoint_rate_rad_s)
            # the device's ceiling again, every cycle: a live lower one holds for this command too
            torque = clamp_scalar_force(clamp_scalar_force(gain * raw, cmd.force_limit), self.limits.force_max)
        if self.tank is not None:
            torque = self.tank.render_scalar(torque, angle, rate)
        self.last_torque = torque
        return torque
