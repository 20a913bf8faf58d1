"""Simulated human operator driving the robot with the haptic wheel and pedal.

It sees the robot (with a reaction delay), aims at a look-ahead point on the
world's route (pure pursuit), picks a speed, and moves wheel and pedal towards the
angles that would produce them through its arm and leg, modelled as springs and
dampers (``hand_stiffness`` etc.). Because the limbs are compliant, a guidance
torque shifts the angle the operator ends up holding: that is how guidance acts.
A novice reacts later, looks less far ahead, drives faster, and wanders (a slowly
varying Ornstein-Uhlenbeck bias on the steering).

Seeding: the wander and the hand tremor draw from separate streams of the seed,
and the wander advances on a fixed 20 ms grid of time since the robot first
moved. A seeded operator therefore wanders the same way whether it is stepped in
lock-step (``lbg_net.trials.drive``) or inside the wheel/pedal service, where the
number of 500 Hz servo cycles between two 50 Hz plans varies with scheduling
(with one shared stream, a single extra cycle shifted every later draw and the
"seeded" novice became a different one in each bus run).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from lbg_net.control.teleop import TeleopMapping
from lbg_net.sim.world.obstacles import World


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


#: wander update step (s) and the robot displacement (m) that marks the start of the drive
WANDER_STEP_S = 0.02
START_MOVE_M = 0.01


def preset(skill: str, seed: int = 0, **changes) -> DriverParams:
    return replace(PRESETS[skill], seed=seed, **changes)


class DriverOperator:
    def __init__(self, params: DriverParams, world: World, mapping: TeleopMapping):
        self.p = params
        self.world = world
        self.map = mapping
        self._wander_rng = np.random.default_rng([params.seed, 1])
        self._tremor_rng = np.random.default_rng([params.seed, 2])
        self._seen: deque[tuple[float, tuple[float, float, float]]] = deque()
        self._bias = 0.0
        self._origin: tuple[float, float] | None = None
        self._wander_t: float | None = None  # time the wander has been advanced to (None: not moving yet)
        self.steer_target = 0.0
        self.pedal_target = 0.0

    def observe(self, t: float, x: float, y: float, heading: float) -> None:
        self._seen.append((t, (x, y, heading)))
        if self._origin is None:
            self._origin = (x, y)
        elif self._wander_t is None and math.hypot(x - self._origin[0], y - self._origin[1]) > START_MOVE_M:
            self._wander_t = t  # the drive has started: the wander clock starts here

    def _advance_wander(self, t: float) -> None:
        """Ornstein-Uhlenbeck bias on a fixed time grid, so it depends on time, not on call counts."""
        if self._wander_t is None or self.p.wander_rad <= 0:
            return
        a = math.exp(-WANDER_STEP_S / self.p.wander_time_s)
        sigma = self.p.wander_rad * math.sqrt(1 - a * a)
        while self._wander_t + WANDER_STEP_S <= t + 1e-9:
            self._bias = a * self._bias + sigma * float(self._wander_rng.standard_normal())
            self._wander_t += WANDER_STEP_S

    def _perceived(self, t: float):
        # drop what is older than the delay, keeping the newest old-enough pose
        while len(self._seen) > 1 and self._seen[1][0] <= t - self.p.reaction_delay_s:
            self._seen.popleft()
        if not self._seen or self._seen[0][0] > t - self.p.reaction_delay_s:
            return None
        return self._seen[0][1]

    def plan(self, t: float) -> None:
        """Update the target wheel and pedal angles from the (delayed) robot pose."""
        self._advance_wander(t)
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
        hand += p.tremor_nm * float(self._tremor_rng.standard_normal())
        foot = p.foot_stiffness * (self.pedal_target - pedal) - p.foot_damping * pedal_rate
        return hand, foot
