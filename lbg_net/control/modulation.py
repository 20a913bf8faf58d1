"""Linear modulation of a similarity score into an impedance gain (eq. 10, 17, 25, 26).

The thesis maps a similarity ``S`` (gesture similarity GS, eq. 7/8; motion or
maneuver similarity MS, eq. 15/23 -- all log-likelihoods, so ``S <= 0`` in
practice) to a gain with

    K = (K_max - K_min) / (S_min - S_max) * (S - S_max) + K_min,
    K_min <= K <= K_max,  S_min <= S <= S_max.

Direction (important): at ``S = S_max`` (the operator moves like the expert)
``K = K_min``; at ``S = S_min`` (least similar) ``K = K_max``.  The less the
motion resembles the expert model, the *stronger* the guidance -- ch. 2.3.3:
"increasing in the probability leads to decreasing the gain", ch. 2.3.1: "when
a user moves the end-effector less similar to a reference gesture model,
greater guidance forces are applied".

Outside ``[S_min, S_max]`` the gain is clamped.  A non-finite similarity (NaN,
-inf from a zero likelihood, +inf) is treated as "least similar" and yields
``K_max``: a model that cannot score the window gives no evidence that the
operator is doing well.  The result is never NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from lbg_net.control.filters import MovingAverage
from lbg_net.errors import ConfigError


@dataclass(frozen=True)
class LinearModulation:
    """Similarity -> gain map of eq. 10/17/25/26.

    Parameters
    ----------
    s_min, s_max : float
        Similarity range, ``s_min < s_max`` (e.g. GS in [-400, 0]).
    k_min, k_max : float
        Gain range, ``0 <= k_min <= k_max`` (N/m, N*m/rad, N*s/m ... as the law needs).

    Calling the object maps a scalar to a float and an array to an array of
    the same shape.
    """

    s_min: float
    s_max: float
    k_min: float
    k_max: float

    def __post_init__(self) -> None:
        for name in ("s_min", "s_max", "k_min", "k_max"):
            if not np.isfinite(getattr(self, name)):
                raise ConfigError(f"must be finite (got {getattr(self, name)!r})", key=name)
        if not self.s_min < self.s_max:
            raise ConfigError(f"s_min={self.s_min} must be < s_max={self.s_max}", key="s_min")
        if not 0.0 <= self.k_min <= self.k_max:
            raise ConfigError(
                f"need 0 <= k_min <= k_max (got k_min={self.k_min}, k_max={self.k_max})",
                key="k_min",
            )

    @property
    def slope(self) -> float:
        """dK/dS, <= 0: gain falls as similarity rises."""
        return (self.k_max - self.k_min) / (self.s_min - self.s_max)

    def __call__(self, s: float | np.ndarray) -> float | np.ndarray:
        if isinstance(s, (float, int)):  # fast path for the per-window scalar
            s = float(s)
            s = self.s_min if not math.isfinite(s) else min(max(s, self.s_min), self.s_max)
            k = self.slope * (s - self.s_max) + self.k_min
            return min(max(k, self.k_min), self.k_max)
        s_arr = np.asarray(s, dtype=float)
        finite = np.isfinite(s_arr)
        # Clamp the domain first: equivalent to clamping K and avoids inf*0.
        s_clamped = np.clip(np.where(finite, s_arr, self.s_min), self.s_min, self.s_max)
        k = self.slope * (s_clamped - self.s_max) + self.k_min
        k = np.clip(k, self.k_min, self.k_max)
        if k.ndim == 0:
            return float(k)
        return k


# ch. 2 (HMM/HCRF gesture similarity, Phantom Omni): GS in [-400, 0] -> K in [0, 222] N/m.
CH2_GESTURE = LinearModulation(s_min=-400.0, s_max=0.0, k_min=0.0, k_max=222.0)
# ch. 3 (HCRF motion similarity, bone drilling): MS in [-2500, 0] -> K in [0, 250] N/m.
CH3_DRILLING = LinearModulation(s_min=-2500.0, s_max=0.0, k_min=0.0, k_max=250.0)
# ch. 4 gives no numbers: K and B ranges for the wheel and pedal must be configured.
PRESETS: dict[str, LinearModulation] = {"ch2": CH2_GESTURE, "ch3": CH3_DRILLING}

# CS-HG: the best of the constant gains 44, 118, 166, 222 N/m in ch. 2.4.3.
CS_HG_STIFFNESS_N_PER_M = 118.0


class GainMode(StrEnum):
    """How a guidance service chooses its gain."""

    NONE = "none"  # no guidance: gain 0
    CONSTANT = "constant"  # CS-HG: fixed gain
    ADAPTIVE = "adaptive"  # similarity -> LinearModulation -> moving average


@dataclass
class GainSchedule:
    """Mode + modulation + moving-average filter: one similarity in, one gain out.

    Parameters
    ----------
    mode : GainMode
    modulation : LinearModulation or None
        Required for ``ADAPTIVE``.
    window : int
        Moving-average length: 3 in ch. 2/3, 5 in ch. 4.
    constant : float
        Gain of ``CONSTANT`` mode (default CS-HG 118 N/m).
    """

    mode: GainMode
    modulation: LinearModulation | None = None
    window: int = 3
    constant: float = CS_HG_STIFFNESS_N_PER_M
    _filter: MovingAverage = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.mode = GainMode(self.mode)
        if self.mode is GainMode.ADAPTIVE and self.modulation is None:
            raise ConfigError("adaptive mode needs a modulation", key="modulation")
        if not (np.isfinite(self.constant) and self.constant >= 0.0):
            raise ConfigError(f"must be finite and >= 0 (got {self.constant!r})", key="constant")
        self._filter = MovingAverage(self.window)

    def update(self, similarity: float) -> float:
        """Gain for the newest similarity (filtered in ADAPTIVE mode)."""
        if self.mode is GainMode.NONE:
            return 0.0
        if self.mode is GainMode.CONSTANT:
            return float(self.constant)
        assert self.modulation is not None
        return float(self._filter.push(self.modulation(similarity)))

    def reset(self) -> None:
        self._filter.reset()
