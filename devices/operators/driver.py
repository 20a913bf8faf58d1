"""Simulated human operator driving the robot with the haptic wheel and pedal.

It sees the robot (with a reaction delay), aims at a look-ahead point on the
world's route (pure pursuit), picks a speed, and moves wheel and pedal towards the
angles that would produce them through its arm and leg, modelled as springs and
dampers (``hand_stiffness`` etc.). Because the limbs are compliant, a guidance
torque shifts the angle the operator ends up holding: that is how guidance acts.
A novice reacts later, looks less far ahead, drives faster, and wanders (a slowly
varying Ornstein-Uhlenbeck bias on the steering).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from lbg_net.control.teleop import TeleopMapping
from lbg_net.devices.dani.world import World


@dataclass(frozen=True)
class DriverParams:
    skill: Literal["expert", "novice", "custom"] = "expert"
    reaction_delay_s: float = 0.12
    lookahead_m: float = 0.7
    cruise_m_s: float = 0.45
    wander_rad: float = 0.02          # stationary σ of the steering bias
    wander_time_s: float = 1.5        # its correlation time
    tremor_nm: float = 0.01           # white torque noise on the wheel
    hand_stiffness: float = 4.0       # N·m/rad
    hand_damping: float = 0.25        # N·m·s/rad
    foot_stiffness: float = 40.0      # N/rad (force on the pedal per rad of error)
    foot_damping: float = 2.0
    seed: int = 0


PRESETS = {
    "expert": DriverParams(),
    "novice": DriverParams(
        skill="novice", reaction_delay_s=0.5, lookahead_m=0.4, cruise_m_s=0.55,
        wander_rad=0.3, wander_time_s=1.5, tremor_nm=0.04, hand_stiffness=1.5, hand_damping=0.12,
    ),
}


def preset(skill: str, seed: int = 0, **changes) -> DriverParams:
    return replace(PRESETS[skill], seed=seed, **changes)


class DriverOperator:
    def __init__(self, params: DriverParams, world: World, mapping: TeleopMapping):
        self.p = params
        self.world = world
        self.map = mapping
        self.rng = np.random.default_rng(params.seed)
        self._seen: deque[tuple[float, tuple[float, float, float]]] = deque()
        self._bias = 0.0
        self._last_t: float | None = None
        self.steer_target = 0.0
        self.pedal_target = 0.0

    def observe(self, t: float, x: float, y: float, heading: float) -> None:
        self._seen.append((t, (x, y, heading)))

    def _perceived(self, t: float):
        # drop what is older than the delay, keeping the newest old-enough pose
        while len(self._seen) > 1 and self._seen[1][0] <= t - self.p.reaction_delay_s:
            self._seen.popleft()
        if not self._seen or self._seen[0][0] > t - self.p.reaction_delay_s:
            return None
        return self._seen[0][1]

    def plan(self, t: float) -> None:
        """Update the target wheel and pedal angles from the (delayed) robot pose."""
        dt = 0.0 if self._last_t is None else t - self._last_t
        self._last_t = t
        if dt > 0 and self.p.wander_rad > 0:
            a = math.exp(-dt / self.p.wander_time_s)
            self._bias = a * self._bias + self.p.wander_rad * math.sqrt(1 - a * a) * float(self.rng.standard_normal())
        pose = self._perceived(t)
        if pose is None:
            self.steer_target, self.pedal_target = 0.0, self.map.pedal_for(self.p.cruise_m_s)
            return
        x, y, heading = pose
        if x >= self.world.spec.goal_x_m + 0.5:
            self.steer_target = self.pedal_target = 0.0
            return
        gx, gy = self._lookahead_point(x, y)
        alpha = math.atan2(gy - y, gx - x) - heading
        alpha = (alpha + math.pi) % (2 * math.pi) - math.pi
        v = self.p.cruise_m_s * max(0.35, math.cos(alpha))
        curvature = 2.0 * math.sin(alpha) / self.p.lookahead_m
        self.steer_target = self.map.steer_for(v * curvature) + self._bias
        self.pedal_target = self.map.pedal_for(v)

    def _lookahead_point(self, x: float, y: float) -> tuple[float, float]:
        route = self.world.route
        d = np.hypot(route[:, 0] - x, route[:, 1] - y)
        i = int(np.argmin(d))
        # walk forward along the route to the first point beyond the look-ahead
        for j in range(i, len(route)):
            if d[j] >= self.p.lookahead_m and route[j, 0] > x:
                return float(route[j, 0]), float(route[j, 1])
        return float(route[-1, 0]), float(route[-1, 1])

    def limb_torques(self, steer: float, steer_rate: float, pedal: float, pedal_rate: float) -> tuple[float, float]:
        """Hand torque on the wheel (N·m) and foot force on the pedal (N)."""
        p = self.p
        hand = p.hand_stiffness * (self.steer_target - steer) - p.hand_damping * steer_rate
        hand += p.tremor_nm * float(self.rng.standard_normal())
        foot = p.foot_stiffness * (self.pedal_target - pedal) - p.foot_damping * pedal_rate
        return hand, foot
