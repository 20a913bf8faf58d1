"""Simulated 3-DoF haptic stylus: eq. 3, f_h + f_hg = M ẍ + D ẋ, integrated at the
servo rate.

M and D are diagonal (positive, per axis). Each step holds the forces constant
(zero-order hold, as a real servo loop does) and integrates the mass-damper
exactly for that step:

    v⁺ = v∞ + (v - v∞) e^(-D dt/M),   x⁺ = x + v∞ dt + (v - v∞) (M/D) (1 - e^(-D dt/M)),

with v∞ = f/D the terminal velocity; so free motion decays exactly as
e^(-D t/M) and a steady force reaches f/D whatever dt. Springs (the operator's arm,
the guidance) act through the force the service computes each cycle.

The workspace is a box (default: the Phantom Omni's 160 × 120 × 70 mm); the tool
stops at its walls (inelastic: the velocity into the wall is zeroed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lbg_net.bus.config import positive
from lbg_net.bus.messages import StylusImpedanceCommand
from lbg_net.control.limits import StylusLimits
from lbg_net.control.passivity import STYLUS_TANK, TankParams
from lbg_net.control.stylus_render import StylusRenderer

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class SimStylusParams:
    mass_kg: Vec3 = (0.08, 0.08, 0.08)              # M: apparent mass of linkage + MIS tool
    damping_ns_m: Vec3 = (1.0, 1.0, 1.0)            # D: viscous friction of the linkage
    workspace_lo_m: Vec3 = (-0.08, -0.06, -0.035)
    workspace_hi_m: Vec3 = (0.08, 0.06, 0.035)
    start_m: Vec3 = (0.0, 0.0, 0.0)
    force_peak_n: float = 3.3                       # Phantom Omni nominal max force
    force_continuous_n: float = 0.88
    stiffness_max_n_m: float = 222.0                # stable range used in the thesis
    damping_max_ns_m: float = 2.0

    def __post_init__(self) -> None:
        for name in ("mass_kg", "damping_ns_m"):
            for v in getattr(self, name):
                positive(name, v)
        lo, hi, x0 = map(np.asarray, (self.workspace_lo_m, self.workspace_hi_m, self.start_m))
        if not np.all(lo < hi):
            raise ValueError("workspace_lo_m must be below workspace_hi_m on every axis")
        if not np.all((lo <= x0) & (x0 <= hi)):
            raise ValueError("start_m must lie inside the workspace")


class StylusPlant:
    """The stylus mechanics; the guidance force arrives through :meth:`write_force`
    (clamped to the limits here, as the device does), the operator's through
    :meth:`apply_human`."""

    def __init__(self, params: SimStylusParams = SimStylusParams()):
        p = self.params = params
        self.limits = StylusLimits(k_max=p.stiffness_max_n_m, b_max=p.damping_max_ns_m,
                                   force_peak=p.force_peak_n, force_continuous=p.force_continuous_n)
        self.mass = np.array(p.mass_kg, dtype=float)
        self.damping = np.array(p.damping_ns_m, dtype=float)
        self.lo = np.array(p.workspace_lo_m, dtype=float)
        self.hi = np.array(p.workspace_hi_m, dtype=float)
        self.x = np.array(p.start_m, dtype=float)
        self.v = np.zeros(3)
        self.buttons = 0
        self._guidance = np.zeros(3)
        self._human = np.zeros(3)
        self._dt_cached = -1.0

    def write_force(self, force_n: np.ndarray) -> np.ndarray:
        """Guidance force (N, (3,)), clamped to the limits; returns what was applied."""
        f = self.limits.clamp_force(np.asarray(force_n, dtype=float).reshape(3))
        self._guidance = f
        return f

    def apply_guidance(self, force_n: np.ndarray) -> None:
        """A force (N, (3,)) already clamped (a device driver's ``_write_force``: its base class clamped)."""
        self._guidance = force_n

    def apply_human(self, force_n: np.ndarray) -> None:
        """The (simulated) operator's hand force on the tool (N, (3,)); NaN -> zero."""
        f = np.asarray(force_n, dtype=float).reshape(3)
        self._human = f if np.all(np.isfinite(f)) else np.zeros(3)

    def press(self, buttons: int) -> None:
        self.buttons = int(buttons)

    def reset(self, x_m: np.ndarray | None = None) -> None:
        """Put the tool at rest at ``x_m`` (default: the start position)."""
        self.x = np.array(self.params.start_m if x_m is None else x_m, dtype=float).reshape(3)
        self.v = np.zeros(3)

    def _coefficients(self, dt: float) -> None:
        decay = np.exp(-self.damping * dt / self.mass)
        self._decay = decay
        self._lag = (self.mass / self.damping) * (1.0 - decay)
        self._dt_cached = dt

    def step(self, dt: float) -> None:
        if dt != self._dt_cached:
            self._coefficients(dt)
        v_inf = (self._human + self._guidance) / self.damping
        dv = self.v - v_inf
        self.x = self.x + v_inf * dt + dv * self._lag
        self.v = v_inf + dv * self._decay
        below, above = self.x < self.lo, self.x > self.hi
        if below.any() or above.any():
            self.x = np.clip(self.x, self.lo, self.hi)
            self.v = np.where((below & (self.v < 0)) | (above & (self.v > 0)), 0.0, self.v)


class RenderedStylus(StylusPlant):
    """The plant with the device's local impedance renderer, as a stylus driver runs it,
    for lock-step trials without a device driver."""

    def __init__(self, params: SimStylusParams = SimStylusParams(), fade_s: float = 0.02,
                 tank: TankParams | None = STYLUS_TANK):
        super().__init__(params)
        self.renderer = StylusRenderer(self.limits, fade_s, tank=tank)

    def set_command(self, cmd: StylusImpedanceCommand, received_s: float) -> None:
        self.renderer.set_command(cmd, received_s)

    def servo(self, now: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One servo cycle: (position m, velocity m/s, force sent N), each (3,)."""
        x, v = self.x.copy(), self.v.copy()
        return x, v, self.write_force(self.renderer.force(x, v, now))
