"""Chapter 3 study, simulated: femur drilling with learning-based guidance (Table 5, Table 6).

Three between-subject groups drill the planned path in the phantom:

* E-NG: simulated experts, no guidance (their trials also train the expert HCRF);
* R-NG: simulated residents, no guidance (their trials train the resident HCRF);
* R-LbG: other simulated residents, guided by the expert HCRF (eq. 15-17).

Metrics per trial: completion time (s), RMSE between the drilled and the planned
path (mm, from the first bone contact on) and average bone temperature (deg C);
one-way ANOVA and Tukey-Kramer across groups (thesis Table 6).

Besides the report files of :mod:`lbg_net.study.runner`, the run writes
``recognition.txt`` (Table 5: per-layer recognition rates of the expert and
resident HCRFs, leave-one-out cross-validation), ``discrimination.txt`` (skill
discrimination of every E-NG and R-NG trial by models trained without it, and of
the R-LbG trials by the full models), ``summary.json`` and the two HCRF model
files (``expert_hcrf.npz``, ``resident_hcrf.npz``).

Guidance range: eq. 17 maps MS in [ms_min, ms_max] to K in [k_min, k_max].  The
thesis's MS in [-2500, 0] is far outside what an HCRF log posterior reaches here
(see :mod:`lbg_net.guidance.drilling`), so ``ms_min: null`` (the default) calibrates
it like the thesis's pretest: the ``ms_calibration_percentile`` percentile of the
expert model's MS over the resident training windows.  Set ``ms_min: -2500`` for
the literal range.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Literal

import numpy as np

from lbg_net.control.modulation import LinearModulation
from lbg_net.sim.operators.drilling import (
    FEATURE_NAMES,
    FEATURE_UNITS,
    SKILL_LEVELS,
    DrillTrial,
    planned_path,
    run_trial,
)
from lbg_net.sim.drilling.phantom import FemurGeometry, make_femur_phantom
from lbg_net.guidance.drilling import (
    DrillingLbG,
    SkillModelParams,
    SkillModels,
    layer_name,
    recognition_loo,
    trial_windows,
)
from lbg_net.errors import ConfigError
from lbg_net.study.runner import StudyResult
from lbg_net.study.metrics import average_temperature, rmse_to_path

MODES = ("E-NG", "R-LbG", "R-NG")
METRICS = ("time_s", "rmse_mm", "temperature_c")


@dataclass(frozen=True)
class Config:
    """Study size, task and model settings (see configs/experiments/ch3.yaml)."""

    experts: int = 5
    residents_lbg: int = 7
    residents_ng: int = 7
    trials: int = 3
    seed: int = 0
    path: Literal["core", "head", "shallow"] = "core"
    spacing_m: float = 0.5e-3
    cortical_thickness_m: float = 0.003
    noise_std: float = 20.0
    max_time_s: float = 120.0
    expert_hidden: int = 9
    resident_hidden: int = 12
    sigma2: float = 10.0
    max_iter: int = 100
    window: int = 5
    similarity: Literal["label", "max"] = "label"
    ms_min: float | None = None
    ms_max: float = 0.0
    ms_calibration_percentile: float = 5.0
    k_min: float = 0.0
    k_max: float = 250.0
    smoothing: int = 3
    cross_validation: Literal["trial", "subject"] = "trial"

    def __post_init__(self) -> None:
        for name in ("experts", "residents_ng", "trials"):
            if getattr(self, name) < 1:
                raise ConfigError(f"must be >= 1 (got {getattr(self, name)})", key=name)
        if self.residents_lbg < 0:
            raise ConfigError("must be >= 0", key="residents_lbg")
        if self.experts * self.trials < 2 or self.residents_ng * self.trials < 2:
            raise ConfigError("cross-validation needs >= 2 trials per skill level", key="trials")
        if not 0 < self.ms_calibration_percentile < 100:
            raise ConfigError("must be in (0, 100)", key="ms_calibration_percentile")
        if self.ms_min is not None and not self.ms_min < self.ms_max:
            raise ConfigError(f"ms_min={self.ms_min} must be < ms_max={self.ms_max}", key="ms_min")

    @property
    def model_params(self) -> SkillModelParams:
        return SkillModelParams(expert_hidden=self.expert_hidden, resident_hidden=self.resident_hidden,
                                sigma2=self.sigma2, max_iter=self.max_iter, window=self.window,
                                window_step=self.window, random_state=self.seed)


@dataclass
class _Subject:
    name: str
    level: str
    mode: str
    trials: list[DrillTrial]


def trial_metrics(trial: DrillTrial) -> dict:
    """time_s, rmse_mm, temperature_c and the extras recorded per trial."""
    drilled = trial.position[trial.in_bone]
    return {
        "time_s": trial.completion_time_s,
        "rmse_mm": 1e3 * rmse_to_path(drilled, trial.planned) if len(drilled) else float("nan"),
        "temperature_c": average_temperature(trial.temperature),
        "peak_temperature_c": float(trial.temperature.max()) if trial.temperature.size else float("nan"),
        "completed": trial.completed,
        "necrosis_events": len(trial.necrosis_events),
        "mean_gain_n_m": float(trial.gain.mean()) if trial.gain.size else 0.0,
        "removed_mg": 1e6 * trial.removed_mass_kg,
    }


def calibrated_ms_min(models: SkillModels, resident_trials, config: Config) -> float:
    """MS_min from the 'pretest': a low percentile of the expert model's MS on resident windows."""
    lbg = DrillingLbG(models.expert_, window=config.window, similarity=config.similarity)
    values = []
    for trial in resident_trials:
        lbg.reset()
        for row, label in zip(trial.features, trial.labels):
            values.append(lbg.motion_similarity(row, label))
    finite = np.asarray(values)[np.isfinite(values)]
    ms_min = float(np.percentile(finite, config.ms_calibration_percentile)) if finite.size else -1.0
    return min(ms_min, config.ms_max - 1e-6)


def _run_group(volume, path, level, mode, n_subjects, config, rng, log, guidance_factory=None):
    subjects = []
    for i in range(n_subjects):
        skill = SKILL_LEVELS[level].draw(rng)
        name = f"{mode}-{i + 1:02d}"
        trials = []
        for k in range(config.trials):
            guidance = guidance_factory() if guidance_factory else None
            t0 = time.perf_counter()
            trial = run_trial(volume, path, skill, rng, guidance=guidance, max_time_s=config.max_time_s)
            trials.append(trial)
            m = trial_metrics(trial)
            log(f"{name} trial {k + 1}: T={m['time_s']:.2f} s RMSE={m['rmse_mm']:.2f} mm "
                f"temp={m['temperature_c']:.2f} C gain={m['mean_gain_n_m']:.1f} N/m "
                f"({time.perf_counter() - t0:.1f} s wall)")
        subjects.append(_Subject(name, level, mode, trials))
    return subjects


def _discrimination(experts, residents, params: SkillModelParams, cv: str, log):
    """Each trial classified by models trained without it (cv 'trial') or without its subject."""
    out = []
    for s in experts + residents:
        held_out = [[k] for k in range(len(s.trials))] if cv == "trial" else [list(range(len(s.trials)))]
        for ks in held_out:
            def training(group, ks=ks, s=s):
                return [t for o in group for j, t in enumerate(o.trials) if not (o is s and j in ks)]
            models = SkillModels(params).fit(training(experts), training(residents))
            for k in ks:
                predicted = models.classify(s.trials[k])
                out.append({"subject": s.name, "trial": k + 1, "true": s.level, "predicted": predicted})
                log(f"discrimination {s.name} trial {k + 1}: {s.level} -> {predicted}")
    return out


def run(config: Config, out_dir, quiet: bool = False) -> StudyResult:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    def log(msg: str) -> None:
        if not quiet:
            print(msg, flush=True)

    rng = np.random.default_rng(config.seed)
    geometry = replace(FemurGeometry(), cortical_thickness=config.cortical_thickness_m)
    volume, geometry = make_femur_phantom(config.spacing_m, geometry=geometry, noise_std=config.noise_std,
                                          random_state=config.seed)
    path = planned_path(geometry, config.path)
    params = config.model_params

    experts = _run_group(volume, path, "expert", "E-NG", config.experts, config, rng, log)
    residents_ng = _run_group(volume, path, "resident", "R-NG", config.residents_ng, config, rng, log)
    expert_trials = [t for s in experts for t in s.trials]
    resident_trials = [t for s in residents_ng for t in s.trials]

    t0 = time.perf_counter()
    models = SkillModels(params).fit(expert_trials, resident_trials)
    log(f"trained expert HCRF ({params.expert_hidden} states) and resident HCRF "
        f"({params.resident_hidden}) in {time.perf_counter() - t0:.1f} s")
    ms_min = config.ms_min if config.ms_min is not None else calibrated_ms_min(models, resident_trials, config)
    modulation = LinearModulation(s_min=ms_min, s_max=config.ms_max, k_min=config.k_min, k_max=config.k_max)
    log(f"eq. 17: MS in [{ms_min:.3g}, {config.ms_max:g}] -> K in [{config.k_min:g}, {config.k_max:g}] N/m")

    def guidance():
        return DrillingLbG(models.expert_, window=config.window, modulation=modulation,
                           smoothing=config.smoothing, similarity=config.similarity)

    residents_lbg = _run_group(volume, path, "resident", "R-LbG", config.residents_lbg, config, rng, log,
                               guidance_factory=guidance)

    # Table 5: per-layer recognition with leave-one-out over trials, each skill model.
    recognition = {}
    for level, subjects, hidden in (("expert", experts, params.expert_hidden),
                                    ("resident", residents_ng, params.resident_hidden)):
        trials = [t for s in subjects for t in s.trials]
        t0 = time.perf_counter()
        recognition[level] = recognition_loo(trials, hidden, params,
                                             groups=_subject_ids(subjects) if config.cross_validation == "subject" else None)
        log(f"{level} recognition ({config.cross_validation} LOO, {time.perf_counter() - t0:.1f} s): "
            f"{100 * recognition[level].accuracy:.1f} %")
    discrimination = _discrimination(experts, residents_ng, params, config.cross_validation, log)
    disc_rate = float(np.mean([d["true"] == d["predicted"] for d in discrimination]))
    guided = [{"subject": s.name, "trial": k + 1, "true": "resident", "predicted": models.classify(t)}
              for s in residents_lbg for k, t in enumerate(s.trials)]

    records = []
    for s in experts + residents_lbg + residents_ng:
        for k, trial in enumerate(s.trials):
            records.append({"subject": s.name, "mode": s.mode, "trial": k + 1, **trial_metrics(trial)})

    _write_extras(out, config, models, recognition, discrimination, disc_rate, guided, ms_min, records)
    return StudyResult(records=records, metrics=METRICS, modes=MODES, design="between", posthoc="tukey",
                       title=f"Chapter 3 (simulated): E-NG n={config.experts}, R-LbG n={config.residents_lbg}, "
                             f"R-NG n={config.residents_ng}; {config.trials} trials each; "
                             f"skill discrimination {100 * disc_rate:.1f} %")


def _subject_ids(subjects) -> list[int]:
    """One group id per trial: its subject (for leave-one-subject-out)."""
    return [i for i, s in enumerate(subjects) for _ in s.trials]


def recognition_table(recognition: dict) -> str:
    """Table 5 style: recognition rate (%) per layer and model."""
    labels = [lab for lab in ("cortical", "cancellous", "marrow", "necrosis", "none")
              if any(lab in r.labels for r in recognition.values())]
    lines = ["model".ljust(16) + "".join(lab.rjust(12) for lab in labels) + "mean".rjust(10)]
    for level, report in recognition.items():
        rates = dict(zip(report.labels, report.recognition_rate))
        cells = [f"{100 * rates[lab]:12.1f}" if lab in rates and np.isfinite(rates[lab]) else "n/a".rjust(12)
                 for lab in labels]
        mean = np.nanmean([rates[lab] for lab in labels if lab in rates])
        lines.append(f"{level} model".ljust(16) + "".join(cells) + f"{100 * mean:10.1f}")
    return "\n".join(lines) + "\n"


def _write_extras(out, config, models, recognition, discrimination, disc_rate, guided, ms_min, records):
    from lbg_net.models.modelfile import save_model

    over = "trials" if config.cross_validation == "trial" else "subjects"
    text = [f"Table 5 (simulated): recognition rates (%) per layer, leave-one-out over {over}", "",
            recognition_table(recognition)]
    for level, report in recognition.items():
        text += [f"{level} HCRF", report.format(), ""]
    (out / "recognition.txt").write_text("\n".join(text))
    correct = sum(d["true"] == d["predicted"] for d in discrimination)
    head = f"skill discrimination (held-out {config.cross_validation}s): {100 * disc_rate:.1f} %"
    lines = [f"{head} ({correct}/{len(discrimination)})"]
    lines += [f"  {d['subject']} trial {d['trial']}: {d['true']} -> {d['predicted']}" for d in discrimination]
    lines += ["", "R-LbG trials classified by the full models (guided residents):"]
    lines += [f"  {d['subject']} trial {d['trial']}: {d['predicted']}" for d in guided]
    (out / "discrimination.txt").write_text("\n".join(lines) + "\n")
    for level, model in (("expert", models.expert_), ("resident", models.resident_)):
        save_model(out / f"{level}_hcrf.npz", model, feature_names=list(FEATURE_NAMES), units=list(FEATURE_UNITS),
                   training={"study": "ch3", "level": level, "window": config.window})
    summary = {
        "config": asdict(config),
        "ms_min": ms_min,
        "discrimination_rate": disc_rate,
        "recognition": {lv: {"accuracy": r.accuracy,
                             "rates": {lab: float(v) for lab, v in zip(r.labels, r.recognition_rate)},
                             "confusion": r.confusion.tolist(), "labels": r.labels}
                        for lv, r in recognition.items()},
        "guided_classified_expert": sum(d["predicted"] == "expert" for d in guided),
        "guided_trials": len(guided),
        "completed_trials": sum(bool(r["completed"]) for r in records),
        "trials": len(records),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))


__all__ = [
    "METRICS",
    "MODES",
    "Config",
    "layer_name",
    "recognition_table",
    "run",
    "trial_metrics",
    "trial_windows",
]
