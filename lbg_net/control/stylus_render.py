"""Local path-guidance rendering for a haptic stylus, at the device's servo rate.

Renders the latest :class:`~lbg_net.bus.messages.StylusImpedanceCommand` (eq. 9/16 plus
a damping term):

    f = -K (x - x_d) - B ẋ,    x_d = closest point of the command's polyline to x,

then scales ``f`` to at most ``min(force_limit, device peak force)`` keeping its
direction. K and B are clipped to the device's ``k_max`` / ``b_max``.

The closest point is :meth:`lbg_net.control.paths.Polyline.closest` (vectorised
over the segments; about 20 µs for a 32-point path, 2 % of a 1 kHz cycle).

Validity and fade-out are the ones every device uses
(:class:`lbg_net.control.render.CommandClock`, :func:`~lbg_net.control.render.fade_gain`):
a command is valid until its ``valid_until_s`` on the device's clock (at most
``max_valid_s`` after it arrived), then the force ramps to zero over ``fade_s``.

Passivity: the force then passes an energy tank
(:class:`~lbg_net.control.passivity.EnergyTank`, default
:data:`~lbg_net.control.passivity.STYLUS_TANK`; ``tank=None``: the law as is).

Threading: :meth:`StylusRenderer.set_command` may run on the bus thread while
:meth:`StylusRenderer.force` runs in the servo loop; the whole command state is one
immutable object swapped in a single assignment, so the loop never sees half of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lbg_net.control.limits import PHANTOM_OMNI, StylusLimits, clamp_force_vector
from lbg_net.control.passivity import STYLUS_TANK, EnergyTank, TankParams, tank_level
from lbg_net.control.paths import Polyline
from lbg_net.control.render import MAX_VALID_S, CommandClock, fade_gain
from lbg_net.bus.messages import StylusImpedanceCommand


def path_points(cmd: StylusImpedanceCommand) -> np.ndarray:
    """The command's polyline as an (n, 3) array; ValueError if it is empty, not a
    multiple of 3 long, or not finite."""
    flat = np.asarray(cmd.path_m, dtype=float)
    if flat.size == 0 or flat.size % 3:
        raise ValueError(f"path_m must hold n >= 1 points of 3 coordinates (got {flat.size} numbers)")
    if not np.all(np.isfinite(flat)):
        raise ValueError("path_m must be finite")
    return flat.reshape(-1, 3)


@dataclass(frozen=True)
class _Active:
    path: Polyline
    stiffness: float      # N/m, after the device limit
    damping: float        # N·s/m, after the device limit
    force_limit: float    # N, min(command, device peak)
    expires_s: float      # local time the command stops being valid


class StylusRenderer:
    """Renders the latest stylus impedance command for one device.

    Parameters
    ----------
    limits : StylusLimits, the device's limits (default Phantom Omni: 222 N/m, 3.3 N)
    fade_s : float, s, ramp to zero after a command expires
    max_valid_s : float, s, longest a command is rendered after it arrived
    tank : TankParams or None, the energy tank (None: no passivity control)
    period_s : float, s, the servo period the tank accounts each cycle at
    """

    def __init__(self, limits: StylusLimits = PHANTOM_OMNI, fade_s: float = 0.02, max_valid_s: float = MAX_VALID_S,
                 tank: TankParams | None = STYLUS_TANK, period_s: float = 0.001):
        self.limits = limits
        self.fade_s = fade_s
        self.clock = CommandClock(max_valid_s)
        self.tank = None if tank is None else EnergyTank(tank, period_s)
        self._active: _Active | None = None
        #: x_d of the last :meth:`force` call (NaN when nothing was rendered)
        self.last_target = np.full(3, np.nan)
        self.last_force = np.zeros(3)

    def set_command(self, cmd: StylusImpedanceCommand, received_s: float) -> None:
        """Swap in ``cmd`` (received at local monotonic time ``received_s``).

        Raises ValueError for a malformed path; the previous command then stays."""
        path = Polyline(path_points(cmd))
        lim = self.limits
        expires = self.clock.expiry(cmd.stamp_s, max(cmd.valid_until_s, cmd.stamp_s), received_s)
        self._active = _Active(
            path=path,
            stiffness=lim.clamp_stiffness(cmd.stiffness),
            damping=lim.clamp_damping(cmd.damping),
            force_limit=min(max(cmd.force_limit, 0.0), lim.force_peak),
            expires_s=expires,
        )

    def clear(self) -> None:
        """Forget the command: zero force until the next one."""
        self._active = None

    def set_limits(self, limits: StylusLimits) -> None:
        """Render within ``limits`` from the next cycle (the device's live force ceiling,
        docs/parameters.md): a lower ``force_peak`` holds for the current command at once
        (clamped every cycle), a higher one from the next command. One reference swap."""
        self.limits = limits

    @property
    def has_command(self) -> bool:
        return self._active is not None

    def fade_gain(self, now: float) -> float:
        active = self._active
        return 0.0 if active is None else fade_gain(active.expires_s, self.fade_s, now)

    @property
    def tank_j(self) -> float:
        """Energy left in the tank (J); NaN without one."""
        return tank_level(self.tank)

    def force(self, x: np.ndarray, v: np.ndarray, now: float) -> np.ndarray:
        """Guidance force (N, (3,)) at tool position ``x`` (m) and velocity ``v`` (m/s).

        Zero without a valid command, after the fade, or for a non-finite ``x``/``v``;
        never NaN."""
        active = self._active
        gain = 0.0 if active is None else fade_gain(active.expires_s, self.fade_s, now)
        x = np.asarray(x, dtype=float)
        v = np.asarray(v, dtype=float)
        # one scalar check for NaN/inf in either (a sum is non-finite if any term is)
        if gain == 0.0 or not math.isfinite(float(x.sum() + v.sum())):
            self.last_target = np.full(3, np.nan)
            force = np.zeros(3)
        else:
            target = active.path.closest(x).point
            raw = -active.stiffness * (x - target) - active.damping * v
            self.last_target = target
            force = clamp_force_vector(gain * raw, active.force_limit)
            peak = self.limits.force_peak
            if peak < active.force_limit:   # a live lower peak holds for this command too (as in the kernel)
                force = clamp_force_vector(force, peak)
        self.last_force = force if self.tank is None else self.tank.render_vector3(force, x, v)
        return self.last_force
