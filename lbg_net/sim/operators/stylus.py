"""Simulated human operator of a haptic stylus tracing the reference paths of ch. 2.

Tasks (x right, y up, z out of the screen, m):

* :func:`square_task`: the square of experiment 1, gestures {down, right, up, left}
  of one size (10 cm by default);
* :func:`peg_task`: a peg-transfer-like task of experiment 2: lift the object off a
  peg (``out``), carry it over the other pegs with gestures of various sizes, put it
  down on another peg (``in``). Labels come from the thesis's set
  {right, up, left, down, in, out};
* :func:`stroke_task`: one basic gesture, as the thesis's training set recorded them
  ("performed each basic gesture ten times", ch. 2.4.2).

The operator models a person, not a result. It knows only its task (the path it
sees on the screen), what it sees of the tool (with a reaction delay) and what its
arm feels (the force through the arm's impedance); it never reads the guidance mode,
the gain or the study condition.

* Intent: a plan along the task, gesture by gesture, each at the skill's speed with a
  min-jerk (expert) or constant-speed (novice) profile, durations jittered per
  gesture. The next gesture starts when the planned motion and the dwell are over and,
  with ``next_gesture="on_arrival"`` (default), once the operator *sees* the tool within
  ``arrival_tolerance_m`` of the gesture's end (the corner or peg): one reaches a
  target, one does not tick off a schedule. ``"on_schedule"`` starts it on time
  whatever the tool does. Speed comes from the plan only: never from the tool's
  distance to the path, the guidance or the condition.
* Visual feedback (McRuer's crossover model: a person closing a loop on a seen error
  acts as an integrator with a delay): the error between where the operator intended
  the tool and where it saw it ``reaction_delay_s`` ago is integrated with gain
  ``visual_gain_1_s`` into a correction of the motor command, clamped to
  ``max_correction_m``. While moving, only the error across the gesture counts (the
  timing comes from the plan); at rest, the whole error.
* Motor output: the command (plan + slow motor drift ``wander_m`` + correction) is
  followed by the arm's equilibrium point with limited bandwidth (2nd order,
  ``hand_omega``, ``hand_zeta``: an under-damped novice overshoots corners).
* Arm impedance (equilibrium-point model): the arm pushes on the tool with
  f_h = K_a (h - x) + B_a (ḣ - ẋ) + tremor, K_a = ``arm_stiffness``, B_a =
  ``arm_damping``. The rendered force deflects the tool against this spring: the arm
  yields (at rest x = (K_a h + K x_d) / (K_a + K)); where the tool then differs
  from the intent, the visual loop pushes back (resists), bounded by
  ``max_correction_m``. A more compliant arm (lower K_a) yields more.

The operator also tells which gesture it is performing (:meth:`StylusOperator.gesture_at`):
the ground truth for training and evaluating the gesture models, never an input to
them. :func:`run_trial` runs a whole trial offline (no bus) on the simulated stylus.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass, fields, replace
from typing import Literal

import numpy as np

from lbg_net.bus.messages import StylusImpedanceCommand
from lbg_net.control.paths import Polyline
from lbg_net.sim.world.stylus import RenderedStylus

GESTURE_LABELS: tuple[str, ...] = ("right", "up", "left", "down", "in", "out")
IDLE = -1  # label index outside any gesture (before the start, after the end)
DIRECTIONS = {
    "right": (1.0, 0.0, 0.0),
    "left": (-1.0, 0.0, 0.0),
    "up": (0.0, 1.0, 0.0),
    "down": (0.0, -1.0, 0.0),
    "out": (0.0, 0.0, 1.0),
    "in": (0.0, 0.0, -1.0),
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
            raise ValueError(
                f"{len(self.labels)} gestures need {len(self.labels) + 1} points of 3 coordinates"
            )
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
        return TaskPath(
            f"{self.name}-back",
            self.points[::-1].copy(),
            tuple(OPPOSITE[lb] for lb in reversed(self.labels)),
        )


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
    return task_from_gestures(
        "square", start, [("down", side_m), ("right", side_m), ("up", side_m), ("left", side_m)]
    )


#: default peg task (experiment 2, the "more complex" one): lift off the top-right peg,
#: weave over the board, set down on another peg; 11 gestures of 1.5-7.5 cm, 43 cm in
#: all (the square: 4 gestures, 40 cm).
PEG_GESTURES: tuple[tuple[str, float], ...] = (
    ("out", 0.025),
    ("left", 0.07),
    ("down", 0.035),
    ("left", 0.045),
    ("down", 0.04),
    ("right", 0.075),
    ("down", 0.015),
    ("right", 0.04),
    ("up", 0.03),
    ("left", 0.03),
    ("in", 0.025),
)
PEG_START_M = (0.055, 0.045, -0.01)


def peg_task(
    seed: int | None = None, *, half_width_m: float = 0.06, half_height_m: float = 0.045
) -> TaskPath:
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


#: where basic-gesture strokes may lie (inside the Phantom Omni workspace, m)
STROKE_BOX_M = ((-0.065, -0.05, -0.025), (0.065, 0.05, 0.025))


def stroke_task(
    label: str, rng: np.random.Generator, lengths_m=(0.02, 0.10), lift_lengths_m=(0.015, 0.03)
) -> TaskPath:
    """One basic gesture ``label`` of a random length (``lift_lengths_m`` for in/out)
    from a random start, kept inside :data:`STROKE_BOX_M`."""
    if label not in DIRECTIONS:
        raise ValueError(f"unknown gesture {label!r} (known: {GESTURE_LABELS})")
    lo, hi = (np.asarray(b, dtype=float) for b in STROKE_BOX_M)
    d = np.asarray(DIRECTIONS[label])
    length = float(rng.uniform(*(lift_lengths_m if label in ("in", "out") else lengths_m)))
    length = min(length, float(np.abs(d) @ (hi - lo)))
    # start so that start + length * d stays in the box
    s_lo = np.where(d < 0, lo + length, lo)
    s_hi = np.where(d > 0, hi - length, hi)
    start = rng.uniform(s_lo, s_hi)
    return task_from_gestures(f"stroke-{label}", start, [(label, length)])


TASKS = {"square": square_task, "peg": peg_task}


# --------------------------------------------------------------------------- skill


@dataclass(frozen=True)
class StylusSkill:
    """How an operator moves. Units: m, s, N."""

    name: str = "expert"
    # intent: the plan
    speed_m_s: float = 0.12  # mean speed along a gesture (length / duration)
    duration_jitter: float = 0.05  # relative σ of each gesture's duration
    dwell_s: float = 0.15  # planned pause at each corner
    profile: str = "min_jerk"  # min_jerk | linear (constant speed, jerky corners)
    next_gesture: Literal["on_arrival", "on_schedule"] = "on_arrival"
    arrival_tolerance_m: float = 0.005  # "there": seen tool this close to the corner
    # perception and visual feedback
    reaction_delay_s: float = 0.12
    visual_gain_1_s: float = 3.0  # integral gain on the seen error (crossover ~ this, rad/s)
    max_correction_m: float = 0.02  # how far the operator will push against the tool
    # motor bandwidth of the arm's equilibrium point
    hand_omega: float = 30.0  # rad/s
    hand_zeta: float = 1.0  # damping ratio (< 1 overshoots)
    # arm impedance (names read by the phantom service's compiled servo)
    arm_stiffness: float = 150.0  # K_a, N/m
    arm_damping: float = 4.0  # B_a, N·s/m
    # noise
    wander_m: float = 0.001  # stationary σ of the slow motor drift
    wander_time_s: float = 0.8
    tremor_n: float = 0.02  # stationary σ of the tremor force
    tremor_time_s: float = 0.03

    def __post_init__(self) -> None:
        if self.profile not in ("min_jerk", "linear"):
            raise ValueError(f"profile must be min_jerk or linear (got {self.profile!r})")
        if self.next_gesture not in ("on_arrival", "on_schedule"):
            raise ValueError(
                f"next_gesture must be on_arrival or on_schedule (got {self.next_gesture!r})"
            )
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{f.name} must be a finite number >= 0 (got {v})")
        for name in ("speed_m_s", "hand_omega", "wander_time_s", "tremor_time_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0 (got {getattr(self, name)})")


STYLUS_PRESETS = {
    "expert": StylusSkill(),
    "novice": StylusSkill(
        name="novice",
        speed_m_s=0.07,
        duration_jitter=0.2,
        dwell_s=0.3,
        profile="linear",
        reaction_delay_s=0.2,
        visual_gain_1_s=2.0,
        hand_omega=12.0,
        hand_zeta=0.4,
        arm_stiffness=100.0,
        arm_damping=2.0,
        wander_m=0.006,
        wander_time_s=1.0,
        tremor_n=0.04,
    ),
}


def stylus_preset(skill: str, **changes) -> StylusSkill:
    if skill not in STYLUS_PRESETS:
        raise ValueError(f"unknown skill {skill!r} (known: {', '.join(STYLUS_PRESETS)})")
    return replace(STYLUS_PRESETS[skill], **changes)


def blend_skill(u: float, name: str) -> StylusSkill:
    """The skill a fraction ``u`` of the way from the novice (0) to the expert (1) preset:
    every number interpolated linearly; the velocity profile is the expert's from u >= 0.5."""
    if not 0.0 <= u <= 1.0:
        raise ValueError(f"skill fraction must be in [0, 1] (got {u})")
    nov, exp = STYLUS_PRESETS["novice"], STYLUS_PRESETS["expert"]
    values = {
        f.name: (1 - u) * getattr(nov, f.name) + u * getattr(exp, f.name)
        for f in fields(StylusSkill)
        if isinstance(getattr(nov, f.name), float)
    }
    return replace(nov, name=name, profile=exp.profile if u >= 0.5 else nov.profile, **values)


def _min_jerk(tau: float) -> float:
    return tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))


@dataclass(frozen=True)
class _Gesture:
    """One planned gesture: where from and to, how long its motion takes."""

    p0: np.ndarray
    p1: np.ndarray
    duration_s: float
    label: int  # index into GESTURE_LABELS
    direction: np.ndarray  # unit vector p0 -> p1


# --------------------------------------------------------------------------- operator


class StylusOperator:
    """A simulated operator tracing ``task`` with ``skill`` (see the module docstring).

    Parameters
    ----------
    task : TaskPath
    skill : StylusSkill
    seed : int, random_state of the duration jitter, drift and tremor (one stream each)
    laps : int, how many times to trace the task (0: forever); an open task is traced
        back and forth (peg transfer "to the other side and back again")
    start_delay_s : float, rest before the first gesture

    Drive it with :meth:`hand_force` at the servo rate (monotonic ``now``); the plan
    advances with it. :attr:`finished` / :attr:`finish_time_s` say when the last
    gesture was completed.
    """

    def __init__(
        self,
        task: TaskPath,
        skill: StylusSkill = STYLUS_PRESETS["expert"],
        seed: int = 0,
        laps: int = 1,
        start_delay_s: float = 0.3,
    ):
        self.task = task
        self.skill = skill
        self.laps = laps
        self.start_delay_s = start_delay_s
        # one stream per use, so a seed is the same subject at any loop rate: laps are
        # planned as the run reaches them, the drift and tremor draw every cycle
        self.rng = np.random.default_rng(seed)  # the plan's duration jitter
        self._wander_rng = np.random.default_rng([seed, 1])
        self._tremor_rng = np.random.default_rng([seed, 2])
        self.lap_plans: list[tuple[float, ...]] = []  # planned durations of each lap, s
        self._queue: deque[_Gesture] = deque()
        self._lap = 0
        self._plan_lap()
        self._current: _Gesture | None = None  # None: resting before the first gesture
        self._started_at = start_delay_s  # plan time the current gesture (or the rest) began
        self._starts: list[float] = []  # start times of performed gestures, and their labels
        self._labels: list[int] = []
        self.finish_time_s: float | None = None
        self._t0: float | None = None
        self._t_last = 0.0
        self._t = 0.0
        self.hand = None
        self.hand_v = np.zeros(3)
        self.wander = np.zeros(3)
        self.tremor = np.zeros(3)
        self.correction = np.zeros(3)
        self.intent = task.points[0].astype(float).copy()
        self._seen: deque[tuple[float, np.ndarray, np.ndarray]] = deque()  # (t, x, error)

    # -- plan ------------------------------------------------------------------
    def _plan_lap(self) -> None:
        if self.laps and self._lap >= self.laps:
            return
        path = self.task if (self.task.closed or self._lap % 2 == 0) else self.task.reversed()
        s = self.skill
        durations = []
        for i, label in enumerate(path.labels):
            p0, p1 = path.points[i].astype(float), path.points[i + 1].astype(float)
            nominal = float(np.linalg.norm(p1 - p0)) / s.speed_m_s
            jitter = max(0.5, 1.0 + s.duration_jitter * float(self.rng.standard_normal()))
            durations.append(nominal * jitter)
            u = (p1 - p0) / max(float(np.linalg.norm(p1 - p0)), 1e-12)
            self._queue.append(_Gesture(p0, p1, nominal * jitter, GESTURE_LABELS.index(label), u))
        self.lap_plans.append(tuple(durations))
        self._lap += 1

    @property
    def planned_time_s(self) -> float:
        """Duration of the first lap's plan: start delay, motions and dwells (the time it
        takes when every corner is reached on schedule)."""
        return self.start_delay_s + sum(self.lap_plans[0]) + self.skill.dwell_s * len(
            self.lap_plans[0]
        )

    @property
    def finished(self) -> bool:
        return self.finish_time_s is not None

    def gesture_at(self, t: float) -> int:
        """Index into GESTURE_LABELS of the gesture performed ``t`` s after the start
        (from its motion start to the next one's), IDLE before the first gesture and
        after the last; times ahead of the operator's clock get the current gesture."""
        if self.finish_time_s is not None and t >= self.finish_time_s:
            return IDLE
        i = bisect.bisect_right(self._starts, t) - 1
        return IDLE if i < 0 else self._labels[i]

    def _advance(self, t: float, seen_x: np.ndarray | None) -> None:
        """Start the next gesture if the current one is over (see ``next_gesture``)."""
        g, s = self._current, self.skill
        if self.finish_time_s is not None:
            return
        if g is None:
            due = t >= self.start_delay_s
        else:
            due = t >= self._started_at + g.duration_s + s.dwell_s
            if due and s.next_gesture == "on_arrival":
                gap = None if seen_x is None else seen_x - g.p1
                due = gap is not None and math.sqrt(gap @ gap) <= s.arrival_tolerance_m
        if not due:
            return
        if not self._queue:
            self._plan_lap()
        if not self._queue:
            self.finish_time_s = t
            self._current = None
            return
        self._current = self._queue.popleft()
        self._started_at = t
        self._starts.append(t)
        self._labels.append(self._current.label)
        if len(self._starts) > 8192:  # lapping forever: forget the distant past
            del self._starts[:4096], self._labels[:4096]

    def _intent_at(self, t: float) -> tuple[np.ndarray, np.ndarray | None]:
        """Intended tool position at plan time ``t`` and the gesture direction while
        moving (None at rest)."""
        g = self._current
        if g is None:
            return self.intent, None
        tau = (t - self._started_at) / g.duration_s
        if tau >= 1.0:
            return g.p1, None
        shape = _min_jerk(tau) if self.skill.profile == "min_jerk" else tau
        return g.p0 + shape * (g.p1 - g.p0), g.direction

    # -- hand ------------------------------------------------------------------
    def start(self, now: float, tool_position_m: np.ndarray) -> None:
        """Start the clock at ``now`` with the hand on the tool."""
        self._t0 = self._t_last = now
        self.hand = np.array(tool_position_m, dtype=float).reshape(3)
        self.hand_v = np.zeros(3)

    def elapsed(self, now: float) -> float:
        return 0.0 if self._t0 is None else now - self._t0

    @staticmethod
    def _ou(
        state: np.ndarray, sigma: float, tau: float, dt: float, rng: np.random.Generator
    ) -> np.ndarray:
        if sigma <= 0.0:
            return state
        a = math.exp(-dt / tau)
        return a * state + sigma * math.sqrt(1.0 - a * a) * rng.standard_normal(3)

    def _perceive(self, t: float, x: np.ndarray, error: np.ndarray) -> tuple | None:
        """Record what the tool does now; return (x, error) as seen ``reaction_delay_s`` ago."""
        seen = self._seen
        seen.append((t, x, error))
        horizon = t - self.skill.reaction_delay_s
        while len(seen) > 1 and seen[1][0] <= horizon:
            seen.popleft()
        return seen[0] if seen[0][0] <= horizon else None

    def hand_force(self, now: float, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Force of the hand on the tool (N, (3,)) at monotonic ``now``, tool at ``x``, ``v``."""
        if self._t0 is None:
            self.start(now, x)
        s = self.skill
        dt = now - self._t_last
        self._t_last = now
        x = np.array(x, dtype=float).reshape(3)
        if dt > 0.0:
            t = now - self._t0
            intent, direction = self._intent_at(t)
            error = intent - x
            if direction is not None:  # while moving, the timing is the plan's
                error = error - (error @ direction) * direction
            seen = self._perceive(t, x, error)
            if seen is not None:
                self.correction = self.correction + s.visual_gain_1_s * dt * seen[2]
                norm = math.sqrt(self.correction @ self.correction)
                if norm > s.max_correction_m:
                    self.correction *= s.max_correction_m / norm
            self._advance(t, None if seen is None else seen[1])
            self.intent, _ = self._intent_at(t)
            self.wander = self._ou(self.wander, s.wander_m, s.wander_time_s, dt, self._wander_rng)
            self.tremor = self._ou(self.tremor, s.tremor_n, s.tremor_time_s, dt, self._tremor_rng)
            target = self.intent + self.wander + self.correction
            w = s.hand_omega
            # the arm's equilibrium point follows the command (2nd order, semi-implicit Euler)
            acc = w * w * (target - self.hand) - 2.0 * s.hand_zeta * w * self.hand_v
            self.hand_v = self.hand_v + acc * dt
            self.hand = self.hand + self.hand_v * dt
        return s.arm_stiffness * (self.hand - x) + s.arm_damping * (self.hand_v - v) + self.tremor


def make_operator(
    task: str, skill: str, seed: int = 0, laps: int = 1, task_seed: int | None = None
) -> StylusOperator:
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
    finished : bool, the operator completed its last gesture within the time limit
    """

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    guidance_n: np.ndarray
    human_n: np.ndarray
    labels: np.ndarray
    task: TaskPath
    finished: bool = True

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


def run_trial(
    operator: StylusOperator,
    *,
    stiffness: float = 0.0,
    damping: float = 0.0,
    device=None,
    dt: float = 1e-3,
    settle_s: float = 0.3,
    max_s: float = 120.0,
) -> StylusTrial:
    """Trace ``operator``'s task on a simulated stylus with constant guidance, until
    ``settle_s`` after the operator finished (or ``max_s``).

    ``stiffness`` (N/m) and ``damping`` (N·s/m) guide towards the whole task path
    through :class:`~lbg_net.control.stylus_render.StylusRenderer` (as CS-HG does with
    K = 118 N/m); 0 is no guidance. ``device`` defaults to a
    :class:`~lbg_net.sim.world.stylus.RenderedStylus` at the task's start."""
    dev = device or RenderedStylus()
    dev.reset(operator.task.points[0])
    if stiffness > 0.0 or damping > 0.0:
        dev.set_command(
            StylusImpedanceCommand(
                seq=0,
                stamp_s=0.0,
                stiffness=stiffness,
                damping=damping,
                force_limit=dev.limits.force_peak,
                valid_until_s=math.inf,
                path_m=tuple(operator.task.points.reshape(-1)),
            ),
            0.0,
        )
    rows_x, rows_v, rows_g, rows_h, labels, times = [], [], [], [], [], []
    n_max = int(max_s / dt) + 1
    for i in range(n_max):
        now = i * dt
        x, v, f = dev.servo(now)
        h = operator.hand_force(now, x, v)
        dev.apply_human(h)
        dev.step(dt)
        times.append(now)
        rows_x.append(x), rows_v.append(v), rows_g.append(f), rows_h.append(h)
        labels.append(operator.gesture_at(operator.elapsed(now)))
        end = operator.finish_time_s
        if end is not None and operator.elapsed(now) >= end + settle_s:
            break
    return StylusTrial(
        np.array(times),
        np.array(rows_x),
        np.array(rows_v),
        np.array(rows_g),
        np.array(rows_h),
        np.array(labels, dtype=int),
        operator.task,
        operator.finished,
    )
