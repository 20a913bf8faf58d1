"""Device safety limits: every guidance law ends here.

Each rendered axis (steering wheel, gas pedal, one stylus) has a ceiling on the
stiffness, the damping and the force it may be asked to render.  The clamps in
this module are the last step of every law in :mod:`lbg_net.control.laws`:

* gains are clipped to ``[0, k_max]`` / ``[0, b_max]`` (a negative gain would
  push the operator away from the set-point and can make the coupling active);
* forces are clipped to ``[-force_max, force_max]``; a force vector is scaled
  down as a whole so its direction is kept;
* anything non-finite (NaN, +-inf) becomes 0 -- a broken input must never reach
  a motor as a full-scale command.

Units follow the axis: N/m, N*s/m and N for a translational axis; N*m/rad,
N*m*s/rad and N*m (or N at the wheel rim, eq. 30) for a rotary one.  The limits
only have to be consistent with the gains the law is fed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from lbg_net.errors import ConfigError

# Phantom Omni / Geomagic Touch figures used in the thesis (ch. 2, 3).
PHANTOM_OMNI_PEAK_FORCE_N = 3.3
PHANTOM_OMNI_CONTINUOUS_FORCE_N = 0.88
# 0-222 N/m was the experimentally verified stable range (ch. 2.4.1, 3.3.2);
# the passivity bound for a Phantom 1.0 is 1015 N/m.
PHANTOM_STIFFNESS_MAX_N_PER_M = 222.0
PHANTOM_PASSIVITY_BOUND_N_PER_M = 1015.0
# Not given in the thesis: a conservative default.  Prefer the value the
# OpenHaptics driver reports (HD_NOMINAL_MAX_DAMPING) when one is available.
PHANTOM_DAMPING_MAX_DEFAULT_NS_PER_M = 2.0


def _check_limit(name: str, value: float) -> None:
    if not (np.isfinite(value) and value >= 0.0):
        raise ConfigError(f"must be a finite number >= 0 (got {value!r})", key=name)


def clamp_gain(value: float, upper: float) -> float:
    """Clip a stiffness or damping gain to ``[0, upper]``; non-finite -> 0."""
    value = float(value)
    if not math.isfinite(value):  # math, not numpy: ~10x cheaper on a float, every servo cycle
        return 0.0
    return min(max(value, 0.0), upper)


def clamp_scalar_force(value: float, force_max: float) -> float:
    """Clip a scalar force/torque to ``[-force_max, force_max]``; non-finite -> 0."""
    value = float(value)
    if not math.isfinite(value):
        return 0.0
    return min(max(value, -force_max), force_max)


def clamp_force_vector(force: np.ndarray, force_max: float) -> np.ndarray:
    """Scale a force vector so ``|f| <= force_max``, keeping its direction.

    A vector with any non-finite component becomes the zero vector.

    Parameters
    ----------
    force : array-like, shape (D,)

    Returns
    -------
    ndarray, shape (D,), a new float array
    """
    f = np.array(force, dtype=float, copy=True).reshape(-1)
    if not np.isfinite(f).all():  # the method, not np.all(): this runs up to 3 times a servo cycle
        return np.zeros_like(f)
    norm = math.sqrt(float(f.dot(f)))  # what np.linalg.norm computes for a vector, without its dispatch
    if norm > force_max:
        f *= force_max / norm
    return f


@dataclass(frozen=True)
class AxisLimits:
    """Limits of one rendered axis (wheel, pedal, or one stylus direction).

    Attributes
    ----------
    k_max : float
        Largest stiffness the axis may render (N/m or N*m/rad).
    b_max : float
        Largest damping (N*s/m or N*m*s/rad).
    force_max : float
        Largest force/torque magnitude (N or N*m).
    """

    k_max: float
    b_max: float
    force_max: float

    def __post_init__(self) -> None:
        for name in ("k_max", "b_max", "force_max"):
            _check_limit(name, getattr(self, name))

    def clamp_stiffness(self, k: float) -> float:
        return clamp_gain(k, self.k_max)

    def clamp_damping(self, b: float) -> float:
        return clamp_gain(b, self.b_max)

    def clamp_force(self, f: float) -> float:
        return clamp_scalar_force(f, self.force_max)

    def with_force_max(self, force_max: float) -> AxisLimits:
        return dataclasses.replace(self, force_max=force_max)


@dataclass(frozen=True)
class StylusLimits:
    """Limits of a 3-DOF force-feedback stylus; defaults are the thesis's Phantom Omni.

    ``force_peak`` (3.3 N) is the instantaneous ceiling every law clamps to.
    ``force_continuous`` (0.88 N) is the nominal continuous force; it is kept
    here so a device driver can budget sustained output (e.g. a thermal
    model), but the laws only enforce the peak, as the thesis did.

    Attributes
    ----------
    k_max : float, N/m (222)
    b_max : float, N*s/m (not in the thesis; see PHANTOM_DAMPING_MAX_DEFAULT_NS_PER_M)
    force_peak : float, N (3.3)
    force_continuous : float, N (0.88)
    """

    k_max: float = PHANTOM_STIFFNESS_MAX_N_PER_M
    b_max: float = PHANTOM_DAMPING_MAX_DEFAULT_NS_PER_M
    force_peak: float = PHANTOM_OMNI_PEAK_FORCE_N
    force_continuous: float = PHANTOM_OMNI_CONTINUOUS_FORCE_N

    def __post_init__(self) -> None:
        for name in ("k_max", "b_max", "force_peak", "force_continuous"):
            _check_limit(name, getattr(self, name))
        if self.force_continuous > self.force_peak:
            raise ConfigError(
                f"must not exceed force_peak={self.force_peak} (got {self.force_continuous})",
                key="force_continuous",
            )

    def clamp_stiffness(self, k: float) -> float:
        return clamp_gain(k, self.k_max)

    def clamp_damping(self, b: float) -> float:
        return clamp_gain(b, self.b_max)

    def clamp_force(self, force: np.ndarray) -> np.ndarray:
        """Scale a force vector to at most ``force_peak``; NaN anywhere -> zero vector."""
        return clamp_force_vector(force, self.force_peak)

    def with_force_peak(self, force_peak: float) -> StylusLimits:
        """The same limits with a lower (or restored) peak; the continuous force follows it down."""
        return dataclasses.replace(self, force_peak=force_peak,
                                   force_continuous=min(self.force_continuous, force_peak))

    def axis(self) -> AxisLimits:
        """The same limits seen as one scalar axis (peak force)."""
        return AxisLimits(k_max=self.k_max, b_max=self.b_max, force_max=self.force_peak)


PHANTOM_OMNI = StylusLimits()


def live_ceiling(name: str, value: float | None, hardware_max: float, unit: str) -> float:
    """A live output ceiling (docs/parameters.md) checked against the device's own maximum:
    ``value``, or the maximum for None. ValueError in the config loader's words otherwise
    (``NAME must be in [0, MAX] (got V)``): a live setting lowers the device's clamp, never
    raises it."""
    if value is None:
        return float(hardware_max)
    v = float(value)
    if not (math.isfinite(v) and 0.0 <= v <= hardware_max):
        raise ValueError(f"{name} must be in [0, {hardware_max:g}] (got {value!r}; {hardware_max:g} {unit} "
                         "is the device's maximum)")
    return v


class EstopLatchable:
    """Mixin of a device driver with an e-stop latch (:mod:`lbg_net.bus.estop`): while
    :attr:`estop_latched`, the role's base class sends zero output whatever it is asked,
    and a compiled servo loop (``servo_loop.set_estop``) zeroes inside its kernel.
    Setting it is one store per flag, safe from any thread."""

    estop_latched: bool = False

    def set_estop(self, latched: bool) -> None:
        self.estop_latched = bool(latched)
        loop = getattr(self, "servo_loop", None)
        if loop is not None:
            loop.set_estop(self.estop_latched)
