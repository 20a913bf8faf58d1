"""Lock-step simulation of one chapter 2 trial: the simulated stylus (eq. 3) and
operator at 1 kHz, inference and stylus guidance at 50 Hz, through the same
:class:`~lbg_net.guidance.inference.InferenceEngine`, :class:`~lbg_net.guidance.stylus.StylusGuidance`
and :class:`~lbg_net.control.stylus_render.StylusRenderer` the services run,
stepped in one loop without the bus (faster than real time).

As over the bus, the command computed in a control cycle reaches the device's
renderer in that cycle and is rendered until the next one (or until it expires).

The operator is :class:`~lbg_net.sim.operators.stylus.StylusOperator` as is: its plan,
its perception and its arm; nothing here changes its pace. The trial ends
``settle_s`` after the operator completed its last gesture (or at ``max_time_s``).

Metrics (ch. 2.2.2) on the 50 Hz samples of the task (from the operator's first
gesture to its completion of the last): completion time, path length, N-MS (eq. 1),
AAE (eq. 2, steps shorter than ``aae_min_step_m`` have no direction and are
skipped), plus the RMSE to the path, the mean rendered stiffness and the mean
magnitude of the hand's force (how hard the operator pushed).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lbg_net.control.passivity import STYLUS_TANK, Passivity, TankParams, tank_or_none
from lbg_net.control.paths import Polyline
from lbg_net.sim.operators.stylus import StylusOperator, StylusSkill, TaskPath
from lbg_net.sim.world.stylus import RenderedStylus, SimStylusParams
from lbg_net.guidance.inference import InferenceEngine
from lbg_net.bus.messages import StylusState
from lbg_net.study.metrics import (
    average_angular_error,
    completion_time,
    desired_directions_from_path,
    normalized_motion_smoothness,
    path_length,
    rmse_to_path,
)
from lbg_net.guidance.stylus import StylusGuidance

SERVO_HZ = 1000
CONTROL_EVERY = 20  # servo cycles per 50 Hz control cycle
RIG = "sim"

#: 50 Hz columns of a trial
COLUMNS = (
    "t",
    "px",
    "py",
    "pz",
    "vx_s",
    "vy_s",
    "vz_s",
    "fx",
    "fy",
    "fz",
    "label",
    "stiffness",
    "hand_force_n",
)
METRICS = ("time_s", "path_length_m", "n_ms", "aae_deg")


@dataclass(frozen=True)
class TrialSetup:
    stylus: SimStylusParams = field(default_factory=SimStylusParams)
    settle_s: float = 0.3  # simulated after the operator finished (not part of the metrics)
    max_time_s: float = 60.0
    aae_min_step_m: float = 1e-4  # at 50 Hz: 5 mm/s
    #: the renderer's energy tank (``none``: the law as printed, as the thesis)
    passivity: Passivity = "tank"
    tank: TankParams = STYLUS_TANK


@dataclass
class GuidedTrial:
    """One run: 50 Hz columns (see COLUMNS), the task, and the chapter 2 metrics."""

    data: dict[str, np.ndarray]
    task: TaskPath
    start_index: int
    end_index: int
    finished: bool
    metrics: dict[str, float] = field(default_factory=dict)
    step_times_s: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def positions(self) -> np.ndarray:
        return np.column_stack([self.data[c] for c in ("px", "py", "pz")])


def trial_metrics(
    t: np.ndarray, x: np.ndarray, path: Polyline, min_step_m: float
) -> dict[str, float]:
    """time_s, path_length_m, n_ms, aae_deg, rmse_mm of one task's 50 Hz samples."""
    desired = desired_directions_from_path(x, path)
    return {
        "time_s": completion_time(t),
        "path_length_m": path_length(x),
        "n_ms": normalized_motion_smoothness(t, x),
        "aae_deg": average_angular_error(x, desired, min_step=min_step_m),
        "rmse_mm": 1e3 * rmse_to_path(x, path),
    }


def _state(now: float, x: np.ndarray, v: np.ndarray, f: np.ndarray) -> StylusState:
    return StylusState(
        seq=0,
        stamp_s=now,
        position_m=(float(x[0]), float(x[1]), float(x[2])),
        velocity_m_s=(float(v[0]), float(v[1]), float(v[2])),
        force_n=(float(f[0]), float(f[1]), float(f[2])),
        buttons=0,
        fault=0,
    )


def run_guided_trial(
    task: TaskPath,
    skill: StylusSkill,
    *,
    seed: int = 0,
    guidance: StylusGuidance | None = None,
    engine: InferenceEngine | None = None,
    setup: TrialSetup | None = None,
    timing: bool = False,
) -> GuidedTrial:
    """Trace ``task`` once with ``skill``; guidance (and the engine its learned modes need) optional.

    ``timing``: record the wall time of each 50 Hz inference + guidance step."""
    import time

    setup = setup or TrialSetup()
    op = StylusOperator(task, skill, seed=seed)
    dev = RenderedStylus(setup.stylus, tank=tank_or_none(setup.passivity, setup.tank))
    dev.reset(task.points[0])
    if engine is not None:
        engine.reset(RIG)
    path = task.polyline
    dt = 1.0 / SERVO_HZ
    n_steps = int(setup.max_time_s * SERVO_HZ)
    rows: list[tuple] = []
    steps: list[float] = []
    out = None
    k_now = 0.0
    h = np.zeros(3)
    end_at: float | None = None
    started_row = ended_row = None
    for i in range(n_steps):
        now = i * dt
        x, v, f = dev.servo(now)
        if i % CONTROL_EVERY == 0:
            msg = _state(now, x, v, f)
            t0 = time.perf_counter()
            if engine is not None:
                out = engine.step(RIG, {"stylus": msg})
            if guidance is not None:
                cmd = guidance.command(now, i, out, msg)
                if cmd is not None:
                    dev.set_command(cmd, now)
                    k_now = cmd.stiffness
            if timing:
                steps.append(time.perf_counter() - t0)
            label = op.gesture_at(op.elapsed(now))
            if started_row is None and label >= 0:
                started_row = len(rows)
            if end_at is None and op.finished:
                end_at, ended_row = now, len(rows)
            rows.append((now, *x, *v, *f, label, k_now, float(np.linalg.norm(h))))
            if end_at is not None and now - end_at >= setup.settle_s:
                break
        h = op.hand_force(now, x, v)
        dev.apply_human(h)
        dev.step(dt)
    data = {c: np.array([r[k] for r in rows]) for k, c in enumerate(COLUMNS)}
    finished = end_at is not None
    a = started_row or 0
    b = (ended_row if ended_row is not None else len(rows) - 1) + 1
    tr = GuidedTrial(data, task, a, b, finished, step_times_s=np.array(steps))
    x = tr.positions()[a:b]
    tr.metrics = trial_metrics(data["t"][a:b], x, path, setup.aae_min_step_m)
    tr.metrics["mean_stiffness_n_m"] = float(np.mean(data["stiffness"][a:b]))
    tr.metrics["mean_hand_force_n"] = float(np.mean(data["hand_force_n"][a:b]))
    tr.metrics["finished"] = float(finished)
    return tr
