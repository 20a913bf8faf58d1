"""Simulated haptic wheel and pedal: eq. 29-31 integrated at the servo rate.

Steering: T_s = I_s θ̈_s + Γ_s θ̇_s + K_s θ_s with T_s the sum of the operator's and
the guidance torque (eq. 30 folds the lever d_c into the torque). Pedal: the same
with I_g, Γ_g, K_p (eq. 29) and a lever D_ppf = √(d₁² + d₃²)·cos ψ (eq. 27-28,
corrected: the thesis prints cos ψ / √(d₁² + d₃²), which is not a length) turning
foot force into torque. Angles stop at hard end stops (inelastic).
Semi-implicit Euler keeps the undamped spring stable at dt = 2 ms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from lbg_net.control.limits import AxisLimits, clamp_scalar_force


@dataclass(frozen=True)
class SimWheelPedalParams:
    steer_inertia: float = 0.04        # I_s, kg·m²
    steer_damping: float = 0.25        # Γ_s, N·m·s/rad
    steer_spring: float = 0.3          # K_s, N·m/rad (autocentre)
    steer_range_rad: float = 2.5       # ± end stop
    pedal_inertia: float = 0.01        # I_g
    pedal_damping: float = 0.08        # Γ_g
    pedal_spring: float = 0.6          # K_p (return spring)
    pedal_range_rad: float = 0.35      # [0, range]
    pedal_d1_m: float = 0.08           # lever geometry, eq. 27
    pedal_d3_m: float = 0.06
    pedal_psi_rad: float = 0.3
    steer_torque_max_nm: float = 3.0
    pedal_torque_max_nm: float = 2.0
    stiffness_max: float = 30.0        # N·m/rad
    damping_max: float = 3.0           # N·m·s/rad


def pedal_lever_m(d1: float, d3: float, psi: float) -> float:
    """D_ppf = √(d₁² + d₃²)·cos ψ (eq. 28, dimensionally corrected)."""
    return math.hypot(d1, d3) * math.cos(psi)


class WheelPedalReading(NamedTuple):
    """Angles in rad (steer + left, pedal + pressed), rates in rad/s."""

    steer_rad: float
    steer_rate_rad_s: float
    pedal_rad: float
    pedal_rate_rad_s: float


def finite_or_zero(x: float) -> float:
    return x if math.isfinite(x) else 0.0


class WheelPedalPlant:
    """The wheel and pedal mechanics; guidance torques arrive through :meth:`write_torque`
    (clamped to the limits here, as the device does) and the operator's through
    :meth:`apply_human`."""

    def __init__(self, params: SimWheelPedalParams = SimWheelPedalParams()):
        p = self.params = params
        self.steer_limits = AxisLimits(k_max=p.stiffness_max, b_max=p.damping_max, force_max=p.steer_torque_max_nm)
        self.pedal_limits = AxisLimits(k_max=p.stiffness_max, b_max=p.damping_max, force_max=p.pedal_torque_max_nm)
        self.lever_m = pedal_lever_m(p.pedal_d1_m, p.pedal_d3_m, p.pedal_psi_rad)
        self.steer = self.steer_rate = self.pedal = self.pedal_rate = 0.0
        self._guid = (0.0, 0.0)
        self._human_steer_nm = 0.0
        self._human_pedal_force_n = 0.0

    def reading(self) -> WheelPedalReading:
        return WheelPedalReading(self.steer, self.steer_rate, self.pedal, self.pedal_rate)

    def write_torque(self, steer_nm: float, pedal_nm: float) -> tuple[float, float]:
        """Guidance torques (N·m), clamped to the limits; returns what was applied."""
        s = clamp_scalar_force(steer_nm, self.steer_limits.force_max)
        p = clamp_scalar_force(pedal_nm, self.pedal_limits.force_max)
        self.apply_guidance(s, p)
        return s, p

    def apply_guidance(self, steer_nm: float, pedal_nm: float) -> None:
        """Torques already clamped (a device driver's ``_write_torque``: its base class clamped)."""
        self._guid = (steer_nm, pedal_nm)

    def apply_human(self, steer_torque_nm: float, pedal_force_n: float) -> None:
        """The (simulated) operator's hand torque on the wheel and foot force on the pedal."""
        self._human_steer_nm = finite_or_zero(steer_torque_nm)
        self._human_pedal_force_n = finite_or_zero(pedal_force_n)

    def step(self, dt: float) -> None:
        p = self.params
        t_s = self._human_steer_nm + self._guid[0]
        acc = (t_s - p.steer_damping * self.steer_rate - p.steer_spring * self.steer) / p.steer_inertia
        self.steer_rate += acc * dt
        self.steer += self.steer_rate * dt
        if abs(self.steer) > p.steer_range_rad:
            self.steer = math.copysign(p.steer_range_rad, self.steer)
            self.steer_rate = 0.0
        t_p = self.lever_m * self._human_pedal_force_n + self._guid[1]
        acc = (t_p - p.pedal_damping * self.pedal_rate - p.pedal_spring * self.pedal) / p.pedal_inertia
        self.pedal_rate += acc * dt
        self.pedal += self.pedal_rate * dt
        if self.pedal < 0.0 or self.pedal > p.pedal_range_rad:
            self.pedal = min(max(self.pedal, 0.0), p.pedal_range_rad)
            self.pedal_rate = 0.0
