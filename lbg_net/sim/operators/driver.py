"""Simulated person driving the robot with the haptic wheel and pedal.

What the person has, and nothing else: eyes (the robot's pose and the world's
obstacles, seen with a reaction delay), a plan of its own, and a hand and a foot
(spring-dampers) through which it pushes the wheel and pedal and *feels* the
torques on them. It never reads the guidance mode, the study condition, the
set-points or the gains: guidance reaches it only as a torque on its limbs.

Intent (50 Hz, the plan rate)
    *Plan*: on the first view of the track the person picks where to pass every
    obstacle: the middle of the widest free gap beside it, misjudged by
    ``plan_noise_m`` (σ, lateral, per obstacle), and joins start, gaps and goal
    into a smoothed path.
    *Steering*: pure pursuit on that path: the point ``lookahead_m`` ahead of
    where it sees the robot (``reaction_delay_s`` ago) gives the turn rate,
    hence the intended wheel angle through the wheel-to-turn-rate mapping it
    has learned during familiarisation.
    *Speed*: from its plan and skill: the preferred ``cruise_m_s``, lowered on the
    previewed stretch of its path so the lateral acceleration stays below
    ``lateral_accel_m_s2`` (v ≤ √(a / |κ|)). Nothing reads obstacle distances.
    *Motor noise*: signal-dependent (``motor_noise`` × the intended angle, plus
    ``motor_floor_rad``), white on a fixed 20 ms grid.

Limbs
    *Bandwidth*: the commanded limb angle follows the intent through a
    first-order neuromuscular lag (corner frequency ``bandwidth_hz``), advanced
    at the plan rate; at the servo rate the limbs are spring-dampers to it.
    *Impedance*: hand torque = K_arm (θ_cmd + θ_yield − θ) − B_arm θ̇ + tremor;
    foot force = K_leg (…) − B_leg θ̇ on the pedal. A guidance torque therefore
    deflects the wheel by about τ / (K_arm + K_wheel): the stiffer the arm, the
    less it yields.
    *Compliance*: the person feels the external torque on each axis — what it
    pushes minus what its internal model of the familiar wheel/pedal (spring and
    damping of :class:`SimWheelPedalParams`) says the wheel needs, low-passed
    over ``feel_time_s`` — and moves its own aim by ``compliance`` × that torque
    / K: ``compliance`` > 0 yields to (goes with) felt torques, < 0 resists them
    (pushes back), 0 is a plain spring-damper arm.

Expert and novice presets differ only in these parameters (``PRESETS``;
docs/chapter4.md gives the reasons): a novice reacts later, looks less far
ahead, misjudges gaps more, accepts more lateral acceleration, has a slower
and noisier motor system and co-contracts (a stiffer arm, as people do while
learning a motor task).

Seeding: plan noise, motor noise and tremor draw from separate streams of the
seed, and motor noise advances on a fixed 20 ms grid of time since the robot
first moved, so a seeded person behaves the same in lock-step
(:mod:`lbg_net.trials.drive`) and inside the wheel/pedal service, where the
number of servo cycles between two plans varies with scheduling.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, fields, replace
from typing import Literal

import numpy as np

from lbg_net.control.teleop import TeleopMapping
from lbg_net.sim.world.obstacles import World
from lbg_net.sim.world.wheel_pedal import SimWheelPedalParams, pedal_lever_m


@dataclass(frozen=True)
class DriverParams:
    skill: Literal["expert", "novice", "custom"] = "expert"
    # eyes and plan
    reaction_delay_s: float = 0.2        # visual-motor delay on the robot pose
    lookahead_m: float = 0.9             # pure-pursuit preview on its own path
    plan_noise_m: float = 0.03           # σ of where it decides to pass each obstacle
    # speed choice
    cruise_m_s: float = 0.45             # preferred speed on a straight
    lateral_accel_m_s2: float = 0.25     # accepted lateral acceleration on the previewed path
    # motor system
    bandwidth_hz: float = 2.5            # neuromuscular first-order lag (τ = 1/(2π f))
    motor_noise: float = 0.05            # σ relative to the intended angle
    motor_floor_rad: float = 0.003       # σ added regardless of the angle
    tremor_nm: float = 0.01              # white torque noise of the hand at the servo rate
    # limb impedance and how it takes felt torques
    hand_stiffness: float = 3.0           # N·m/rad
    hand_damping: float = 0.25            # N·m·s/rad
    foot_stiffness: float = 40.0          # N/rad (foot force per rad of pedal error)
    foot_damping: float = 2.0             # N·s/rad
    compliance: float = 0.0              # > 0 yields to felt torques, < 0 resists them
    feel_time_s: float = 0.1             # low-pass of the felt torque
    seed: int = 0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                raise ValueError(f"{f.name} must be finite (got {v})")
        for name in ("lookahead_m", "cruise_m_s", "lateral_accel_m_s2", "bandwidth_hz", "hand_stiffness",
                     "foot_stiffness", "feel_time_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0 (got {getattr(self, name)})")
        for name in ("reaction_delay_s", "plan_noise_m", "motor_noise", "motor_floor_rad", "tremor_nm",
                     "hand_damping", "foot_damping"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0 (got {getattr(self, name)})")
        if not -1.0 <= self.compliance <= 1.0:
            raise ValueError(f"compliance must be in [-1, 1] (got {self.compliance})")


PRESETS = {
    "expert": DriverParams(),
    "novice": DriverParams(
        skill="novice", reaction_delay_s=0.35, lookahead_m=0.5, plan_noise_m=0.1, cruise_m_s=0.5,
        lateral_accel_m_s2=0.45, bandwidth_hz=1.2, motor_noise=0.15, motor_floor_rad=0.015, tremor_nm=0.03,
        hand_stiffness=4.5, hand_damping=0.3, foot_stiffness=50.0, foot_damping=2.0,
    ),
}

#: parameters a simulated subject varies around its preset (log-normal spread)
SUBJECT_VARIED = ("reaction_delay_s", "lookahead_m", "plan_noise_m", "cruise_m_s", "lateral_accel_m_s2",
                  "bandwidth_hz", "motor_noise", "hand_stiffness")

#: motor-noise grid step (s) and the robot displacement (m) that marks the start of the drive
NOISE_STEP_S = 0.02
START_MOVE_M = 0.01
#: path resolution (m), how far the speed choice previews (in look-aheads), and the lowest chosen speed
PATH_STEP_M = 0.02
PREVIEW_LOOKAHEADS = 2.0
MIN_SPEED_M_S = 0.1


def preset(skill: str, seed: int = 0, **changes) -> DriverParams:
    return replace(PRESETS[skill], seed=seed, **changes)


def subject(skill: str, seed: int, spread: float, compliance_sd: float = 0.0) -> DriverParams:
    """One simulated person of ``skill``: the preset's ``SUBJECT_VARIED`` parameters
    scaled by exp(spread·N(0,1)) each and a compliance N(0, compliance_sd) (clipped
    to [-0.9, 0.9]), drawn from ``seed`` (the person's identity)."""
    rng = np.random.default_rng([int(seed), 0x5B])
    base = preset(skill, seed)
    changes = {n: float(getattr(base, n) * math.exp(spread * rng.standard_normal())) for n in SUBJECT_VARIED}
    changes["compliance"] = float(np.clip(base.compliance + compliance_sd * rng.standard_normal(), -0.9, 0.9))
    return replace(base, **changes)


def _smooth(points: np.ndarray, rounds: int = 4) -> np.ndarray:
    """Chaikin corner cutting (ends kept): a smooth path that never overshoots its corners."""
    for _ in range(rounds):
        a, b = points[:-1], points[1:]
        cut = np.empty((2 * len(a), 2))
        cut[0::2], cut[1::2] = 0.75 * a + 0.25 * b, 0.25 * a + 0.75 * b
        points = np.vstack([points[:1], cut, points[-1:]])
    return points


def _resample(points: np.ndarray, step: float) -> np.ndarray:
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
    at = np.arange(0.0, s[-1], step)
    return np.column_stack([np.interp(at, s, points[:, 0]), np.interp(at, s, points[:, 1])])


def widest_gap(world: World, x: float, y: float, r: float, reach_m: float = 3.0, step_m: float = 0.02) -> float:
    """Middle of the widest free gap beside the obstacle at (x, y) of radius ``r``: walking
    across the track from its edge on each side until another surface, the point with
    the most clearance."""
    best_y, best = y, -math.inf
    for side in (1.0, -1.0):
        for off in np.arange(r + step_m, reach_m, step_m):
            c = world.clearance(np.array([x, y + side * off]))
            if c <= step_m / 2:
                break  # reached a wall or another obstacle (a sample always lands this close to it)
            if c > best:
                best_y, best = y + side * off, c
    return float(best_y)


class DriverOperator:
    def __init__(self, params: DriverParams, world: World, mapping: TeleopMapping,
                 device: SimWheelPedalParams = SimWheelPedalParams()):
        self.p = params
        self.world = world
        self.map = mapping
        self.device = device  # the person's internal model of the wheel and pedal it got used to
        self._lever = pedal_lever_m(device.pedal_d1_m, device.pedal_d3_m, device.pedal_psi_rad)
        self._plan_rng = np.random.default_rng([params.seed, 3])
        self._motor_rng = np.random.default_rng([params.seed, 1])
        self._tremor_rng = np.random.default_rng([params.seed, 2])
        self._seen: deque[tuple[float, tuple[float, float, float]]] = deque()
        self._origin: tuple[float, float] | None = None
        self._noise_t: float | None = None   # time the motor noise has been advanced to (None: not moving yet)
        self._noise = (0.0, 0.0)             # current motor-noise draws (standard normal), steer and pedal
        self.path: np.ndarray | None = None  # the person's planned path (N, 2)
        self._curvature: np.ndarray | None = None
        self._progress = 0                   # index on the path it is at (never goes back)
        self.intent = (0.0, 0.0)             # intended wheel and pedal angle (rad)
        self._command = [0.0, 0.0]           # neuromuscular output (rad)
        self._felt = [0.0, 0.0]              # low-passed felt external torque (N·m)
        self._pushed = (0.0, 0.0)            # last hand torque (N·m) and foot force (N): efference copy
        self._reading = (0.0, 0.0, 0.0, 0.0)  # last wheel/pedal angles and rates it felt
        self.aim = (0.0, 0.0)                # where the hand and foot pull the wheel and pedal (rad)
        self._last_t: float | None = None

    # ------------------------------------------------------------------ eyes
    def observe(self, t: float, x: float, y: float, heading: float) -> None:
        self._seen.append((t, (x, y, heading)))
        if self._origin is None:
            self._origin = (x, y)
        elif self._noise_t is None and math.hypot(x - self._origin[0], y - self._origin[1]) > START_MOVE_M:
            self._noise_t = t  # the drive has started: the motor-noise clock starts here

    def _perceived(self, t: float):
        # drop what is older than the delay, keeping the newest old-enough pose
        while len(self._seen) > 1 and self._seen[1][0] <= t - self.p.reaction_delay_s:
            self._seen.popleft()
        if not self._seen or self._seen[0][0] > t - self.p.reaction_delay_s:
            return None
        return self._seen[0][1]

    # ------------------------------------------------------------------ plan
    def make_plan(self, x: float, y: float) -> np.ndarray:
        """Start -> the gap it picks beside every obstacle ahead -> past the goal, smoothed."""
        spec = self.world.spec
        pts = [(x, y)]
        for cx, cy, r in sorted((c for c in spec.circles if c[0] > x), key=lambda c: c[0]):
            gy = widest_gap(self.world, cx, cy, r) + self.p.plan_noise_m * float(self._plan_rng.standard_normal())
            pts.append((cx, gy))
        end_y = pts[-1][1] if len(pts) > 1 else y
        pts += [(spec.goal_x_m + 0.5, end_y), (spec.goal_x_m + 0.5 + 2 * self.p.lookahead_m, end_y)]
        path = _resample(_smooth(np.array(pts, float)), PATH_STEP_M)
        d1 = np.gradient(path, axis=0)
        d2 = np.gradient(d1, axis=0)
        speed = np.maximum(np.hypot(*d1.T), 1e-12)
        self._curvature = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / speed**3
        self._progress = 0
        self.path = path
        return path

    def _advance_noise(self, t: float) -> None:
        """New motor-noise draws on a fixed time grid, so they depend on time, not on call counts."""
        if self._noise_t is None:
            return
        while self._noise_t + NOISE_STEP_S <= t + 1e-9:
            self._noise = (float(self._motor_rng.standard_normal()), float(self._motor_rng.standard_normal()))
            self._noise_t += NOISE_STEP_S

    def plan(self, t: float) -> None:
        """Update the intended wheel and pedal angles from the (delayed) view of the robot,
        then move the limbs toward them."""
        self._advance_noise(t)
        self.intent = self._intend(t)
        self._move_limbs(t)

    def _intend(self, t: float) -> tuple[float, float]:
        pose = self._perceived(t)
        p = self.p
        if pose is None:  # nothing seen yet: wheel straight, pedal for the cruise speed
            return 0.0, self.map.pedal_for(p.cruise_m_s)
        x, y, heading = pose
        if self.path is None:
            self.make_plan(x, y)
        if x >= self.world.spec.goal_x_m + 0.5:
            return 0.0, 0.0
        path = self.path
        window = slice(self._progress, min(len(path), self._progress + int(3 * p.lookahead_m / PATH_STEP_M) + 2))
        near = self._progress + int(np.argmin(np.hypot(*(path[window] - (x, y)).T)))
        self._progress = near
        ahead = min(len(path) - 1, near + int(p.lookahead_m / PATH_STEP_M))
        gx, gy = path[ahead]
        alpha = (math.atan2(gy - y, gx - x) - heading + math.pi) % (2 * math.pi) - math.pi
        preview = self._curvature[near: near + int(PREVIEW_LOOKAHEADS * p.lookahead_m / PATH_STEP_M) + 1]
        kappa = float(np.max(np.abs(preview))) if preview.size else 0.0
        v = min(p.cruise_m_s, math.sqrt(p.lateral_accel_m_s2 / kappa) if kappa > 1e-9 else math.inf)
        v = max(v, MIN_SPEED_M_S)
        steer = self.map.steer_for(v * 2.0 * math.sin(alpha) / p.lookahead_m)
        pedal = self.map.pedal_for(v)
        ns, np_ = self._noise
        steer += (p.motor_noise * abs(steer) + p.motor_floor_rad) * ns
        pedal += (p.motor_noise * abs(pedal) + p.motor_floor_rad) * np_
        return steer, pedal

    # ------------------------------------------------------------------ limbs
    def _move_limbs(self, t: float) -> None:
        """Advance the neuromuscular command toward the intent and the felt torque
        (both at the plan rate; between plans the limbs are fixed spring-dampers,
        which is also what the compiled servo loop assumes between calls)."""
        p, dev = self.p, self.device
        dt = 0.0 if self._last_t is None else max(0.0, t - self._last_t)
        self._last_t = t
        lag = 1.0 - math.exp(-dt * 2 * math.pi * p.bandwidth_hz)
        feel = 1.0 - math.exp(-dt / p.feel_time_s)
        steer, steer_rate, pedal, pedal_rate = self._reading
        hand, foot = self._pushed
        # felt external torque: what the wheel/pedal does beyond what the limbs push, by the internal model
        felt_now = (dev.steer_spring * steer + dev.steer_damping * steer_rate - hand,
                    dev.pedal_spring * pedal + dev.pedal_damping * pedal_rate - self._lever * foot)
        for k in (0, 1):
            self._command[k] += lag * (self.intent[k] - self._command[k])
            self._felt[k] += feel * (felt_now[k] - self._felt[k])
        self.aim = (self._command[0] + p.compliance * self._felt[0] / p.hand_stiffness,
                    self._command[1] + p.compliance * self._felt[1] / (p.foot_stiffness * self._lever))

    def limb_torques(self, steer: float, steer_rate: float, pedal: float, pedal_rate: float) -> tuple[float, float]:
        """Hand torque on the wheel (N·m) and foot force on the pedal (N)."""
        p = self.p
        hand = p.hand_stiffness * (self.aim[0] - steer) - p.hand_damping * steer_rate
        hand += p.tremor_nm * float(self._tremor_rng.standard_normal())
        foot = p.foot_stiffness * (self.aim[1] - pedal) - p.foot_damping * pedal_rate
        self._reading = (steer, steer_rate, pedal, pedal_rate)
        self._pushed = (hand, foot)
        return hand, foot
