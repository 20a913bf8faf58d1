"""Simulated human operator of a haptic stylus tracing the reference paths of ch. 2.

Tasks (x right, y up, z out of the screen, m):

* :func:`square_task`: the square of experiment 1, gestures {down, right, up, left}
  of one size (10 cm by default);
* :func:`peg_task`: a peg-transfer-like task of experiment 2: lift the object off a
  peg (``out``), carry it over the other pegs with gestures of various sizes, put it
  down on another peg (``in``). Labels come from the thesis's set
  {right, up, left, down, in, out}.

The operator is a hand that follows a planned motion along the path, coupled to the
tool by a compliant arm (spring-damper): f_h = K_a (h - x) + B_a (ḣ - ẋ) + tremor.
Because the arm is compliant, a guidance force shifts where the tool ends up (at rest
x = (K_a h + K x_d) / (K_a + K)), so guidance visibly changes the path.

* expert: minimum-jerk motion per gesture, a stiff, well-damped hand that tracks its
  plan closely, little wander (intended-path drift) and tremor;
* novice: slower, constant-speed (jerky) gestures, an under-damped hand that overshoots
  corners, a slowly wandering intention (Ornstein-Uhlenbeck, several mm) and more tremor.

The operator also tells which gesture it is performing at each instant
(:meth:`StylusOperator.gesture_at`): the ground-truth segmentation for training the
ch. 2 gesture models. :func:`run_trial` runs a whole trial offline (no bus) on the
simulated stylus and returns positions, velocities, forces and labels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from lbg_net.bus.messages import StylusImpedanceCommand
from lbg_net.control.paths import Polyline
from lbg_net.sim.world.stylus import RenderedStylus

GESTURE_LABELS: tuple[str, ...] = ("right", "up", "left", "down", "in", "out")
IDLE = -1   # label index outside any gesture (before the start, after the end)
DIRECTIONS = {
    "right": (1.0, 0.0, 0.0), "left": (-1.0, 0.0, 0.0),
    "up": (0.0, 1.0, 0.0), "down": (0.0, -1.0, 0.0),
    "out": (0.0, 0.0, 1.0), "in": (0.0, 0.0, -1.0),
}
OPPOSITE = {"right": "left", "left": "right", "up": "down", "down": "up", "in": "out", "out": "in"}


# --------------------------------------------------------------------------- tasks


@dataclass(frozen=True)
class TaskPath:
    """A reference path made of straight gestures.

    Attributes
    ----------
    name : str
    points : ndarray (n + 1, 3), m, the corners
    labels : tuple of n str, the gesture of each segment (from GESTURE_LABELS)
    """

    name: str
    points: np.ndarray
    labels: tuple[str, ...]

    def __post_init__(self) -> None:
        if self.points.shape != (len(self.labels) + 1, 3):
            raise ValueError(f"{len(self.labels)} gestures need {len(self.labels) + 1} points of 3 coordinates")
        unknown = set(self.labels) - set(GESTURE_LABELS)
        if unknown:
            raise ValueError(f"unknown gesture labels {sorted(unknown)} (known: {GESTURE_LABELS})")

    @property
    def polyline(self) -> Polyline:
        return Polyline(self.points)

    @property
    def closed(self) -> bool:
        return bool(np.allclose(self.points[0], self.points[-1]))

    @property
    def label_indices(self) -> np.ndarray:
        return np.array([GESTURE_LABELS.index(lb) for lb in self.labels])

    def reversed(self) -> TaskPath:
        """The same path traced backwards (peg transfer "and back again")."""
        return TaskPath(f"{self.name}-back", self.points[::-1].copy(),
                        tuple(OPPOSITE[lb] for lb in reversed(self.labels)))


def task_from_gestures(name: str, start_m, gestures: list[tuple[str, float]]) -> TaskPath:
    """Chain gestures ``(label, length m)`` from ``start_m``."""
    pts = [np.asarray(start_m, dtype=float)]
    for label, length in gestures:
        if label not in DIRECTIONS:
            raise ValueError(f"unknown gesture {label!r} (known: {GESTURE_LABELS})")
        if not length > 0:
            raise ValueError(f"gesture {label!r} needs a length > 0 (got {length})")
        pts.append(pts[-1] + length * np.asarray(DIRECTIONS[label]))
    return TaskPath(name, np.array(pts), tuple(lb for lb, _ in gestures))


def square_task(side_m: float = 0.10, center_m=(0.0, 0.0, 0.0)) -> TaskPath:
    """The square of experiment 1: {down, right, up, left} from the top-left corner."""
    c = np.asarray(center_m, dtype=float)
    start = c + np.array([-side_m / 2, side_m / 2, 0.0])
    return task_from_gestures("square", start, [("down", side_m), ("right", side_m),
                                                ("up", side_m), ("left", side_m)])


#: default peg task: lift off the top-right peg, weave over the board, set down
#: on a peg at the lower left; gestures of 2-7 cm.
PEG_GESTURES: tuple[tuple[str, float], ...] = (
    ("out", 0.025), ("left", 0.06), ("down", 0.03), ("left", 0.025), ("down", 0.04),
    ("right", 0.02), ("left", 0.05), ("in", 0.025),
)
PEG_START_M = (0.05, 0.035, -0.01)


def peg_task(seed: int | None = None, *, half_width_m: float = 0.06, half_height_m: float = 0.045) -> TaskPath:
    """A peg-transfer-like task of gestures with variable sizes.

    ``seed=None`` gives the fixed default (:data:`PEG_GESTURES`); a seed draws a new
    route inside the board (``±half_width_m`` × ``±half_height_m``): out, 3-5
    alternating horizontal/vertical carries of 1.5-7 cm, in."""
    if seed is None:
        return task_from_gestures("peg", PEG_START_M, list(PEG_GESTURES))
    rng = np.random.default_rng(seed)
    lift = float(rng.uniform(0.015, 0.03))
    pos = np.array([rng.uniform(0, half_width_m), rng.uniform(0, half_height_m), -0.01])
    start = pos.copy()
    gestures: list[tuple[str, float]] = [("out", lift)]
    n_moves = int(rng.integers(3, 6))
    axis = int(rng.integers(0, 2))
    for _ in range(n_moves):
        bound = half_width_m if axis == 0 else half_height_m
        for _attempt in range(20):
            length = float(rng.uniform(0.015, 0.07))
            sign = 1.0 if rng.random() < 0.5 else -1.0
            if abs(pos[axis] + sign * length) <= bound:
                break
        else:  # no room that way: go back towards the middle
            sign, length = -math.copysign(1.0, pos[axis]), 0.015
        pos[axis] += sign * length
        label = ("right" if sign > 0 else "left") if axis == 0 else ("up" if sign > 0 else "down")
        gestures.append((label, length))
        axis = 1 - axis
    gestures.append(("in", lift))
    return task_from_gestures(f"peg-{seed}", start, gestures)


TASKS = {"square": square_task, "peg": peg_task}


# --------------------------------------------------------------------------- skill


@dataclass(frozen=True)
class StylusSkill:
    """How an operator moves. Units: m, s, N."""

    name: str = "expert"
    speed_m_s: float = 0.12          # mean speed along a gesture (length / duration)
    duration_jitter: float = 0.05    # relative σ of each gesture's duration
    dwell_s: float = 0.15            # pause at each corner
    profile: str = "min_jerk"        # min_jerk | linear (constant speed, jerky corners)
    hand_omega: float = 30.0         # rad/s, bandwidth of the hand following its plan
    hand_zeta: float = 1.0           # hand damping ratio (< 1 overshoots)
    arm_stiffness: float = 150.0     # K_a, N/m, hand-to-tool coupling
    arm_damping: float = 4.0         # B_a, N·s/m
    wander_m: float = 0.001          # stationary σ of the drift of the intended path
    wander_time_s: float = 0.8
    tremor_n: float = 0.02           # stationary σ of the tremor force
    tremor_time_s: float = 0.03


STYLUS_PRESETS = {
    "expert": StylusSkill(),
    "novice": StylusSkill(
        name="novice", speed_m_s=0.07, duration_jitter=0.2, dwell_s=0.3, profile="linear",
        hand_omega=12.0, hand_zeta=0.4, arm_stiffness=100.0, arm_damping=2.0,
        wander_m=0.006, wander_time_s=1.0, tremor_n=0.12,
    ),
}


def stylus_preset(skill: str, **changes) -> StylusSkill:
    if skill not in STYLUS_PRESETS:
        raise ValueError(f"unknown skill {skill!r} (known: {', '.join(STYLUS_PRESETS)})")
    return replace(STYLUS_PRESETS[skill], **changes)


def _min_jerk(tau: float) -> float:
    return tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))


@dataclass(frozen=True)
class _Move:
    t0: float         # motion start (s from the operator's start)
    t1: float         # motion end
    t_end: float      # end of the dwell after it: next move starts here
    p0: np.ndarray
    p1: np.ndarray
    label: int        # index into GESTURE_LABELS


# --------------------------------------------------------------------------- operator


class StylusOperator:
    """A simulated operator tracing ``task`` with ``skill``.

    Parameters
    ----------
    task : TaskPath
    skill : StylusSkill
    seed : int, random_state of the jitter, wander and tremor
    laps : int, how many times to trace the task (0: forever); an open task is traced
        back and forth (peg transfer "to the other side and back again")
    start_delay_s : float, rest before the first gesture
    """

    def __init__(self, task: TaskPath, skill: StylusSkill = STYLUS_PRESETS["expert"], seed: int = 0,
                 laps: int = 1, start_delay_s: float = 0.3):
        self.task = task
        self.skill = skill
        self.laps = laps
        self.start_delay_s = start_delay_s
        # one stream per use: laps are planned as the run reaches them, so with one shared
        # stream the plan of lap 2 would depend on how many servo cycles drew wander and
        # tremor before it (timing-dependent over the bus), i.e. the same seed would be a
        # different subject in every run
        self.rng = np.random.default_rng(seed)  # the plan's duration jitter
        self._wander_rng = np.random.default_rng([seed, 1])
        self._tremor_rng = np.random.default_rng([seed, 2])
        self._moves: list[_Move] = []
        self._lap = 0
        self._cursor = 0
        self._t0: float | None = None
        self._t_last = 0.0
        self.hand = None
        self.hand_v = np.zeros(3)
        self.wander = np.zeros(3)
        self.tremor = np.zeros(3)
        self._plan_lap(start_delay_s)

    # -- plan ------------------------------------------------------------------
    def _plan_lap(self, t: float) -> None:
        if self.laps and self._lap >= self.laps:
            return
        path = self.task if (self.task.closed or self._lap % 2 == 0) else self.task.reversed()
        s = self.skill
        for i, label in enumerate(path.labels):
            p0, p1 = path.points[i], path.points[i + 1]
            nominal = float(np.linalg.norm(p1 - p0)) / s.speed_m_s
            duration = nominal * max(0.5, 1.0 + s.duration_jitter * float(self.rng.standard_normal()))
            self._moves.append(_Move(t, t + duration, t + duration + s.dwell_s, p0, p1,
                                     GESTURE_LABELS.index(label)))
            t += duration + s.dwell_s
        self._lap += 1

    @property
    def end_time_s(self) -> float:
        """Time (from the start) at which the planned motion ends (inf when lapping forever)."""
        return math.inf if self.laps == 0 else self._moves[-1].t_end

    def _move_at(self, t: float) -> _Move | None:
        """The move whose [t0, t_end) holds ``t`` (planning more laps as needed)."""
        while self._moves[-1].t_end <= t and (self.laps == 0 or self._lap < self.laps):
            self._plan_lap(self._moves[-1].t_end)
            if len(self._moves) > 4096:  # lapping forever: forget the distant past
                drop = len(self._moves) - 64
                del self._moves[:drop]
                self._cursor = max(0, self._cursor - drop)
        if t < self._moves[0].t0 or t >= self._moves[-1].t_end:
            return None
        c = min(self._cursor, len(self._moves) - 1)
        if self._moves[c].t0 > t:
            c = 0
        while self._moves[c].t_end <= t:
            c += 1
        self._cursor = c
        return self._moves[c]

    def reference(self, t: float) -> np.ndarray:
        """Planned hand position (m) at ``t`` s after the start, before wander."""
        m = self._move_at(t)
        if m is None:
            return (self._moves[0].p0 if t < self._moves[0].t0 else self._moves[-1].p1).copy()
        if t >= m.t1:
            return m.p1.copy()
        tau = (t - m.t0) / (m.t1 - m.t0)
        shape = _min_jerk(tau) if self.skill.profile == "min_jerk" else tau
        return m.p0 + shape * (m.p1 - m.p0)

    def gesture_at(self, t: float) -> int:
        """Index into GESTURE_LABELS of the gesture performed ``t`` s after the start
        (from its motion start to the next one's), IDLE before the start and after the end."""
        m = self._move_at(t)
        return IDLE if m is None else m.label

    def done(self, t: float) -> bool:
        return t >= self.end_time_s

    # -- hand ------------------------------------------------------------------
    def start(self, now: float, tool_position_m: np.ndarray) -> None:
        """Start the clock at ``now`` with the hand on the tool."""
        self._t0 = self._t_last = now
        self.hand = np.array(tool_position_m, dtype=float).reshape(3)
        self.hand_v = np.zeros(3)

    def elapsed(self, now: float) -> float:
        return 0.0 if self._t0 is None else now - self._t0

    @staticmethod
    def _ou(state: np.ndarray, sigma: float, tau: float, dt: float, rng: np.random.Generator) -> np.ndarray:
        if sigma <= 0.0:
            return state
        a = math.exp(-dt / tau)
        return a * state + sigma * math.sqrt(1.0 - a * a) * rng.standard_normal(3)

    def hand_force(self, now: float, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Force of the hand on the tool (N, (3,)) at monotonic ``now``, tool at ``x``, ``v``."""
        if self._t0 is None:
            self.start(now, x)
        s = self.skill
        dt = now - self._t_last
        self._t_last = now
        t = now - self._t0
        if dt > 0.0:
            self.wander = self._ou(self.wander, s.wander_m, s.wander_time_s, dt, self._wander_rng)
            self.tremor = self._ou(self.tremor, s.tremor_n, s.tremor_time_s, dt, self._tremor_rng)
            target = self.reference(t) + self.wander
            w = s.hand_omega
            # the hand follows its (drifting) plan as a 2nd-order system (semi-implicit Euler)
            acc = w * w * (target - self.hand) - 2.0 * s.hand_zeta * w * self.hand_v
            self.hand_v = self.hand_v + acc * dt
            self.hand = self.hand + self.hand_v * dt
        return s.arm_stiffness * (self.hand - x) + s.arm_damping * (self.hand_v - v) + self.tremor


def make_operator(task: str, skill: str, seed: int = 0, laps: int = 1, task_seed: int | None = None) -> StylusOperator:
    """Operator for a named task (``square`` | ``peg``) and skill (``expert`` | ``novice``)."""
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r} (known: {', '.join(TASKS)})")
    path = square_task() if task == "square" else peg_task(task_seed)
    return StylusOperator(path, stylus_preset(skill), seed=seed, laps=laps)


# --------------------------------------------------------------------------- offline trial


@dataclass(frozen=True)
class StylusTrial:
    """One simulated trial sampled at the servo rate.

    Attributes
    ----------
    t : (N,) s from the start
    x : (N, 3) m, tool position
    v : (N, 3) m/s, tool velocity
    guidance_n : (N, 3) N, rendered guidance force
    human_n : (N, 3) N, the hand's force
    labels : (N,) int, gesture index into GESTURE_LABELS (IDLE = -1 outside gestures)
    task : TaskPath
    """

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    guidance_n: np.ndarray
    human_n: np.ndarray
    labels: np.ndarray
    task: TaskPath

    def rmse_m(self) -> float:
        """RMSE of the tool to the reference path over the trial (m)."""
        from lbg_net.study.metrics import rmse_to_path

        return rmse_to_path(self.x, self.task.polyline)

    def observations(self, rate_hz: float = 50.0) -> tuple[np.ndarray, np.ndarray]:
        """Ch. 2 features (x, ẋ, ẍ): (n, 9) at ``rate_hz`` and their labels (n,).

        ẍ is the central difference of the servo-rate velocity, then every k-th
        sample is kept (k = servo rate / rate_hz)."""
        dt = float(np.median(np.diff(self.t)))
        k = max(1, round(1.0 / (rate_hz * dt)))
        acc = np.gradient(self.v, dt, axis=0)
        obs = np.hstack([self.x, self.v, acc])[::k]
        return obs, self.labels[::k]


def run_trial(operator: StylusOperator, *, stiffness: float = 0.0, damping: float = 0.0,
              device=None, dt: float = 1e-3, settle_s: float = 0.3,
              max_s: float = 120.0) -> StylusTrial:
    """Trace ``operator``'s task on a simulated stylus with constant guidance.

    ``stiffness`` (N/m) and ``damping`` (N·s/m) guide towards the whole task path
    through :class:`~lbg_net.control.stylus_render.StylusRenderer` (as CS-HG does with
    K = 118 N/m); 0 is no guidance. ``device`` defaults to a
    :class:`~lbg_net.sim.world.stylus.RenderedStylus` at the task's start."""
    dev = device or RenderedStylus()
    dev.reset(operator.task.points[0])
    if stiffness > 0.0 or damping > 0.0:
        dev.set_command(StylusImpedanceCommand(
            seq=0, stamp_s=0.0, stiffness=stiffness, damping=damping, force_limit=dev.limits.force_peak,
            valid_until_s=math.inf, path_m=tuple(operator.task.points.reshape(-1))), 0.0)
    n = int(min(operator.end_time_s + settle_s, max_s) / dt) + 1
    out = {k: np.empty((n, 3)) for k in ("x", "v", "g", "h")}
    labels = np.empty(n, dtype=int)
    t = np.arange(n) * dt
    for i in range(n):
        x, v, f = dev.servo(t[i])
        h = operator.hand_force(t[i], x, v)
        dev.apply_human(h)
        dev.step(dt)
        out["x"][i], out["v"][i], out["g"][i], out["h"][i] = x, v, f, h
        labels[i] = operator.gesture_at(operator.elapsed(t[i]))
    return StylusTrial(t, out["x"], out["v"], out["g"], out["h"], labels, operator.task)
