"""Passive variable impedance: an energy tank in front of a local impedance renderer.

The guidance changes stiffness, damping and set-points at 50 Hz. A spring whose
stiffness rises while the handle is displaced (½ ΔK x²), or whose set-point jumps or
moves, puts energy into the operator's limb that no physical spring would: the
rendered impedance is no longer passive. The tank (Ferraguti et al., ICRA 2013, in the
time-domain form of a passivity observer/controller, Hannaford & Ryu 2002) bounds
that energy. Every servo cycle, on the device's own sample (velocity w_k) and the
law's output u_k (torque or force, after fade and clamps):

    e_k = u_k · w_k · T               energy through the port over the cycle (J), T = period
    e_k <= 0 (absorbed):  E <- min(E_max, E − σ e_k)        damping, an operator pushing back
    0 < e_k <= E:         E <- E − e_k                       the tank pays
    e_k > E:              u_k <- u_k · E / e_k,  E <- 0      it cannot: the output shrinks
                                                              until the tank pays exactly

so the output is the law's own (same direction, never larger) or a scaled-down copy
(zero while the tank is empty), and over any horizon from the start

    Σ_k u_k·w_k·T = E(0) − E(n) − spill − (1 − σ)·absorbed  <=  E(0),

over any window starting at k0, <= E(k0) <= E_max. The bound is on the rendered power
at the samples (the issue's measure); the plant's true work under the held output,
Σ u_k·(x_{k+1} − x_k), also holds the energy a sampled spring makes within a cycle
(K/2·Δx² per cycle, Colgate & Schenkel), which no sample shows — measured in
docs/passivity.md. A stalled loop (a cycle held several periods) is accounted at one
period.

A non-finite sample renders zero and leaves the tank unchanged. The tank lives as long
as its renderer: a new command or ``clear()`` does not refill it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from lbg_net.bus.config import positive
from lbg_net.bus.messages import NO_TANK_J

#: ``tank``: renderers pay injected energy from an energy tank (default);
#: ``none``: the thesis's renderer as printed (not "off": YAML 1.1 reads ``off`` as false)
Passivity = Literal["tank", "none"]
PASSIVITY_CHOICES: tuple[str, ...] = ("tank", "none")


@dataclass(frozen=True)
class TankParams:
    """Size of one axis group's energy tank.

    initial_j : E(0), J
    max_j : E_max, J — absorbed energy beyond it is not stored
    refill_fraction : σ in (0, 1], share of absorbed energy that refills the tank
    refill_w : P, W — a constant power budget that refills the tank every cycle (up to
        E_max); 0 is the strict tank (net energy out of the port <= E(0) for ever), P > 0
        bounds it by E_max + P·τ over any window τ (an energy-bounded, not a passive port)
    """

    initial_j: float
    max_j: float
    refill_fraction: float = 1.0
    refill_w: float = 0.0

    def __post_init__(self) -> None:
        positive("max_j", self.max_j)
        if not (math.isfinite(self.initial_j) and 0.0 <= self.initial_j <= self.max_j):
            raise ValueError(f"initial_j must be in [0, max_j={self.max_j}] (got {self.initial_j})")
        if not (math.isfinite(self.refill_fraction) and 0.0 < self.refill_fraction <= 1.0):
            raise ValueError(f"refill_fraction must be in (0, 1] (got {self.refill_fraction})")
        if not (math.isfinite(self.refill_w) and self.refill_w >= 0.0):
            raise ValueError(f"refill_w must be finite and >= 0 (got {self.refill_w})")


#: wheel and pedal (N·m, rad/s): 1 J is a 3 N·m guidance torque over 1/3 rad; 0.25 W is the
#: chapter 4 guidance's largest measured average demand (a strict 0.5 J tank lost its
#: collision effect: docs/passivity.md)
WHEEL_TANK = TankParams(initial_j=1.0, max_j=1.0, refill_w=0.25)
#: Phantom stylus (N, m/s): 50 mJ is its 3.3 N peak force over 15 mm; 0.05 W keeps the chapter 2
#: learned guidance (a strict 20 mJ tank lost NHG vs HMM-HG on error: docs/passivity.md)
STYLUS_TANK = TankParams(initial_j=0.05, max_j=0.05, refill_w=0.05)


def tank_or_none(passivity: str, tank: TankParams) -> TankParams | None:
    """The tank a renderer runs with under ``passivity`` (``tank`` | ``none``)."""
    if passivity not in PASSIVITY_CHOICES:
        raise ValueError(f"passivity must be one of {list(PASSIVITY_CHOICES)} (got {passivity!r})")
    return tank if passivity == "tank" else None


class EnergyTank:
    """The tank of one axis group (see the module doc); ``period_s`` is the servo period T;
    ``level_j`` is E (J)."""

    def __init__(self, params: TankParams, period_s: float):
        positive("period_s", period_s)
        self.params = params
        self.period_s = float(period_s)
        self.level_j = float(params.initial_j)

    def scale(self, e: float) -> float:
        """Pay one cycle's energy ``e`` (J, finite); the factor (0..1] to render the output at."""
        level = min(self.params.max_j, self.level_j + self.params.refill_w * self.period_s)
        if e <= 0.0:
            self.level_j = min(self.params.max_j, level - self.params.refill_fraction * e)
            return 1.0
        if e <= level:
            self.level_j = level - e
            return 1.0
        self.level_j = 0.0
        return level / e

    def render_scalar(self, torque: float, angle: float, rate: float) -> float:
        """The torque (N·m or N) to render at (``angle``, ``rate``), the law giving ``torque``."""
        if not (math.isfinite(angle) and math.isfinite(rate)):
            return 0.0
        return torque * self.scale(torque * rate * self.period_s)

    def render_vector3(self, force: np.ndarray, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The force (3,) to render at tool position ``x`` and velocity ``v``, the law giving ``force``."""
        if not math.isfinite(float(x[0] + x[1] + x[2] + v[0] + v[1] + v[2])):
            return np.zeros(3)
        s = self.scale(float((force[0] * v[0] + force[1] * v[1] + force[2] * v[2]) * self.period_s))
        return force if s == 1.0 else force * s


def tank_level(tank: EnergyTank | None) -> float:
    """A renderer's tank level (J), NaN without a tank (``passivity: none``)."""
    return math.nan if tank is None else tank.level_j


def wire_tank_j(level_j: float) -> float:
    """A tank level as a device state carries it: NaN (no tank) becomes ``NO_TANK_J``."""
    return level_j if level_j == level_j else NO_TANK_J
