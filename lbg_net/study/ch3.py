"""Chapter 3 study, simulated: femur drilling with learning-based guidance (Table 5, Table 6).

Three between-subject groups drill the planned path in the phantom:

* E-NG: simulated experts, no guidance (their trials also train the expert HCRF);
* R-NG: simulated residents, no guidance (their trials train the resident HCRF);
* R-LbG: other simulated residents, guided by the expert HCRF (eq. 15-17).

Metrics per trial: completion time (s), RMSE between the drilled and the planned
path (mm, from the first bone contact on) and average bone temperature (deg C);
one-way ANOVA and Tukey-Kramer across groups (thesis Table 6), through
:mod:`lbg_net.study.report`.

The thesis's method is the default (see docs/chapter3.md for every option and its
measured effect): MS = max_y log P(y | O_n) (eq. 15, ``similarity: max``), the
range MS in [-2500, 0] -> K in [0, 250] N/m (eq. 17, ``ms_range: thesis``),
leave-one-trial-out recognition (``cross_validation: trial``) and skill
discrimination by comparing the two models on the trial's motion labels
(``discrimination: label_vote``).

``ms_range: pretest`` (a named option) is the thesis's recipe, "selected based on the
results of a pretest user study to minimize motion recognition error rate": a pretest
cohort (``pretest_experts`` experts P-E and ``pretest_residents`` residents P-R, drawn
from ``pretest_seed``: other people with their own random streams, asserted disjoint from
every study arm, E-NG and R-NG being also the HCRFs' training sets) drills unguided,
``trials`` trials each; MS_min = the threshold minimising the balanced window recognition
error of the expert HCRF's MS on their windows (:mod:`lbg_net.training.pretest`), MS_max
as printed (0). The curve and its argmin go to ``training.json`` and ``pretest.png``.
(``calibrated``, the 5th percentile of the R-NG arm's MS, stays a named option.)
``feature_units: mm`` trains and scores the HCRFs on mm features (:mod:`lbg_net.guidance.drilling`).

``compare_options`` re-runs the R-LbG subjects -- the same simulated people with
the same random streams -- under other settings (``none``: no guidance;
``zero_gain``: the guidance pipeline with K_max = 0; ``<similarity>/<ms_range>``)
and writes their paired comparison to ``options/``.

Besides the report files of :mod:`lbg_net.study.runner`, the run writes
``recognition.txt`` (Table 5), ``discrimination.txt``, ``thesis_comparison.md``
(every Table 5/6 effect beside the thesis's: reproduced / not reproduced /
reversed), ``options/`` (the option table), ``summary.json`` and the two HCRF
model files.
"""

from __future__ import annotations

import functools
import json
import multiprocessing
import time
from collections.abc import Callable
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from lbg_net.control.modulation import LinearModulation
from lbg_net.errors import ConfigError
from lbg_net.guidance.drilling import (
    DISCRIMINATION_METHODS,
    Discrimination,
    Fold,
    Similarity,
    SkillModelParams,
    SkillModels,
    decide,
    loo_folds,
    make_lbg,
    motion_similarities,
    pretest_ms_min,
    recognition_report,
)
from lbg_net.sim.operators.drilling import (
    FEATURE_NAMES,
    FEATURE_UNITS,
    SKILL_LEVELS,
    DrillTrial,
    DrillTrialSetup,
    drilling_world,
    run_trial,
)
from lbg_net.study.ch3_compare import discrimination_text, recognition_table, thesis_comparison
from lbg_net.study.metrics import average_temperature, rmse_to_path
from lbg_net.study.report import summarize, write_outputs
from lbg_net.study.runner import StudyResult

MODES = ("E-NG", "R-LbG", "R-NG")
METRICS = ("time_s", "rmse_mm", "temperature_c")
GROUP_CODE = {"E-NG": 0, "R-LbG": 1, "R-NG": 2}  # seeds: (seed, group, subject, trial)
LEVEL = {"E-NG": "expert", "R-LbG": "resident", "R-NG": "resident"}
MsRange = Literal["thesis", "calibrated", "pretest"]
SIMILARITIES = ("max", "true_layer")
MS_RANGES = ("thesis", "calibrated", "pretest")
#: the pretest cohort's groups: (skill level, group code within the pretest seed's streams).
#: The codes are E-NG's and R-NG's, so a pretest_seed equal to ``seed`` would draw the same
#: people as those arms (refused, :meth:`Config.__post_init__`).
PRETEST = {"P-E": ("expert", 0), "P-R": ("resident", 2)}
LEVEL.update({mode: level for mode, (level, _) in PRETEST.items()})


def option_names() -> tuple[str, ...]:
    """Every name ``compare_options`` accepts."""
    return ("none", "zero_gain") + tuple(f"{s}/{r}" for s in SIMILARITIES for r in MS_RANGES)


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
    similarity: Similarity = "max"
    ms_range: MsRange = "thesis"
    ms_min: float = -2500.0
    ms_max: float = 0.0
    ms_calibration_percentile: float = 5.0
    pretest_experts: int = 3
    pretest_residents: int = 3
    pretest_seed: int = 1000
    feature_units: Literal["SI", "mm"] = "SI"
    k_min: float = 0.0
    k_max: float = 250.0
    smoothing: int = 3
    discrimination: Discrimination = "label_vote"
    cross_validation: Literal["trial", "subject"] = "trial"
    compare_options: tuple[str, ...] = ("none", "zero_gain", "max/calibrated", "true_layer/thesis",
                                        "true_layer/calibrated")

    def __post_init__(self) -> None:
        for name in ("experts", "residents_ng", "trials"):
            if getattr(self, name) < 1:
                raise ConfigError(f"must be >= 1 (got {getattr(self, name)})", key=name)
        if self.residents_lbg < 0:
            raise ConfigError("must be >= 0", key="residents_lbg")
        if self.experts * self.trials < 2 or self.residents_ng * self.trials < 2:
            raise ConfigError("cross-validation needs >= 2 trials per skill level", key="trials")
        if self.cross_validation == "subject" and min(self.experts, self.residents_ng) < 2:
            raise ConfigError("leave-one-subject-out needs >= 2 subjects per level", key="cross_validation")
        if not 0 < self.ms_calibration_percentile < 100:
            raise ConfigError("must be in (0, 100)", key="ms_calibration_percentile")
        if not self.ms_min < self.ms_max:
            raise ConfigError(f"ms_min={self.ms_min} must be < ms_max={self.ms_max}", key="ms_min")
        if not 0 <= self.k_min <= self.k_max:
            raise ConfigError(f"need 0 <= k_min <= k_max (got {self.k_min}, {self.k_max})", key="k_min")
        if not self.max_time_s > 0:
            raise ConfigError("must be > 0", key="max_time_s")
        known = option_names()
        for option in self.compare_options:
            if option not in known:
                raise ConfigError(f"unknown option {option!r} (known: {', '.join(known)})",
                                  key="compare_options")
        if len(set(self.compare_options)) != len(self.compare_options):
            raise ConfigError("an option is listed twice", key="compare_options")
        if self.uses_pretest:
            for name in ("pretest_experts", "pretest_residents"):
                if getattr(self, name) < 1:
                    raise ConfigError(f"the pretest needs >= 1 (got {getattr(self, name)})", key=name)
            from lbg_net.training.pretest import check_cohort_disjoint

            check_cohort_disjoint(_ids(self, PRETEST), _arm_ids(self), key="pretest_seed")

    @property
    def model_params(self) -> SkillModelParams:
        return SkillModelParams(expert_hidden=self.expert_hidden, resident_hidden=self.resident_hidden,
                                sigma2=self.sigma2, max_iter=self.max_iter, window=self.window,
                                window_step=self.window, random_state=self.seed, feature_units=self.feature_units)

    @property
    def uses_pretest(self) -> bool:
        """True if the default or a compared option takes MS_min from the pretest cohort."""
        return self.ms_range == "pretest" or any(o.endswith("/pretest") for o in self.compare_options)

    @property
    def default_option(self) -> str:
        return f"{self.similarity}/{self.ms_range}"


@dataclass
class _Subject:
    name: str
    level: str
    mode: str
    index: int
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
        "mean_guidance_mn": 1e3 * float(trial.guidance_n.mean()) if trial.guidance_n.size else 0.0,
        "removed_mg": 1e6 * trial.removed_mass_kg,
    }


def _stream(config: Config, mode: str, subject: int, trial: int) -> tuple[int, int, int, int]:
    """(entropy, group code, subject, trial) of one random stream: the study's arms draw from
    ``seed``, the pretest cohort (:data:`PRETEST`) from ``pretest_seed``."""
    if mode in PRETEST:
        return config.pretest_seed, PRETEST[mode][1], subject, trial
    return config.seed, GROUP_CODE[mode], subject, trial


def _rng(config: Config, mode: str, subject: int, trial: int) -> np.random.Generator:
    """One stream per (group, subject, trial): trial 0 draws the subject, trial k its k-th noise."""
    entropy, *key = _stream(config, mode, subject, trial)
    return np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=tuple(key)))


def _group_size(config: Config, mode: str) -> int:
    return {"E-NG": config.experts, "R-LbG": config.residents_lbg, "R-NG": config.residents_ng,
            "P-E": config.pretest_experts, "P-R": config.pretest_residents}[mode]


def _ids(config: Config, modes) -> dict[str, set]:
    """The people (entropy, code, subject) and streams (… , trial) of ``modes``."""
    people = {_stream(config, m, i, 0)[:3] for m in modes for i in range(_group_size(config, m))}
    seeds = {_stream(config, m, i, k) for m in modes for i in range(_group_size(config, m))
             for k in range(config.trials + 1)}
    return {"people": people, "seeds": seeds}


def _arm_ids(config: Config) -> dict[str, set]:
    return {f"study arm {m}{' (trains the ' + LEVEL[m] + ' HCRF)' if m != 'R-LbG' else ''}/{kind}": ids
            for m in MODES for kind, ids in _ids(config, [m]).items()}


def world(config: Config):
    """(bone volume, planned path) of the study's phantom."""
    return drilling_world(config.spacing_m, config.cortical_thickness_m, config.path, config.noise_std, config.seed)


def subject_skill(config: Config, mode: str, subject: int):
    """The skill of subject ``subject`` (0-based, within its group ``mode``)."""
    return SKILL_LEVELS[LEVEL[mode]].draw(_rng(config, mode, subject, 0))


def subject_trial(volume, path, config: Config, mode: str, subject: int, k: int, skill=None,
                  guidance=None) -> DrillTrial:
    """Trial ``k`` (0-based) of subject ``subject`` of group ``mode``: its k-th noise stream."""
    skill = skill if skill is not None else subject_skill(config, mode, subject)
    return run_trial(volume, path, skill, _rng(config, mode, subject, k + 1), guidance=guidance,
                     setup=DrillTrialSetup(max_time_s=config.max_time_s))


def train(config: Config, expert_trials, resident_trials) -> tuple[SkillModels, dict[str, float]]:
    """The two HCRFs fitted on the unguided groups' trials, and the calibrated MS_min values."""
    models = SkillModels(config.model_params).fit(expert_trials, resident_trials)
    return models, _calibrations(models, resident_trials, config)


def run_group(level: str, mode: str, config: Config, log,
               guidance_factory: Callable[[], object] | None = None, subjects=None,
               pool: Executor | None = None) -> list[_Subject]:
    """Run a group; with ``subjects`` given, replay those people (same skill, same noise).
    With ``pool`` (see :func:`trial_pool`) the trials run in its processes: every trial has
    its own random stream and its own copy of the volume, so the results are the same."""
    n = _group_size(config, mode)
    skills = [subjects[i].trials[0].skill if subjects else subject_skill(config, mode, i) for i in range(n)]
    jobs = [(config, mode, i, k, skills[i], guidance_factory) for i in range(n) for k in range(config.trials)]
    done = map(_timed_trial, jobs) if pool is None else pool.map(_timed_trial, jobs)
    trials: dict[int, list[DrillTrial]] = {i: [] for i in range(n)}
    for (_, _, i, k, _, _), (trial, wall_s) in zip(jobs, done):
        trials[i].append(trial)
        m = trial_metrics(trial)
        log(f"{mode}-{i + 1:02d} trial {k + 1}: T={m['time_s']:.2f} s RMSE={m['rmse_mm']:.2f} mm "
            f"temp={m['temperature_c']:.2f} C gain={m['mean_gain_n_m']:.3g} N/m ({wall_s:.1f} s wall)")
    return [_Subject(f"{mode}-{i + 1:02d}", level, mode, i, trials[i]) for i in range(n)]


@functools.lru_cache(maxsize=1)
def _process_world(config: Config):
    """This process's phantom of ``config`` (the study's, or a pool process's), built once."""
    return world(config)


def _timed_trial(job) -> tuple[DrillTrial, float]:
    """One trial job (config, mode, subject, k, skill, guidance factory) and its wall time (s)."""
    config, mode, i, k, skill, guidance_factory = job
    t0 = time.perf_counter()
    trial = subject_trial(*_process_world(config), config, mode, i, k, skill,
                          guidance=guidance_factory() if guidance_factory else None)
    return trial, time.perf_counter() - t0


def trial_pool(workers: int) -> Executor | None:
    """Processes for a study's trials (``workers`` <= 1: None, the trials run here). Spawned,
    not forked: the parent may hold Zenoh or numba threads."""
    if workers <= 1:
        return None
    return ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"))


def _groups(subjects: list[_Subject], cv: str) -> list[int] | None:
    """Fold ids per trial: None (leave one trial out) or the subject (leave one subject out)."""
    return None if cv == "trial" else [s.index for s in subjects for _ in s.trials]


def _discrimination(experts: list[_Subject], residents: list[_Subject], folds: dict[str, list[Fold]],
                    full: SkillModels, params: SkillModelParams, log) -> list[dict]:
    """Each E-NG / R-NG trial classified by models trained without it.

    The held-out trial's own level uses its Table 5 fold model, the other level
    the model trained on all of that level's trials (which never saw the trial)."""
    trials = {"expert": [t for s in experts for t in s.trials], "resident": [t for s in residents for t in s.trials]}
    owners = {"expert": [(s.name, k) for s in experts for k in range(len(s.trials))],
              "resident": [(s.name, k) for s in residents for k in range(len(s.trials))]}
    out = []
    for level in ("expert", "resident"):
        for fold in folds[level]:
            rest = [t for j, t in enumerate(trials[level]) if j not in set(fold.test)]
            if level == "expert":
                models = SkillModels(params).with_models(fold.model, full.resident_, rest, trials["resident"])
            else:
                models = SkillModels(params).with_models(full.expert_, fold.model, trials["expert"], rest)
            for j in fold.test:
                scores = models.trial_scores(trials[level][j])
                predicted = _all_methods(models, trials[level][j], scores)
                name, k = owners[level][j]
                out.append({"subject": name, "trial": k + 1, "true": level, "predicted": predicted,
                            "expert_ms": float(scores.expert_ms.mean()),
                            "resident_ms": float(scores.resident_ms.mean()),
                            "votes": scores.label_votes()})
                log(f"discrimination {name} trial {k + 1}: {level} -> {predicted}")
    return out


def _all_methods(models: SkillModels, trial: DrillTrial, scores=None) -> dict[str, str]:
    """The level every discrimination method gives one trial."""
    scores = scores if scores is not None else models.trial_scores(trial)
    return {m: decide(scores, m, models.threshold_) for m in DISCRIMINATION_METHODS}


def guidance_factory(expert, option: str, config: Config, ms_min_calibrated: dict[str, float],
                     ms_min_pretest: dict[str, float] | None = None):
    """A factory of fresh gain sources for an option name (None: no guidance).
    ``ms_min_pretest``: MS_min per similarity from the pretest cohort (``*/pretest`` options)."""
    if option == "none":
        return None
    if option == "zero_gain":
        similarity, ms_range, k_max = config.similarity, config.ms_range, 0.0
    else:
        similarity, ms_range = option.split("/")
        k_max = config.k_max
    k_min = min(config.k_min, k_max)
    if ms_range == "pretest":
        if ms_min_pretest is None or similarity not in ms_min_pretest:
            raise ValueError(f"option {option}: run the pretest cohort first (pretest_ranges)")
        ms_min = ms_min_pretest[similarity]
    else:
        ms_min = ms_min_calibrated[similarity] if ms_range == "calibrated" else config.ms_min
    modulation = LinearModulation(s_min=ms_min, s_max=config.ms_max, k_min=k_min, k_max=k_max)
    return GuidanceFactory(expert, similarity, config.window, modulation, config.smoothing, config.feature_units)


@dataclass(frozen=True)
class GuidanceFactory:
    """Fresh LbG gain sources for one option (a class, not a closure: a trial pool's
    processes receive it pickled)."""

    expert: object
    similarity: str
    window: int
    modulation: LinearModulation
    smoothing: int
    feature_units: str = "SI"

    def __call__(self):
        return make_lbg(self.expert, self.similarity, self.window, self.modulation, self.smoothing,
                        self.feature_units)


def _calibrations(models: SkillModels, resident_trials, config: Config) -> dict[str, float]:
    """MS_min of the 'calibrated' range for each similarity an option needs (the pretest)."""
    needed = {config.similarity} if config.ms_range == "calibrated" else set()
    needed |= {o.split("/")[0] for o in config.compare_options if o.endswith("/calibrated")}
    out = {}
    for similarity in sorted(needed):
        value = pretest_ms_min(models.expert_, resident_trials, similarity, config.ms_calibration_percentile,
                               config.window, config.feature_units)
        out[similarity] = min(value, config.ms_max - 1e-6)
    return out


def pretest_similarities(config: Config) -> tuple[str, ...]:
    """The similarities whose MS_min an option takes from the pretest cohort."""
    needed = {config.similarity} if config.ms_range == "pretest" else set()
    return tuple(sorted(needed | {o.split("/")[0] for o in config.compare_options if o.endswith("/pretest")}))


def pretest_ranges(expert, pretest: dict[str, list[_Subject]], config: Config):
    """({similarity: MS_min}, {similarity: curve}) of the pretest recipe: the expert HCRF's
    streaming MS on every full window of the P-E and P-R trials; MS_min = the balanced
    window-recognition-error threshold (P-E windows expert-like, P-R windows novice-like)."""
    from lbg_net.training.pretest import recognition_threshold

    ms_min, curves = {}, {}
    for similarity in pretest_similarities(config):
        scores = {}
        for mode, subjects in pretest.items():
            trials = [t for s in subjects for t in s.trials]
            per_trial = motion_similarities(expert, trials, similarity, config.window, config.feature_units)
            scores[mode] = np.concatenate([v[config.window - 1:] for v in per_trial])
        try:
            t, curves[similarity] = recognition_threshold(scores["P-E"], scores["P-R"])
        except ValueError as exc:
            raise ConfigError(str(exc), key="pretest_experts") from None
        ms_min[similarity] = min(t, config.ms_max - 1e-6)
    return ms_min, curves


def _write_pretest(out: Path, config: Config, pretest: dict[str, list[_Subject]], ms_min: dict, curves: dict) -> None:
    from lbg_net.training.pretest import plot_curves

    record = {"pretest": {s: c.to_dict() | {"ms_min": ms_min[s], "ms_max": config.ms_max} for s, c in curves.items()},
              "cohort": {mode: [{"subject": s.name, "stream": list(_stream(config, mode, s.index, 0)[:3]),
                                 "trials": len(s.trials)} for s in subjects] for mode, subjects in pretest.items()},
              "feature_units": config.feature_units}
    (out / "training.json").write_text(json.dumps(record, indent=2))
    plot_curves({f"MS ({s})": c for s, c in curves.items()}, out / "pretest.png",
                title=f"ch. 3 pretest: balanced window recognition error, expert HCRF ({config.feature_units})")


def run(config: Config, out_dir, quiet: bool = False, workers: int = 1) -> StudyResult:
    """``workers`` > 1 runs the trials in that many processes (the same results)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    def log(msg: str) -> None:
        if not quiet:
            print(msg, flush=True)

    pool = trial_pool(workers)
    try:
        return _run(config, out, log, pool)
    finally:
        _process_world.cache_clear()  # the study's phantom is not kept past its run
        if pool is not None:
            pool.shutdown()


def _run(config: Config, out: Path, log, pool) -> StudyResult:
    params = config.model_params

    experts = run_group("expert", "E-NG", config, log, pool=pool)
    residents_ng = run_group("resident", "R-NG", config, log, pool=pool)
    expert_trials = [t for s in experts for t in s.trials]
    resident_trials = [t for s in residents_ng for t in s.trials]

    t0 = time.perf_counter()
    models, calibrated = train(config, expert_trials, resident_trials)
    log(f"trained expert HCRF ({params.expert_hidden} states) and resident HCRF "
        f"({params.resident_hidden}) in {time.perf_counter() - t0:.1f} s")
    ms_min_pretest = None
    if config.uses_pretest:
        cohort = {mode: run_group(LEVEL[mode], mode, config, log, pool=pool) for mode in PRETEST}
        ms_min_pretest, curves = pretest_ranges(models.expert_, cohort, config)
        _write_pretest(out, config, cohort, ms_min_pretest, curves)
        log("pretest MS_min: " + ", ".join(f"{s} {v:.4g} (error {100 * curves[s].min_error:.1f} %)"
                                           for s, v in ms_min_pretest.items()))
    factories = {o: guidance_factory(models.expert_, o, config, calibrated, ms_min_pretest)
                 for o in (config.default_option, *config.compare_options)}
    residents_lbg = run_group("resident", "R-LbG", config, log,
                               guidance_factory=factories[config.default_option], pool=pool)
    options = {config.default_option: residents_lbg}
    for option in config.compare_options:
        if option not in options:
            log(f"option {option}: replaying the R-LbG subjects")
            options[option] = run_group("resident", "R-LbG", config, log,
                                         guidance_factory=factories[option], subjects=residents_lbg, pool=pool)

    # Table 5 (leave one trial out, or one subject) and the discrimination, from the same folds.
    folds, recognition = {}, {}
    for level, subjects, hidden in (("expert", experts, params.expert_hidden),
                                    ("resident", residents_ng, params.resident_hidden)):
        trials = [t for s in subjects for t in s.trials]
        t0 = time.perf_counter()
        folds[level] = loo_folds(trials, hidden, params, _groups(subjects, config.cross_validation), pool=pool)
        recognition[level] = recognition_report(trials, folds[level], params)
        log(f"{level} recognition ({config.cross_validation} LOO, {time.perf_counter() - t0:.1f} s): "
            f"{100 * recognition[level].accuracy:.1f} %")
    discrimination = _discrimination(experts, residents_ng, folds, models, params, log)
    guided = [{"subject": s.name, "trial": k + 1, "true": "resident", "predicted": _all_methods(models, t)}
              for s in residents_lbg for k, t in enumerate(s.trials)]

    records = [{"subject": s.name, "mode": s.mode, "trial": k + 1, **trial_metrics(trial)}
               for s in experts + residents_lbg + residents_ng for k, trial in enumerate(s.trials)]
    option_records = [{"subject": s.name, "mode": option, "trial": k + 1, **trial_metrics(trial)}
                      for option, subjects in options.items() for s in subjects for k, trial in enumerate(s.trials)]
    if config.residents_lbg and len(options) > 1:
        write_outputs(option_records, list(METRICS), out / "options", modes=list(options), design="repeated",
                      posthoc="holm", title=f"Chapter 3 options on the {config.residents_lbg} R-LbG subjects "
                                            f"(same people, same noise); default {config.default_option}")
    table6 = summarize(records, list(METRICS), list(MODES), design="between", posthoc="tukey")
    (out / "thesis_comparison.md").write_text(
        thesis_comparison(table6, recognition, discrimination, config.discrimination))
    (out / "recognition.txt").write_text(recognition_table(recognition, config.cross_validation))
    (out / "discrimination.txt").write_text(discrimination_text(discrimination, guided, config.discrimination))
    save_models(out, models, config)
    rates = {m: float(np.mean([d["true"] == d["predicted"][m] for d in discrimination]))
             for m in DISCRIMINATION_METHODS}
    summary = {
        "config": asdict(config),
        "ms_range": {"thesis": [config.ms_min, config.ms_max], "calibrated_ms_min": calibrated,
                     **({"pretest_ms_min": ms_min_pretest} if ms_min_pretest is not None else {})},
        "discrimination_rate": rates[config.discrimination],
        "discrimination_rates": rates,
        "recognition": {lv: {"accuracy": r.accuracy,
                             "rates": {lab: float(v) for lab, v in zip(r.labels, r.recognition_rate)},
                             "confusion": r.confusion.tolist(), "labels": r.labels}
                        for lv, r in recognition.items()},
        "guided_classified_expert": {m: sum(d["predicted"][m] == "expert" for d in guided)
                                     for m in DISCRIMINATION_METHODS},
        "guided_trials": len(guided),
        "options": {o: {metric: float(np.mean([r[metric] for r in option_records if r["mode"] == o]))
                        for metric in (*METRICS, "mean_gain_n_m", "mean_guidance_mn")}
                    for o in options} if config.residents_lbg else {},
        "completed_trials": sum(bool(r["completed"]) for r in records),
        "trials": len(records),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    return StudyResult(records=records, metrics=METRICS, modes=MODES, design="between", posthoc="tukey",
                       title=f"Chapter 3 (simulated): E-NG n={config.experts}, R-LbG n={config.residents_lbg} "
                             f"({config.default_option}), R-NG n={config.residents_ng}; {config.trials} trials "
                             f"each; skill discrimination ({config.discrimination}) "
                             f"{100 * rates[config.discrimination]:.1f} %")


def save_models(out: Path, models: SkillModels, config: Config) -> None:
    from lbg_net.models.modelfile import save_model

    for level, model in (("expert", models.expert_), ("resident", models.resident_)):
        save_model(out / f"{level}_hcrf.npz", model, feature_names=list(FEATURE_NAMES), units=list(FEATURE_UNITS),
                   training={"study": "ch3", "level": level, "window": config.window})


__all__ = ["METRICS", "MODES", "Config", "option_names", "run", "trial_metrics"]


def preregistration_entries(config: Config, *, file: str | None = None) -> list:
    """The runner's hook: the Phantom's constants and the stylus damping rule
    (:func:`lbg_net.study.preregistration.stylus_entries`)."""
    from lbg_net.study.preregistration import stylus_entries

    return stylus_entries()
