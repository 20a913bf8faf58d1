"""Chapter 2 study, simulated: gesture-based adaptive haptic guidance (Tables 1, 2).

N simulated subjects, each with a skill drawn between the novice and the expert
preset of :mod:`lbg_net.sim.operators.stylus` (``skill_low``/``skill_high``:
0 = novice, 1 = expert, uniform), trace the task (experiment 1: ``square``;
experiment 2: ``peg``) in every mode:

* NHG: no guidance;
* CS-HG: constant K = 118 N/m;
* HMM-HG: K from GS = max_j log P(O | λ_j) of the per-gesture HMMs (eq. 7, 10);
* HCRF-HG: K from GS = max_y log P(y | O) of the gesture HCRF (eq. 8, 10).

Every trial is a lock-step run of :func:`lbg_net.trials.stylus.run_guided_trial`
through the same InferenceEngine and StylusGuidance the services use. Models come
from ``models_dir`` or are trained in the run (expert demonstrations, see
:mod:`lbg_net.training.stylus`) and cached in ``out_dir/models``.

Metrics: completion time (s), path length (m), N-MS (eq. 1) and AAE (deg, eq. 2),
plus the RMSE to the path (mm). N-MS: the thesis normalises "the acceleration
data and MS ... in a range of 0 through 1"; a per-trial MS of our 50 Hz
trajectories is > 1 (so clipped N-MS would be 0 for every trial), hence MS is
normalised over the study: N-MS = 1 - MS / max(MS over all trials); the raw MS
is kept in ``trials.csv`` (``ms_cost``). Repeated-measures ANOVA and Bonferroni
pairwise tests (Tables 1, 2). ``summary.json`` adds the recognition accuracies,
the similarity ranges and the time per 50 Hz inference + guidance step.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Literal

import numpy as np

from lbg_net.sim.operators.stylus import (
    STYLUS_PRESETS,
    StylusSkill,
    TaskPath,
    peg_task,
    square_task,
)
from lbg_net.errors import ConfigError
from lbg_net.study.runner import StudyResult
from lbg_net.study.metrics import motion_smoothness_cost
from lbg_net.trials.stylus import TrialSetup, run_guided_trial
from lbg_net.guidance.stylus import StylusGuidance, StylusGuidanceConfig
from lbg_net.training.stylus import (
    HCRF_SPEC,
    HMM_SPEC,
    StylusTrainingConfig,
    models_current,
    train_stylus_models,
)

MODES = ("NHG", "CS-HG", "HMM-HG", "HCRF-HG")
GUIDANCE_MODE = {"NHG": "none", "CS-HG": "constant", "HMM-HG": "hmm", "HCRF-HG": "hcrf"}
METRICS = ("time_s", "path_length_m", "n_ms", "aae_deg", "rmse_mm")


@dataclass(frozen=True)
class Config:
    """Study size, task and model settings (see configs/experiments/ch2.yaml)."""

    subjects: int = 18
    trials: int = 1
    seed: int = 0
    task: Literal["square", "peg"] = "peg"
    peg_route: Literal["default", "per_subject"] = "default"
    square_side_m: float = 0.10
    modes: tuple[str, ...] = MODES
    skill_low: float = 0.0
    skill_high: float = 0.4
    pace_error_m: float = 0.005
    max_time_s: float = 60.0
    constant_stiffness: float = 118.0
    damping: float = 0.0
    models_dir: Path | None = None
    training: StylusTrainingConfig = field(default_factory=StylusTrainingConfig)

    def __post_init__(self) -> None:
        if self.subjects < 2:
            raise ConfigError("a repeated-measures ANOVA needs >= 2 subjects", key="subjects")
        if self.trials < 1:
            raise ConfigError("must be >= 1", key="trials")
        unknown = [m for m in self.modes if m not in MODES]
        if unknown or len(self.modes) < 2 or len(set(self.modes)) != len(self.modes):
            raise ConfigError(
                f"need >= 2 distinct modes of {list(MODES)} (got {list(self.modes)})", key="modes"
            )
        if not 0.0 <= self.skill_low <= self.skill_high <= 1.0:
            raise ConfigError("need 0 <= skill_low <= skill_high <= 1", key="skill_low")
        if self.pace_error_m < 0:
            raise ConfigError("must be >= 0", key="pace_error_m")
        if self.models_dir is not None:
            for name in (HMM_SPEC, HCRF_SPEC):
                if not (self.models_dir / name).is_file():
                    raise ConfigError(f"{name} not found in {self.models_dir}", key="models_dir")


def blend_skill(u: float, name: str) -> StylusSkill:
    """The skill a fraction ``u`` of the way from the novice (0) to the expert (1) preset:
    every number interpolated linearly; the velocity profile is the expert's from u >= 0.5."""
    nov, exp = STYLUS_PRESETS["novice"], STYLUS_PRESETS["expert"]
    values = {
        f.name: (1 - u) * getattr(nov, f.name) + u * getattr(exp, f.name)
        for f in fields(StylusSkill)
        if isinstance(getattr(nov, f.name), float)
    }
    return replace(nov, name=name, profile=exp.profile if u >= 0.5 else nov.profile, **values)


def _task(config: Config, subject: int) -> TaskPath:
    if config.task == "square":
        return square_task(config.square_side_m)
    return peg_task(None if config.peg_route == "default" else config.seed * 1000 + subject)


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


def _silent(msg: str) -> None:
    pass


def run(config: Config, out_dir, quiet: bool = False) -> StudyResult:
    from lbg_net.guidance.inference import InferenceEngine
    from lbg_net.training.drive import load_inference_spec

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    def log(msg: str) -> None:
        if not quiet:
            print(msg, flush=True)

    models = prepare_models(config, out, _silent if quiet else log)
    learned = {"HMM-HG": models / HMM_SPEC, "HCRF-HG": models / HCRF_SPEC}
    engines = {
        m: InferenceEngine(load_inference_spec(p)) for m, p in learned.items() if m in config.modes
    }
    setup = TrialSetup(pace_error_m=config.pace_error_m, max_time_s=config.max_time_s)
    rng = np.random.default_rng(config.seed)
    records, step_times = [], {m: [] for m in config.modes}
    for i in range(config.subjects):
        name = f"s{i + 1:02d}"
        u = float(rng.uniform(config.skill_low, config.skill_high))
        skill = blend_skill(u, name)
        task = _task(config, i)
        for k in range(config.trials):
            for j, mode in enumerate(config.modes):
                gcfg = StylusGuidanceConfig(
                    mode=GUIDANCE_MODE[mode],
                    constant_stiffness=config.constant_stiffness,
                    damping=config.damping,
                )
                seed = config.seed * 100_000 + 1000 * i + 10 * k + j
                t0 = time.perf_counter()
                trial = run_guided_trial(
                    task,
                    skill,
                    seed=seed,
                    guidance=StylusGuidance(gcfg, task.points),
                    engine=engines.get(mode),
                    setup=setup,
                    timing=True,
                )
                step_times[mode].append(trial.step_times_s)
                m = trial.metrics
                a, b = trial.start_index, trial.end_index
                ms = motion_smoothness_cost(trial.data["t"][a:b], trial.positions()[a:b])
                records.append(
                    {
                        "subject": name,
                        "mode": mode,
                        "trial": k + 1,
                        "skill": round(u, 3),
                        **{
                            key: m[key] for key in ("time_s", "path_length_m", "aae_deg", "rmse_mm")
                        },
                        "ms_cost": ms,
                        "mean_stiffness_n_m": m["mean_stiffness_n_m"],
                        "finished": bool(m["finished"]),
                    }
                )
                log(
                    f"{name} (skill {u:.2f}) {mode:8s} trial {k + 1}: T={m['time_s']:.2f} s "
                    f"L={m['path_length_m']:.3f} m AAE={m['aae_deg']:.1f} deg RMSE={m['rmse_mm']:.2f} mm "
                    f"K={m['mean_stiffness_n_m']:.0f} N/m ({time.perf_counter() - t0:.1f} s wall)"
                )
    ms_max = max(r["ms_cost"] for r in records) or 1.0
    for r in records:
        r["n_ms"] = 1.0 - r["ms_cost"] / ms_max
    _write_summary(out, config, models, step_times)
    task_name = (
        "square (experiment 1)" if config.task == "square" else "peg transfer (experiment 2)"
    )
    return StudyResult(
        records=records,
        metrics=METRICS,
        modes=tuple(config.modes),
        design="repeated",
        posthoc="bonferroni",
        title=f"Chapter 2 (simulated): {task_name}, {config.subjects} subjects, skill "
        f"U({config.skill_low:g}, {config.skill_high:g}) novice->expert, "
        f"{config.trials} trial(s) per mode",
    )


def _write_summary(out: Path, config: Config, models: Path, step_times: dict) -> None:
    try:
        training = json.loads((models / "training.json").read_text())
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
    summary = {
        "config": json.loads(json.dumps(asdict(config), default=str)),
        "models": str(models),
        "accuracy": training.get("accuracy"),
        "ranges": training.get("ranges"),
        "score_percentiles": training.get("score_percentiles"),
        "inference_and_guidance_step": steps,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
