"""Bone temperature at the drill site and thermal-necrosis tracking (thesis 3.4.7).

Temperature model (first order, lumped):

    dT/dt = a * |F| * omega - (T - T_body) / tau

``|F|`` is the bone-on-bit contact force (N), ``omega`` the drill speed
(rad/s): friction power ~ force x speed heats the site, conduction and blood
flow relax it to body temperature with time constant ``tau``.  The step is
the exact solution for piecewise-constant input, so it is stable for any dt:

    T_eq = T_body + a |F| omega tau,   T <- T_eq + (T - T_eq) exp(-dt / tau).

Defaults: ``T_body = 37 C``, ``tau = 30 s``, ``a = 1e-2 K/(N rad)``.  The
thesis gives no formula, only that temperature depends on drilling speed,
time and force [76] and the resulting means (Table 6: 42-58 C).  The
heating coefficient is calibrated to *haptic-scale* forces -- the rendered
contact force stays below the 3.3 N device limit, far below real thrust
forces of 10-50 N: at 1000 rpm (105 rad/s) and 0.5 N the site tends to 53 C,
at 1 N to 69 C (1 K/s initial rise), so a careful operator stays in the 40s
and a heavy-handed one crosses the necrosis thresholds, as in the study.

Necrosis thresholds [76, 77]: > 60 C at once; 50 C for 30 s; 47 C for 60 s;
45 C for 600 s.  Each threshold has a cumulative timer of the time spent
strictly above it (the dose does not reset when the bone cools), and fires
once, at the end of the step where its timer reaches the duration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lbg_net.sim.drilling._errors import DrillingInputError

BODY_TEMPERATURE_C = 37.0


@dataclass(frozen=True)
class ThermalParams:
    """Parameters of the first-order site temperature model (see module docstring)."""

    body_temperature_c: float = BODY_TEMPERATURE_C
    heating_k_per_n_rad: float = 1e-2
    time_constant_s: float = 30.0

    def __post_init__(self) -> None:
        for name in ("body_temperature_c", "heating_k_per_n_rad", "time_constant_s"):
            if not np.isfinite(getattr(self, name)):
                raise DrillingInputError("must be finite", key=f"thermal.{name}")
        if self.heating_k_per_n_rad < 0:
            raise DrillingInputError("must be >= 0", key="thermal.heating_k_per_n_rad")
        if self.time_constant_s <= 0:
            raise DrillingInputError("must be > 0", key="thermal.time_constant_s")


class BoneThermalModel:
    """Site temperature (deg C) driven by contact force and drill speed."""

    def __init__(self, params: ThermalParams | None = None):
        self.params = params or ThermalParams()
        self.temperature_c = self.params.body_temperature_c

    def equilibrium(self, force_n: float, drill_speed: float) -> float:
        """Temperature the site tends to under constant ``|F|`` (N) and speed (rad/s)."""
        p = self.params
        return p.body_temperature_c + p.heating_k_per_n_rad * abs(force_n) * abs(
            drill_speed) * p.time_constant_s

    def step(self, force_n: float, drill_speed: float, dt: float) -> float:
        """Advance by ``dt`` (s) with constant input; returns the new temperature."""
        target = self.equilibrium(force_n, drill_speed)
        decay = math.exp(-dt / self.params.time_constant_s)
        self.temperature_c = target + (self.temperature_c - target) * decay
        return self.temperature_c

    def reset(self) -> None:
        self.temperature_c = self.params.body_temperature_c


@dataclass(frozen=True)
class NecrosisThreshold:
    """Bone tolerates ``temperature_c`` for at most ``duration_s`` (0: not at all)."""

    temperature_c: float
    duration_s: float


THESIS_NECROSIS_THRESHOLDS: tuple[NecrosisThreshold, ...] = (
    NecrosisThreshold(60.0, 0.0),
    NecrosisThreshold(50.0, 30.0),
    NecrosisThreshold(47.0, 60.0),
    NecrosisThreshold(45.0, 600.0),
)


@dataclass(frozen=True)
class NecrosisEvent:
    """A threshold fired: which one, when (simulation time, s), at what temperature."""

    threshold: NecrosisThreshold
    time_s: float
    temperature_c: float
    time_above_s: float


class NecrosisMonitor:
    """Cumulative time-above-threshold timers; each threshold fires once.

    Attributes
    ----------
    time_above_s : list of float, one per threshold
        Time spent strictly above each threshold so far (s).
    events : list of NecrosisEvent
        Every event fired so far, in order.
    """

    # Timers are compensated (Neumaier) sums of many dt, so 600 000 x 1 ms is 600 s to
    # ~1e-13 s; the tolerance forgives the last rounding.
    _TOLERANCE_S = 1e-9

    def __init__(self, thresholds: tuple[NecrosisThreshold, ...] = THESIS_NECROSIS_THRESHOLDS):
        if not thresholds:
            raise DrillingInputError("need at least one threshold", key="necrosis_thresholds")
        for th in thresholds:
            if not (np.isfinite(th.temperature_c) and np.isfinite(th.duration_s)
                    and th.duration_s >= 0):
                raise DrillingInputError(f"bad threshold {th!r}", key="necrosis_thresholds")
        self.thresholds = tuple(thresholds)
        self.reset()

    def reset(self) -> None:
        self.time_above_s = [0.0] * len(self.thresholds)
        self._raw = [0.0] * len(self.thresholds)
        self._compensation = [0.0] * len(self.thresholds)
        self._fired = [False] * len(self.thresholds)
        self.events: list[NecrosisEvent] = []

    @property
    def necrosis(self) -> bool:
        """Whether any threshold has fired."""
        return any(self._fired)

    def _accumulate(self, i: int, dt: float) -> None:
        total = self._raw[i]
        new = total + dt
        if abs(total) >= abs(dt):
            self._compensation[i] += (total - new) + dt
        else:
            self._compensation[i] += (dt - new) + total
        self._raw[i] = new
        self.time_above_s[i] = new + self._compensation[i]

    def update(self, temperature_c: float, dt: float, time_s: float) -> list[NecrosisEvent]:
        """Account ``dt`` seconds at ``temperature_c`` ending at ``time_s``; returns new events."""
        new = []
        # plain floats: four thresholds are cheaper in Python than in numpy at 1 kHz
        for i, threshold in enumerate(self.thresholds):
            if temperature_c <= threshold.temperature_c:
                continue
            self._accumulate(i, dt)
            # a zero-duration threshold ("at once") fires on the first step above it
            if not self._fired[i] and (
                    self.time_above_s[i] + self._TOLERANCE_S >= threshold.duration_s):
                self._fired[i] = True
                event = NecrosisEvent(threshold, float(time_s), float(temperature_c),
                                      float(self.time_above_s[i]))
                self.events.append(event)
                new.append(event)
        return new
