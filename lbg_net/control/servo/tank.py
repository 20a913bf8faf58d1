"""The energy tank of :mod:`lbg_net.control.passivity` as nopython code: the same
arithmetic, in the same order, as :class:`~lbg_net.control.passivity.EnergyTank`
(tests compare them to 1e-12).

Its parameters are four words of a renderer's limits record (``TANK_*`` offsets from
where :func:`write_tank_limits` put them); its level is one word of the active record,
which :func:`~lbg_net.control.servo.kernels.accept_axis` /
:func:`~lbg_net.control.servo.kernels.accept_stylus` never touch: a new command does
not refill the tank.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from lbg_net.control.servo import machine  # noqa: F401  (numba cache dir before the decorators)
from lbg_net.control.passivity import TankParams

#: offsets in the limits record: on (1/0), E_max (J), σ, servo period T (s), refill budget P (W)
TANK_ON, TANK_MAX, TANK_SIGMA, TANK_PERIOD, TANK_REFILL = range(5)
TANK_FIELDS = 5


def write_tank_limits(lim: np.ndarray, at: int, tank: TankParams | None, period_s: float) -> None:
    """Put ``tank`` (None: passivity off) for a servo period ``period_s`` into ``lim[at:at + TANK_FIELDS]``."""
    if not period_s > 0:
        raise ValueError(f"period_s must be > 0 (got {period_s})")
    on = tank is not None
    lim[at:at + TANK_FIELDS] = (1.0 if on else 0.0, tank.max_j if on else 0.0,
                                tank.refill_fraction if on else 0.0, period_s, tank.refill_w if on else 0.0)


def initial_level(tank: TankParams | None) -> float:
    return math.nan if tank is None else tank.initial_j


def init_tank_state(active: np.ndarray, at: int, tank: TankParams | None) -> None:
    """E(0) (NaN: no tank)."""
    active[at] = initial_level(tank)


@njit(nogil=True, cache=True)
def _scale(active, at, lim, la, e):
    level = min(lim[la + TANK_MAX], active[at] + lim[la + TANK_REFILL] * lim[la + TANK_PERIOD])
    if e <= 0.0:
        active[at] = min(lim[la + TANK_MAX], level - lim[la + TANK_SIGMA] * e)
        return 1.0
    if e <= level:
        active[at] = level - e
        return 1.0
    active[at] = 0.0
    return level / e


@njit(nogil=True, cache=True)
def tank_scalar(active, at, lim, la, torque, angle, rate):
    """The torque to render (see :meth:`EnergyTank.render_scalar`); level at
    ``active[at]``, parameters at ``lim[la:la + TANK_FIELDS]``; ``torque`` as is with the tank off."""
    if lim[la + TANK_ON] == 0.0:
        return torque
    if not (math.isfinite(angle) and math.isfinite(rate)):
        return 0.0
    return torque * _scale(active, at, lim, la, torque * rate * lim[la + TANK_PERIOD])


@njit(nogil=True, cache=True)
def tank_vector3(active, at, lim, la, out, x, v):
    """Scale the force ``out`` (3,) in place to what the tank lets through (see
    :meth:`EnergyTank.render_vector3`)."""
    if lim[la + TANK_ON] == 0.0:
        return
    if not math.isfinite(x[0] + x[1] + x[2] + v[0] + v[1] + v[2]):
        out[0] = out[1] = out[2] = 0.0
        return
    s = _scale(active, at, lim, la, (out[0] * v[0] + out[1] * v[1] + out[2] * v[2]) * lim[la + TANK_PERIOD])
    if s != 1.0:
        out[0] *= s
        out[1] *= s
        out[2] *= s
