"""Chapter 2 study, simulated: gesture-based adaptive haptic guidance (Tables 1-4).

N simulated subjects, each with a skill drawn between the novice and the expert
preset of :mod:`lbg_net.sim.operators.stylus` (``skill_low``/``skill_high``:
0 = novice, 1 = expert, uniform), trace each task of ``tasks`` in every mode:

* ``square`` -- experiment 1, task complexity (TC) "Low": four same-size gestures;
* ``peg`` -- experiment 2, TC "Medium": more gestures of various sizes, a longer path.

Modes: NHG (no guidance); CS-HG (K = 118 N/m); HMM-HG (K from GS = max_j log P(O | λ_j)
of the four gesture HMMs, eq. 7, 10); HCRF-HG (K from GS = max_y log P(y | O) of the
gesture HCRF, eq. 8, 10). The same models, trained once on basic-gesture strokes
(:mod:`lbg_net.training.stylus`, never on a test route), serve both tasks.

Every trial is a lock-step run of :func:`lbg_net.trials.stylus.run_guided_trial`
through the same InferenceEngine and StylusGuidance the services use; the operator
knows nothing of the mode. Models come from ``models_dir`` or are trained in the
run and cached in ``out_dir/models``.

Deviation from the thesis's design: its two experiments had different subjects (16
and 18); here the same simulated subjects do both tasks, so task complexity is a
within-subject factor and Table 3 is a two-way repeated-measures ANOVA (mode x TC)
with F(1, n-1) for TC. All modes run on both tasks; Table 1 keeps the thesis's three
modes of experiment 1, Tables 3-4 the three modes common to both experiments.

Metrics: completion time (s), path length (m), N-MS (eq. 1) and AAE (deg, eq. 2),
plus the RMSE to the path (mm). N-MS: the thesis normalises "the acceleration data
and MS ... in a range of 0 through 1"; a per-trial MS of our 50 Hz trajectories is
> 1 (so a clipped N-MS would be 0 for every trial), hence MS is normalised over the
study: N-MS = 1 - MS / max(MS over all trials); the raw MS is ``ms_cost`` in
``trials.csv``. The runner's tables (``table.txt``) give every mode per task and the
two-way ANOVA over all modes (``second_factor="task"``); the thesis-form Tables 1-4
and the verdict on each of the thesis's effects go to ``thesis_tables.txt`` / ``.md`` (:mod:`lbg_net.study.ch2_tables`);
``summary.json`` adds the recognition accuracies, the similarity ranges and scales
and the time per 50 Hz inference + guidance step.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np

from lbg_net.control.passivity import PASSIVITY_CHOICES, STYLUS_TANK, Passivity, TankParams
from lbg_net.errors import ConfigError
from lbg_net.guidance.stylus import StylusGuidance, StylusGuidanceConfig
from lbg_net.sim.operators.stylus import TaskPath, blend_skill, peg_task, square_task
from lbg_net.study.metrics import motion_smoothness_cost
from lbg_net.study.runner import StudyResult
from lbg_net.trials.stylus import TrialSetup, run_guided_trial
from lbg_net.training.stylus import (
    HCRF_SPEC,
    HMM_SPEC,
    StylusTrainingConfig,
    check_pretest_cohort,
    models_current,
    train_stylus_models,
)

MODES = ("NHG", "CS-HG", "HMM-HG", "HCRF-HG")
GUIDANCE_MODE = {"NHG": "none", "CS-HG": "constant", "HMM-HG": "hmm", "HCRF-HG": "hcrf"}
METRICS = ("time_s", "path_length_m", "n_ms", "aae_deg", "rmse_mm")
TASKS = ("square", "peg")
#: task complexity level of each task (ch. 2.5.3: "Low in the first experiment, and
#: Medium in the second one")
COMPLEXITY = {"square": "Low", "peg": "Medium"}


@dataclass(frozen=True)
class Config:
    """Study size, tasks, operator and model settings (see configs/experiments/ch2.yaml)."""

    subjects: int = 18
    trials: int = 1
    seed: int = 0
    tasks: tuple[Literal["square", "peg"], ...] = TASKS
    peg_route: Literal["default", "per_subject"] = "default"
    square_side_m: float = 0.10
    modes: tuple[str, ...] = MODES
    skill_low: float = 0.0
    skill_high: float = 0.4
    next_gesture: Literal["on_arrival", "on_schedule"] = "on_arrival"
    arrival_tolerance_m: float = 0.005
    arm_stiffness_scale: float = 1.0  # every subject's K_a times this (compliance option)
    max_time_s: float = 60.0
    constant_stiffness: float = 118.0
    damping: float = 0.0
    #: an extra arm, HMM-HG with the gain range [0, 0] on NHG's noise: it must equal NHG to
    #: the last bit (negative_control.txt; not in the tables)
    negative_control: bool = False
    #: with ``passivity: none`` (the thesis's renderer): every guided mode again with the
    #: stylus tank (``tank``) on the same noise, as its own arm (tank_arm.txt; not in the tables)
    tank_arm: bool = False
    #: the stylus renderer's energy tank: ``tank`` (``tank``'s size) or ``none`` (the law as
    #: printed, as the thesis; docs/preregistration.md)
    passivity: Passivity = "tank"
    #: the tank's size: STYLUS_TANK (hand-sized after a run: docs/passivity.md) or ``device``
    #: (the peak force over the stroke at which K_max asks it, F²/K_max, strict)
    tank: TankParams | Literal["device"] = STYLUS_TANK
    models_dir: Path | None = None
    training: StylusTrainingConfig = field(default_factory=StylusTrainingConfig)

    def __post_init__(self) -> None:
        if self.subjects < 2:
            raise ConfigError("a repeated-measures ANOVA needs >= 2 subjects", key="subjects")
        if self.passivity not in PASSIVITY_CHOICES:
            raise ConfigError(f"must be one of {list(PASSIVITY_CHOICES)} (got {self.passivity!r})", key="passivity")
        if self.tank_arm and self.passivity != "none":
            raise ConfigError("the tank arm measures the tank beside the study's renderer without one: "
                              "use passivity: none", key="tank_arm")
        if isinstance(self.tank, str) and self.tank != "device":
            raise ConfigError(f"must be device or a tank's sizes (got {self.tank!r})", key="tank")
        if self.trials < 1:
            raise ConfigError("must be >= 1", key="trials")
        unknown = [m for m in self.modes if m not in MODES]
        if unknown or len(self.modes) < 2 or len(set(self.modes)) != len(self.modes):
            raise ConfigError(
                f"need >= 2 distinct modes of {list(MODES)} (got {list(self.modes)})", key="modes"
            )
        if not self.tasks or len(set(self.tasks)) != len(self.tasks):
            raise ConfigError(f"need distinct tasks of {list(TASKS)}", key="tasks")
        if not 0.0 <= self.skill_low <= self.skill_high <= 1.0:
            raise ConfigError("need 0 <= skill_low <= skill_high <= 1", key="skill_low")
        for key in ("arrival_tolerance_m", "arm_stiffness_scale", "square_side_m", "max_time_s"):
            if not getattr(self, key) > 0:
                raise ConfigError(f"must be > 0 (got {getattr(self, key)})", key=key)
        if self.models_dir is not None:
            for name in (HMM_SPEC, HCRF_SPEC):
                if not (self.models_dir / name).is_file():
                    raise ConfigError(f"{name} not found in {self.models_dir}", key="models_dir")
        if self.training.calibration == "pretest":
            check_pretest_cohort(self.training, study_arm_ids(self), key="training.seed")


def route_for(config: Config, task: str, subject: int) -> TaskPath:
    """The route subject ``subject`` traces in ``task``."""
    if task == "square":
        return square_task(config.square_side_m)
    return peg_task(None if config.peg_route == "default" else config.seed * 1000 + subject)


def subject_skill(config: Config, u: float, name: str):
    """The subject's skill: the blend at ``u``, with the study's operator options."""
    s = blend_skill(u, name)
    return replace(
        s,
        next_gesture=config.next_gesture,
        arrival_tolerance_m=config.arrival_tolerance_m,
        arm_stiffness=s.arm_stiffness * config.arm_stiffness_scale,
    )


def prepare_models(config: Config, out: Path, log) -> Path:
    if config.models_dir is not None:
        return config.models_dir
    models = out / "models"
    if models_current(models, config.training):
        log(f"using the cached models in {models}")
    else:
        t0 = time.perf_counter()
        train_stylus_models(models, config.training, quiet=log is _silent)
        log(f"trained the gesture models in {time.perf_counter() - t0:.1f} s")
    return models


def trial_seed(config: Config, subject: int, t_index: int, k: int, mode: str) -> int:
    """One noise stream per trial (as a person's are): subject, task, trial, mode; a mode's
    noise does not depend on the other modes run."""
    return config.seed * 1_000_000 + 10_000 * subject + 1000 * t_index + 10 * k + MODES.index(mode)


def study_arm_ids(config: Config) -> dict[str, set]:
    """The names and trial seeds of every study arm ("study arm <mode>/people|seeds")."""
    names = {f"s{i + 1:02d}" for i in range(config.subjects)}
    out: dict[str, set] = {}
    for mode in config.modes:
        out[f"study arm {mode}/people"] = names
        out[f"study arm {mode}/seeds"] = {trial_seed(config, i, t, k, mode) for i in range(config.subjects)
                                          for t in range(len(config.tasks)) for k in range(config.trials)}
    return out


def subject_draws(config: Config) -> list[float]:
    """The skill position u of every subject (drawn in subject order from the study seed)."""
    rng = np.random.default_rng(config.seed)
    return [float(rng.uniform(config.skill_low, config.skill_high)) for _ in range(config.subjects)]


def run_trial(config: Config, engine, setup: TrialSetup, task: TaskPath, task_name: str, t_index: int,
              name: str, i: int, u: float, skill, k: int, mode: str,
              guidance: StylusGuidanceConfig | None = None, noise_of: str | None = None) -> tuple[dict, np.ndarray]:
    """One trial of subject ``name`` (index ``i``, skill position ``u``) in ``mode``: its record
    (without ``n_ms``, see :func:`add_n_ms`) and the step times of its 50 Hz loop.
    ``noise_of``: draw the noise of that mode's trial instead (the negative control)."""
    gcfg = guidance or StylusGuidanceConfig(mode=GUIDANCE_MODE[mode], constant_stiffness=config.constant_stiffness,
                                            damping=config.damping)
    seed = trial_seed(config, i, t_index, k, noise_of or mode)
    trial = run_guided_trial(task, skill, seed=seed, guidance=StylusGuidance(gcfg, task.points), engine=engine,
                             setup=setup, timing=True)
    m = trial.metrics
    a, b = trial.start_index, trial.end_index
    record = {
        "subject": name, "task": task_name, "complexity": COMPLEXITY[task_name], "mode": mode, "trial": k + 1,
        "seed": seed, "skill": round(u, 3),
        **{key: m[key] for key in ("time_s", "path_length_m", "aae_deg", "rmse_mm")},
        "ms_cost": motion_smoothness_cost(trial.data["t"][a:b], trial.positions()[a:b]),
        "mean_stiffness_n_m": m["mean_stiffness_n_m"], "mean_hand_force_n": m["mean_hand_force_n"],
        "finished": bool(m["finished"]),
    }
    return record, trial.step_times_s


CONTROL = "HMM-HG zero-gain"
CONTROL_METRICS = ("time_s", "path_length_m", "aae_deg", "rmse_mm", "ms_cost", "mean_stiffness_n_m")


def negative_control_text(records: list[dict], controls: list[dict]) -> str:
    """Largest |zero-gain HMM-HG − NHG| per metric over the paired trials (same noise)."""
    ng = {(r["subject"], r["task"], r["trial"]): r for r in records if r["mode"] == "NHG"}
    lines = [f"negative control: {CONTROL} (HMM-HG, gain range [0, 0], NHG's noise) vs NHG, "
             f"{len(controls)} paired trials"]
    for metric in CONTROL_METRICS:
        worst = max((abs(float(c[metric]) - float(ng[(c["subject"], c["task"], c["trial"])][metric]))
                     for c in controls), default=float("nan"))
        lines.append(f"  {metric:<22} max |difference| = {worst:.6g}")
    return "\n".join(lines) + "\n"


def tank_arm_text(records: list[dict], tank_runs: list[dict], tank: TankParams = STYLUS_TANK) -> str:
    """Per guided mode and metric: the mean over paired trials (same noise) of the run with
    the stylus tank minus the study's run without one, and the largest |difference|."""
    plain = {(r["subject"], r["task"], r["trial"], r["mode"]): r for r in records}
    size = f"E(0) = E_max = {tank.max_j * 1e3:.4g} mJ, refill {tank.refill_w:g} W"
    lines = [f"tank arm: each guided mode with the stylus tank ({size}) minus the same mode without "
             "(passivity: none), same noise; mean and max |difference| over paired trials"]
    for mode in dict.fromkeys(r["mode"] for r in tank_runs):
        pairs = [(t, plain[(t["subject"], t["task"], t["trial"], mode)]) for t in tank_runs if t["mode"] == mode]
        for metric in CONTROL_METRICS:
            d = [float(a[metric]) - float(b[metric]) for a, b in pairs]
            lines.append(f"  {mode:<8} {metric:<22} mean {sum(d) / len(d):+.6g}  max |d| "
                         f"{max(map(abs, d)):.6g} ({len(d)} pairs)")
    return "\n".join(lines) + "\n"


def add_n_ms(records: list[dict]) -> None:
    """N-MS = 1 - MS / max(MS over the study's trials) (see the module docstring), in place."""
    ms_max = max(float(r["ms_cost"]) for r in records) or 1.0
    for r in records:
        r["n_ms"] = 1.0 - float(r["ms_cost"]) / ms_max


def _silent(msg: str) -> None:
    pass


def run(config: Config, out_dir, quiet: bool = False,
        progress: Callable[[int, int, str], None] | None = None) -> StudyResult:
    """``progress(done, total, note)`` after each trial (a command's progress bar), instead of its line."""
    from lbg_net.guidance.inference import InferenceEngine, zero_gain
    from lbg_net.study.ch2_tables import write_thesis_tables
    from lbg_net.training.drive import load_inference_spec

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    def log(msg: str) -> None:
        if not quiet:
            print(msg, flush=True)

    learned = {"HMM-HG": HMM_SPEC, "HCRF-HG": HCRF_SPEC}
    models = None
    if any(m in config.modes for m in learned):  # NHG / CS-HG alone need no models
        models = prepare_models(config, out, _silent if quiet else log)
    engines = {
        m: InferenceEngine(load_inference_spec(models / spec))
        for m, spec in learned.items()
        if m in config.modes
    }
    setup = TrialSetup(max_time_s=config.max_time_s, passivity=config.passivity, tank=stylus_tank(config))
    control = None
    if config.negative_control and "HMM-HG" in engines and "NHG" in config.modes:
        control = InferenceEngine(zero_gain(load_inference_spec(models / HMM_SPEC)))
    tanked = replace(setup, passivity="tank") if config.tank_arm else None
    records, step_times, controls, tank_runs = [], {m: [] for m in config.modes}, [], []
    for i, u in enumerate(subject_draws(config)):
        name = f"s{i + 1:02d}"
        skill = subject_skill(config, u, name)
        for t_index, task_name in enumerate(config.tasks):
            task = route_for(config, task_name, i)
            for k in range(config.trials):
                for mode in config.modes:
                    t0 = time.perf_counter()
                    record, times = run_trial(config, engines.get(mode), setup, task, task_name, t_index,
                                              name, i, u, skill, k, mode)
                    records.append(record)
                    step_times[mode].append(times)
                    m = record
                    if progress is not None:
                        progress(len(records), config.subjects * len(config.tasks) * config.trials
                                 * len(config.modes), f"{name} {task_name} {mode}")
                        continue  # the bar instead of the line
                    log(
                        f"{name} (skill {u:.2f}) {task_name:6s} {mode:8s} trial {k + 1}: "
                        f"T={m['time_s']:.2f} s L={m['path_length_m']:.3f} m "
                        f"AAE={m['aae_deg']:.1f} deg RMSE={m['rmse_mm']:.2f} mm "
                        f"K={m['mean_stiffness_n_m']:.0f} N/m "
                        f"({time.perf_counter() - t0:.1f} s wall)"
                    )
                if control is not None:
                    record, _ = run_trial(config, control, setup, task, task_name, t_index, name, i, u, skill, k,
                                          "HMM-HG", noise_of="NHG")
                    controls.append({**record, "mode": CONTROL})
                for mode in (m for m in config.modes if tanked is not None and m != "NHG"):
                    record, _ = run_trial(config, engines.get(mode), tanked, task, task_name, t_index, name, i, u,
                                          skill, k, mode)
                    tank_runs.append(record)
    if control is not None:
        (out / "negative_control.txt").write_text(negative_control_text(records, controls))
    if tanked is not None:
        (out / "tank_arm.txt").write_text(tank_arm_text(records, tank_runs, setup.tank))
    add_n_ms(records)
    verdicts = write_thesis_tables(records, config.modes, config.tasks, out)
    _write_summary(out, config, models, step_times, records, verdicts)
    tasks = " + ".join(
        f"{t} (experiment {1 if t == 'square' else 2}, TC {COMPLEXITY[t]})" for t in config.tasks
    )
    return StudyResult(
        records=records,
        metrics=METRICS,
        modes=tuple(config.modes),
        design="repeated",
        posthoc="bonferroni",
        title=f"Chapter 2 (simulated): {tasks}, {config.subjects} subjects, skill "
        f"U({config.skill_low:g}, {config.skill_high:g}) novice->expert, "
        f"{config.trials} trial(s) per mode",
        second_factor="task" if len(config.tasks) > 1 else None,
        second_levels=tuple(config.tasks) if len(config.tasks) > 1 else None,
    )


def _write_summary(
    out: Path, config: Config, models: Path | None, step_times: dict, records: list, verdicts: list
) -> None:
    try:
        training = json.loads((models / "training.json").read_text()) if models else {}
    except (OSError, ValueError):
        training = {}
    steps = {}
    for mode, chunks in step_times.items():
        s = np.concatenate(chunks) if chunks else np.zeros(0)
        if s.size:
            steps[mode] = {
                "median_us": float(1e6 * np.median(s)),
                "p99_us": float(1e6 * np.percentile(s, 99)),
            }
    gains = {
        f"{t}/{m}": float(
            np.mean([r["mean_stiffness_n_m"] for r in records if r["task"] == t and r["mode"] == m])
        )
        for t in config.tasks
        for m in config.modes
    }
    summary = {
        "config": json.loads(json.dumps(asdict(config), default=str)),
        "models": None if models is None else str(models),
        "accuracy": training.get("accuracy"),
        "ranges": training.get("ranges"),
        "score_percentiles": training.get("score_percentiles"),
        "mean_stiffness_n_m": gains,
        "unfinished_trials": sum(not r["finished"] for r in records),
        "inference_and_guidance_step": steps,
        "thesis_effects": verdicts,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))


def preregistration_entries(config: Config, *, file: str | None = None) -> list:
    """The runner's hook: the Phantom's constants, the stylus damping and tank rules
    (:func:`lbg_net.study.preregistration.stylus_entries`)."""
    from lbg_net.study.preregistration import stylus_entries

    return stylus_entries(config.tank if isinstance(config.tank, str) else None, with_tank=True)


def stylus_tank(config: Config) -> TankParams:
    """The stylus tank of the study's renderer and tank arm: ``tank``, or the device rule's."""
    if not isinstance(config.tank, str):
        return config.tank
    entry = next(e for e in preregistration_entries(config) if e.key == "tank")
    return TankParams(**entry.value)
