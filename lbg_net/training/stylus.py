"""Chapter 2 gesture models from simulated demonstrations of the basic gestures.

1. Data set (ch. 2.4.2): ``users`` (9) expert users "performed each basic gesture ten
   times" (``repetitions``) with guidance off: one stroke per recording
   (:func:`~lbg_net.sim.operators.stylus.stroke_task`: a random length and start in the
   workspace). Each user's skill is drawn between ``user_skill_low`` and
   ``user_skill_high`` on the novice (0) -> expert (1) line. Training never sees the
   study's routes (square, peg): they are other paths, so a test route is never a
   training route (:func:`training_routes`).
2. Features: (x, ẋ, ẍ) = ``CH2_FEATURES`` at 50 Hz, built by the same
   :class:`~lbg_net.guidance.features.FeatureSampler` the inference engine runs, SI
   units (m, m/s, m/s²). The operator's ground-truth labels segment the recordings.
3. Models: four Bakis GMM-HMMs, one per gesture of ``hmm_gestures`` (thesis: right, up,
   left, down; 15 states, 2 mixtures), trained once and used in both experiments
   ("the gesture models (HMMs) of the first experiment are precisely used in the
   second", ch. 2.5.3); one HCRF over the six ``hcrf_gestures`` (15 hidden states,
   "the training data was the same"), trained on ``window``-sample windows as it
   scores them at run time (eq. 8).
4. Eq. 10 range (``calibration``):

   * ``"thesis"`` (default): HMM GS ∈ [-400, 0] -> K ∈ [0, 222] N/m (eq. 10 as
     printed). The HCRF's GS = max_y log P(y | O) (eq. 8) lies in [-ln |Y|, 0]
     (-1.79 for six gestures), where [-400, 0] would give K ≤ 1 N/m, i.e. no
     guidance, which contradicts the thesis's HCRF-HG results; the thesis states no
     other range, so ``hcrf_range="posterior"`` (default) maps the whole attainable
     domain [-ln |Y|, 0] -> [0, 222] N/m (a flat posterior gets K_max, a certain one
     K_min), and ``hcrf_range="thesis"`` keeps [-400, 0] literally.
     ``feature_units="mm"`` reads [-400, 0] as a range of log-likelihoods of
     features in mm (the Phantom's API unit): for a window of n samples of d
     features log p_mm = log p_SI - n d ln 1000, so the HMM range becomes
     [-400, 0] + n d ln 1000 in the engine's SI scores (exact; the HCRF posterior is
     unit-free).
   * ``"mean_gain"``: recalibrated from data: GS_max = median expert window GS,
     GS_min such that the pretest novices' windows get on average ``target_gain``
     (default the CS-HG 118 N/m). Changes what the learned modes are: they then match
     CS-HG in mean gain *by construction* and differ only in when they guide.
   * ``"percentile"``: GS_max as above, GS_min = the ``s_min_percentile`` of the
     novices' windows.

   * ``"pretest"``: the thesis's recipe ("GS_min was selected based on the results of
     a pretest user study, in which the objective was achieving a minimum gesture
     recognition error rate"): a pretest cohort of ``pretest_experts`` expert users
     (skill as the training users) and ``pretest_novices`` novices, their own names
     and seeds (asserted disjoint from the training and held-out users and from every
     study trial: :func:`pretest_ids`, checked by the ch. 2 study config), performs the
     strokes; GS_min = the threshold minimising the balanced window recognition error
     (:mod:`lbg_net.training.pretest`), GS_max as printed (0; the HCRF's posterior max
     0 too). The error-vs-threshold curve and its argmin go to ``training.json``
     (``ranges.<kind>.pretest``) and ``pretest.png``.

   The mean_gain and percentile options use the training users' held-out and the
   pretest novices' strokes (never a test route). The measured GS percentiles of
   experts and novices, and the share of their windows at K_min / K_max under the
   range chosen, are written to ``training.json`` whatever the option.
5. Output: model files (npz + JSON), ``inference_hmm.yaml`` and ``inference_hcrf.yaml``
   (the :class:`~lbg_net.guidance.inference.InferenceSpec` the inference service and
   the study load) and ``training.json``.
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import yaml

from lbg_net.bus.messages import StylusState
from lbg_net.guidance.features import FEATURES, FeatureSampler
from lbg_net.sim.operators.stylus import (
    GESTURE_LABELS,
    StylusOperator,
    StylusTrial,
    TaskPath,
    blend_skill,
    run_trial,
    stroke_task,
)

log = logging.getLogger("lbg_net.training")

CH2_FEATURES = ("px", "py", "pz", "vx_s", "vy_s", "vz_s", "ax_s", "ay_s", "az_s")
RATE_HZ = 50.0
HMM_SPEC = "inference_hmm.yaml"
HCRF_SPEC = "inference_hcrf.yaml"
HCRF_FILE = "gestures_hcrf.npz"
THESIS_HMM_GESTURES = ("right", "up", "left", "down")


@dataclass(frozen=True)
class StylusTrainingConfig:
    users: int = 9  # thesis: nine users
    repetitions: int = 10  # of each basic gesture per user
    user_skill_low: float = 0.8  # users with >= 10 h of practice: near the expert preset
    user_skill_high: float = 1.0
    heldout_users: int = 2  # other users, for the recognition accuracy and the GS scale
    pretest_novices: int = 2  # novices performing the same strokes (GS scale, calibration)
    pretest_experts: int = 2  # expert users of the pretest cohort (calibration: pretest only)
    hmm_gestures: tuple[str, ...] = THESIS_HMM_GESTURES
    hcrf_gestures: tuple[str, ...] = GESTURE_LABELS
    n_states: int = 15
    n_mix: int = 2
    n_iter: int = 20
    min_covar: float = 1e-6  # feature units² (m², (m/s)², (m/s²)²)
    hcrf_hidden: int = 15
    hcrf_sigma2: float = 10.0
    hcrf_max_iter: int = 100
    hcrf_window_step: int = 5
    window: int = 5
    filter_window: int = 3
    k_min: float = 0.0
    k_max: float = 222.0
    calibration: Literal["thesis", "pretest", "mean_gain", "percentile"] = "thesis"
    hcrf_range: Literal["posterior", "thesis"] = "posterior"
    feature_units: Literal["SI", "mm"] = "SI"
    target_gain: float = 118.0
    s_min_percentile: float = 10.0
    thesis_s_min: float = -400.0
    thesis_s_max: float = 0.0
    seed: int = 1000  # recording seeds start here (studies use small seeds)

    def __post_init__(self) -> None:
        for name in (
            "users",
            "repetitions",
            "heldout_users",
            "pretest_novices",
            "pretest_experts",
            "n_states",
            "n_mix",
            "n_iter",
            "hcrf_hidden",
            "hcrf_max_iter",
            "hcrf_window_step",
            "window",
            "filter_window",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1 (got {getattr(self, name)})")
        if not 0.0 <= self.user_skill_low <= self.user_skill_high <= 1.0:
            raise ValueError("need 0 <= user_skill_low <= user_skill_high <= 1")
        for name in ("hmm_gestures", "hcrf_gestures"):
            got = getattr(self, name)
            if len(got) < 2 or len(set(got)) != len(got) or set(got) - set(GESTURE_LABELS):
                raise ValueError(f"{name} must be >= 2 distinct gestures of {GESTURE_LABELS}")
        if set(self.hmm_gestures) - set(self.hcrf_gestures):
            raise ValueError("hmm_gestures must be among hcrf_gestures (the strokes recorded)")
        if not 0 <= self.k_min <= self.k_max:
            raise ValueError("need 0 <= k_min <= k_max")
        if not self.k_min <= self.target_gain <= self.k_max:
            raise ValueError("target_gain must lie in [k_min, k_max]")
        if not 0 < self.s_min_percentile < 100:
            raise ValueError("s_min_percentile must be in (0, 100)")
        if not self.thesis_s_min < self.thesis_s_max:
            raise ValueError("need thesis_s_min < thesis_s_max")


QUICK = StylusTrainingConfig(
    users=3,
    repetitions=3,
    heldout_users=1,
    pretest_novices=1,
    n_states=5,
    n_iter=8,
    hcrf_hidden=6,
    hcrf_max_iter=40,
)


# --------------------------------------------------------------------------- data


@dataclass(frozen=True)
class Recording:
    """One unguided stroke: who did it and what the simulation recorded."""

    user: str
    skill: float
    trial: StylusTrial


GROUPS = ("train", "heldout", "novice", "pretest_expert")
#: the pretest cohort of ``calibration: pretest``: the novices and the pretest experts
PRETEST_GROUPS = ("pretest_expert", "novice")


def _group_seed(cfg: StylusTrainingConfig, group: str) -> int:
    return cfg.seed + {"train": 0, "heldout": 100_000, "novice": 200_000, "pretest_expert": 300_000}[group]


def _users(cfg: StylusTrainingConfig, group: str) -> list[tuple[str, float, int]]:
    """(name, skill fraction, seed) of every user of ``group`` (:data:`GROUPS`)."""
    count = {"train": cfg.users, "heldout": cfg.heldout_users, "novice": cfg.pretest_novices,
             "pretest_expert": cfg.pretest_experts}[group]
    rng = np.random.default_rng(_group_seed(cfg, group))
    lo, hi = (0.0, 0.0) if group == "novice" else (cfg.user_skill_low, cfg.user_skill_high)
    return [
        (f"{group}{i + 1}", float(rng.uniform(lo, hi)), _group_seed(cfg, group) + 1000 * (i + 1))
        for i in range(count)
    ]


def user_strokes(cfg: StylusTrainingConfig, group: str) -> list[tuple[str, float, int, TaskPath]]:
    """(user, skill, seed, stroke) of every recording of ``group``: each user performs each
    gesture of ``hcrf_gestures`` (a superset of ``hmm_gestures``) ``repetitions`` times."""
    out = []
    for name, u, seed in _users(cfg, group):
        rng = np.random.default_rng(seed)
        for r in range(cfg.repetitions):
            for g, label in enumerate(cfg.hcrf_gestures):
                out.append((name, u, seed + 10 * r + g, stroke_task(label, rng)))
    return out


def training_routes(cfg: StylusTrainingConfig) -> list[TaskPath]:
    """Every path traced in training and calibration (all groups)."""
    return [s for group in GROUPS for *_, s in user_strokes(cfg, group)]


def group_ids(cfg: StylusTrainingConfig, group: str) -> dict[str, set]:
    """{"people": names, "seeds": every seed} of ``group``: the users' seeds and their strokes'."""
    users = _users(cfg, group)
    strokes = user_strokes(cfg, group)
    return {"people": {name for name, _, _ in users},
            "seeds": {seed for *_, seed in users} | {seed for _, _, seed, _ in strokes}}


def pretest_ids(cfg: StylusTrainingConfig) -> dict[str, set]:
    """The pretest cohort's names and seeds (:data:`PRETEST_GROUPS`)."""
    out: dict[str, set] = {"people": set(), "seeds": set()}
    for group in PRETEST_GROUPS:
        for kind, ids in group_ids(cfg, group).items():
            out[kind] |= ids
    return out


def check_pretest_cohort(cfg: StylusTrainingConfig, arms: dict[str, set] | None = None,
                         file: str | None = None, key: str = "seed") -> None:
    """ConfigError naming ``key`` when the pretest cohort shares a name or a seed with the
    training or held-out users, or with ``arms`` ("<arm>/people" or "<arm>/seeds" -> ids)."""
    from lbg_net.training.pretest import check_cohort_disjoint

    others = {f"the {g} users/{kind}": ids for g in ("train", "heldout") for kind, ids in group_ids(cfg, g).items()}
    check_cohort_disjoint(pretest_ids(cfg), others | dict(arms or {}), file=file, key=key)


def record(cfg: StylusTrainingConfig, group: str) -> list[Recording]:
    """The unguided recordings of ``group`` (see :func:`user_strokes`)."""
    return [
        Recording(
            name,
            u,
            run_trial(
                StylusOperator(stroke, blend_skill(u, name), seed=seed, start_delay_s=0.2),
                settle_s=0.1,
                max_s=10.0,
            ),
        )
        for name, u, seed, stroke in user_strokes(cfg, group)
    ]


def trial_messages(
    trial: StylusTrial, rate_hz: float = RATE_HZ
) -> tuple[list[StylusState], np.ndarray]:
    """The StylusState messages a ``rate_hz`` consumer would see, and the labels at them."""
    dt = float(np.median(np.diff(trial.t)))
    k = max(1, round(1.0 / (rate_hz * dt)))
    msgs = [
        StylusState(
            seq=i,
            stamp_s=float(trial.t[i]),
            position_m=tuple(map(float, trial.x[i])),
            velocity_m_s=tuple(map(float, trial.v[i])),
            force_n=tuple(map(float, trial.guidance_n[i])),
            buttons=0,
            fault=0,
        )
        for i in range(0, len(trial.t), k)
    ]
    return msgs, trial.labels[::k].copy()


def trial_features(
    trial: StylusTrial, names=CH2_FEATURES, rate_hz: float = RATE_HZ
) -> tuple[np.ndarray, np.ndarray]:
    """(X (n, len(names)), labels (n,)) at ``rate_hz``, as the inference engine samples them."""
    msgs, labels = trial_messages(trial, rate_hz)
    sampler = FeatureSampler(tuple(names), 1.0 / rate_hz)
    return np.array([sampler.sample({"stylus": m}) for m in msgs]), labels


def gesture_segments(X: np.ndarray, labels: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """Contiguous runs of one gesture label as (label name, samples); idle runs dropped."""
    cuts = np.flatnonzero(np.diff(labels) != 0) + 1
    out = []
    for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(labels)]):
        if labels[a] >= 0:
            out.append((GESTURE_LABELS[labels[a]], X[a:b]))
    return out


def gesture_windows(
    X: np.ndarray, labels: np.ndarray, n: int, step: int
) -> tuple[list[np.ndarray], list[str]]:
    """``n``-sample windows lying inside one gesture, every ``step`` samples, with its label.

    The first sample is skipped: its acceleration is 0 (no previous velocity)."""
    windows, y = [], []
    for a in range(1, len(X) - n + 1, step):
        lab = labels[a + n - 1]
        if lab >= 0 and np.all(labels[a : a + n] == lab):
            windows.append(X[a : a + n])
            y.append(GESTURE_LABELS[lab])
    return windows, y


def _segments(feats, gestures) -> list[tuple[str, np.ndarray]]:
    return [s for X, L in feats for s in gesture_segments(X, L) if s[0] in gestures]


def _windows(feats, gestures, n: int, step: int) -> tuple[list[np.ndarray], list[str]]:
    pairs = [
        (w, lab)
        for X, L in feats
        for w, lab in zip(*gesture_windows(X, L, n, step))
        if lab in gestures
    ]
    return [w for w, _ in pairs], [lab for _, lab in pairs]


# --------------------------------------------------------------------------- models


def fit_gesture_hmms(segments: list[tuple[str, np.ndarray]], cfg: StylusTrainingConfig):
    """An :class:`HMMClassifier`: one Bakis GMM-HMM per gesture label present."""
    from lbg_net.models.classify import HMMClassifier
    from lbg_net.models.hmm import GMMHMM

    template = GMMHMM(
        n_components=cfg.n_states,
        n_mix=cfg.n_mix,
        topology="bakis",
        n_iter=cfg.n_iter,
        min_covar=cfg.min_covar,
        random_state=cfg.seed,
    )
    return HMMClassifier(template).fit([s for _, s in segments], [lab for lab, _ in segments])


def fit_gesture_hcrf(windows: list[np.ndarray], y: list[str], cfg: StylusTrainingConfig):
    from lbg_net.models.hcrf import HCRF

    return HCRF(
        n_hidden=cfg.hcrf_hidden,
        sigma2=cfg.hcrf_sigma2,
        max_iter=cfg.hcrf_max_iter,
        random_state=cfg.seed,
    ).fit(windows, y)


def accuracy(predicted, truth) -> float:
    p, t = np.asarray(predicted).astype(str), np.asarray(truth).astype(str)
    return float(np.mean(p == t)) if t.size else float("nan")


# --------------------------------------------------------------------------- eq. 10 range


def window_similarities(spec_path: Path, trials: list[StylusTrial], gestures) -> np.ndarray:
    """GS of every 50 Hz window of ``trials`` that lies in one gesture of ``gestures``,
    through the inference engine itself (GS = the max of its finite scores)."""
    from lbg_net.guidance.inference import InferenceEngine
    from lbg_net.training.drive import load_inference_spec

    engine = InferenceEngine(load_inference_spec(spec_path))
    n = engine.spec.window
    keep = {GESTURE_LABELS.index(g) for g in gestures}
    gs = []
    for k, trial in enumerate(trials):
        msgs, labels = trial_messages(trial, engine.spec.rate_hz)
        for i, msg in enumerate(msgs):
            scores = np.asarray(engine.step(k, {"stylus": msg}).scores)
            finite = scores[np.isfinite(scores)]
            inside = i >= n and labels[i] in keep and np.all(labels[i - n + 1 : i + 1] == labels[i])
            if inside:
                gs.append(finite.max() if finite.size else -np.inf)
    gs = np.asarray(gs)
    return gs[np.isfinite(gs)]


def units_shift(cfg: StylusTrainingConfig) -> float:
    """log p_SI - log p_<feature_units> of one window (0 for SI; n d ln 1000 for mm)."""
    return cfg.window * len(CH2_FEATURES) * math.log(1000.0) if cfg.feature_units == "mm" else 0.0


def thesis_range(kind: str, cfg: StylusTrainingConfig) -> tuple[float, float]:
    """(S_min, S_max) of eq. 10 in the engine's scores, thesis form (module docstring)."""
    if kind == "hcrf":
        if cfg.hcrf_range == "posterior":
            return -math.log(len(cfg.hcrf_gestures)), 0.0
        return cfg.thesis_s_min, cfg.thesis_s_max
    shift = units_shift(cfg)
    return cfg.thesis_s_min + shift, cfg.thesis_s_max + shift


def similarity_range(
    expert: np.ndarray, novice: np.ndarray, cfg: StylusTrainingConfig, kind: str = "hmm"
) -> tuple[float, float]:
    """(S_min, S_max) of eq. 10 for ``cfg.calibration`` (see the module docstring)."""
    from lbg_net.control.modulation import LinearModulation

    if cfg.calibration == "thesis":
        return thesis_range(kind, cfg)
    s_max = float(np.median(expert))
    if cfg.calibration == "percentile":
        s_min = float(np.percentile(novice, cfg.s_min_percentile))
        return (s_min if s_min < s_max else s_max - 1.0), s_max
    span = max(s_max - float(novice.min()), 1e-9)

    def mean_gain(s_min: float) -> float:
        return float(np.mean(LinearModulation(s_min, s_max, cfg.k_min, cfg.k_max)(novice)))

    lo, hi = s_max - 100.0 * span, s_max - 1e-6 * span  # mean gain rises as s_min nears s_max
    if mean_gain(hi) < cfg.target_gain:
        return hi, s_max
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if mean_gain(mid) < cfg.target_gain else (lo, mid)
    return 0.5 * (lo + hi), s_max


def write_spec(
    path: Path,
    models: list[str],
    s_range: tuple[float, float],
    cfg: StylusTrainingConfig,
    note: str,
) -> Path:
    spec = {
        "window": cfg.window,
        "rate_hz": RATE_HZ,
        "start_prior": "occupancy",
        "stiffness": {
            "models": models,
            "filter_window": cfg.filter_window,
            "modulation": {
                "s_min": float(s_range[0]),
                "s_max": float(s_range[1]),
                "k_min": cfg.k_min,
                "k_max": cfg.k_max,
            },
        },
    }
    path.write_text(
        f"# written by lbg_net.training.stylus ({note}); paths are relative to this file\n"
        + yaml.safe_dump(spec, sort_keys=False)
    )
    return path


def _scale(gs: np.ndarray, s_range: tuple[float, float]) -> dict[str, float]:
    """Percentiles of ``gs`` and the share of its windows at K_min / K_max under ``s_range``."""
    if not gs.size:
        return {}
    out = {f"p{q}": float(np.percentile(gs, q)) for q in (5, 25, 50, 75, 95)}
    out["share_at_k_min"] = float(np.mean(gs >= s_range[1]))
    out["share_at_k_max"] = float(np.mean(gs <= s_range[0]))
    return out


# --------------------------------------------------------------------------- pipeline


def train_stylus_models(
    out_dir: str | Path, cfg: StylusTrainingConfig = StylusTrainingConfig(), quiet: bool = True
) -> Path:
    """Record, train, set the eq. 10 ranges; write the model files, both inference specs
    and ``training.json`` into ``out_dir``; return ``out_dir``."""
    from lbg_net.models.modelfile import save_model

    def say(msg: str) -> None:
        log.info(msg)
        if not quiet:
            print(msg, flush=True)

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    groups = GROUPS if cfg.calibration == "pretest" else ("train", "heldout", "novice")
    recordings = {group: record(cfg, group) for group in groups}
    feats = {g: [trial_features(r.trial) for r in recs] for g, recs in recordings.items()}
    say(
        f"recorded {len(recordings['train'])} strokes of {cfg.users} users (+ "
        f"{len(recordings['heldout'])} held-out, {len(recordings['novice'])} novice) in "
        f"{time.perf_counter() - t0:.1f} s"
    )

    t0 = time.perf_counter()
    segments = _segments(feats["train"], cfg.hmm_gestures)
    hmms = fit_gesture_hmms(segments, cfg)
    held_segments = _segments(feats["heldout"], cfg.hmm_gestures)
    hmm_acc = accuracy(
        hmms.predict([s for _, s in held_segments]), [lab for lab, _ in held_segments]
    )
    say(
        f"trained {len(hmms.classes_)} gesture HMMs ({cfg.n_states} states, {cfg.n_mix} "
        f"mixtures) in {time.perf_counter() - t0:.1f} s; held-out segment accuracy "
        f"{100 * hmm_acc:.1f} %"
    )
    t0 = time.perf_counter()
    windows, y = _windows(feats["train"], cfg.hcrf_gestures, cfg.window, cfg.hcrf_window_step)
    hcrf = fit_gesture_hcrf(windows, y, cfg)
    hw, hy = _windows(feats["heldout"], cfg.hcrf_gestures, cfg.window, 1)
    hcrf_acc = accuracy(hcrf.predict(hw), hy)
    hw4, hy4 = _windows(feats["heldout"], cfg.hmm_gestures, cfg.window, 1)
    hmm_window_acc = accuracy(hmms.predict(hw4), hy4)
    say(
        f"trained HCRF ({cfg.hcrf_hidden} hidden states, {len(windows)} windows) in "
        f"{time.perf_counter() - t0:.1f} s; held-out window accuracy HCRF {100 * hcrf_acc:.1f} %, "
        f"HMMs {100 * hmm_window_acc:.1f} %"
    )

    units = [FEATURES[n][1] for n in CH2_FEATURES]
    summary = {
        "source": "lbg_net.sim.operators.stylus basic-gesture strokes, guidance off",
        "users": cfg.users,
        "strokes": len(recordings["train"]),
        "segments": len(segments),
    }
    hmm_files = []
    for label, model in zip(hmms.classes_, hmms.models_):
        p = save_model(
            out / f"hmm_{label}.npz", model, CH2_FEATURES, units, {**summary, "gesture": str(label)}
        )
        hmm_files.append(p.name)
    save_model(out / HCRF_FILE, hcrf, CH2_FEATURES, units, {**summary, "windows": len(windows)})

    experts = [r.trial for r in recordings["heldout"]]
    novices = [r.trial for r in recordings["novice"]]
    pretest = [r.trial for r in recordings.get("pretest_expert", [])]
    scales, ranges = set_ranges(out, cfg, hmm_files, experts, novices, say, pretest)
    report = {
        "config": json.loads(json.dumps(asdict(cfg))),
        "summary": summary,
        "accuracy": {
            "hmm_segments": hmm_acc,
            "hmm_windows": hmm_window_acc,
            "hcrf_windows": hcrf_acc,
        },
        "score_percentiles": scales,
        "ranges": ranges,
        "pretest_cohort": _cohort(cfg),
    }
    (out / "training.json").write_text(json.dumps(report, indent=2))
    return out


def _cohort(cfg: StylusTrainingConfig) -> dict | None:
    """Who the pretest cohort is (names, skill, seed), for training.json (None unless used)."""
    if cfg.calibration != "pretest":
        return None
    return {g: [{"user": n, "skill": u, "seed": seed} for n, u, seed in _users(cfg, g)] for g in PRETEST_GROUPS}


def pretest_range(expert: np.ndarray, novice: np.ndarray, cfg: StylusTrainingConfig, kind: str):
    """(S_min, S_max) of ``calibration: pretest`` and the error curve: S_min = the threshold
    minimising the balanced window recognition error of the pretest experts' and novices'
    windows, S_max as printed (:func:`thesis_range`'s upper end)."""
    from lbg_net.errors import ConfigError
    from lbg_net.training.pretest import recognition_threshold

    s_max = thesis_range(kind, cfg)[1]
    try:
        t, curve = recognition_threshold(expert, novice)
    except ValueError as exc:
        raise ConfigError(f"{kind}: {exc}", key="training.calibration") from None
    if not t < s_max:
        raise ConfigError(f"{kind}: the pretest threshold {t:.4g} is not below the printed upper end "
                          f"{s_max:.4g} (feature_units {cfg.feature_units}): the printed range does not "
                          "cover these scores; try feature_units: mm", key="training.calibration")
    return (t, s_max), curve


def set_ranges(out: Path, cfg: StylusTrainingConfig, hmm_files: list[str], experts, novices,
               say=log.info, pretest_experts=None) -> tuple[dict, dict]:
    """Score ``experts`` and ``novices`` (unguided trials) through both engines, choose the
    eq. 10 ranges for ``cfg`` and (re)write both specs in ``out``; (scales, ranges).
    ``pretest_experts``: the pretest experts' trials (``calibration: pretest``; the novices
    are the cohort's other half); the curves go to ``out/pretest.png``."""
    from lbg_net.training.pretest import plot_curves

    kinds = {
        "hmm": (out / HMM_SPEC, hmm_files, cfg.hmm_gestures),
        "hcrf": (out / HCRF_SPEC, [HCRF_FILE], cfg.hcrf_gestures),
    }
    if cfg.calibration == "pretest" and not pretest_experts:
        raise ValueError("calibration: pretest needs the pretest experts' trials")
    scales, ranges, curves = {}, {}, {}
    for kind, (spec, files, gestures) in kinds.items():
        write_spec(spec, files, thesis_range(kind, cfg), cfg, "provisional")  # to score through
        e = window_similarities(spec, experts, gestures)
        n = window_similarities(spec, novices, gestures)
        if cfg.calibration == "pretest":
            pe = window_similarities(spec, pretest_experts, gestures)
            r, curves[kind] = pretest_range(pe, n, cfg, kind)
        else:
            r = similarity_range(e, n, cfg, kind)
        ranges[kind] = {"s_min": r[0], "s_max": r[1]}
        scales[kind] = {"expert": _scale(e, r), "novice": _scale(n, r)}
        if kind in curves:
            shift = units_shift(cfg) if kind == "hmm" else 0.0
            ranges[kind]["pretest"] = curves[kind].to_dict() | {
                "scores": f"the engine's ({'SI' if shift else cfg.feature_units} features); subtract "
                          f"{shift:.6g} for {cfg.feature_units} log-likelihoods",
                "threshold_in_feature_units": curves[kind].threshold - shift,
                "cohort": {"groups": list(PRETEST_GROUPS), "expert_trials": len(pretest_experts),
                           "novice_trials": len(novices)}}
            scales[kind]["pretest_expert"] = _scale(pe, r)
        write_spec(spec, files, r, cfg, f"{kind}, calibration {cfg.calibration}")
        say(
            f"{kind}: window GS expert median {np.median(e):.4g}, novice median "
            f"{np.median(n):.4g}; eq. 10 range [{r[0]:.4g}, {r[1]:.4g}] "
            f"-> K [{cfg.k_min:g}, {cfg.k_max:g}] N/m"
        )
    if curves:
        shift = units_shift(cfg)
        named = {(f"hmm (engine scores; {cfg.feature_units} = engine - {shift:.1f})" if kind == "hmm" and shift
                  else kind): c for kind, c in curves.items()}
        plot_curves(named, out / "pretest.png", title=f"ch. 2 pretest: balanced window recognition error "
                                                       f"(range in {cfg.feature_units} features)")
    return scales, ranges



#: the fields that only set the eq. 10 ranges and the filter, not the models
RANGE_FIELDS = frozenset({
    "calibration", "hcrf_range", "feature_units", "target_gain", "s_min_percentile", "pretest_experts",
    "thesis_s_min", "thesis_s_max", "k_min", "k_max", "filter_window",
})


def rerange(models_dir: str | Path, out_dir: str | Path, cfg: StylusTrainingConfig) -> Path:
    """Copy the models of ``models_dir`` to ``out_dir`` with the eq. 10 ranges of ``cfg``
    (which may differ from the training config only in :data:`RANGE_FIELDS`): the
    calibration strokes are recorded again (same seeds, same strokes), the specs and
    ``training.json`` rewritten. Measures a range option without retraining."""
    import shutil

    src, out = Path(models_dir), Path(out_dir)
    report = json.loads((src / "training.json").read_text())
    trained = StylusTrainingConfig(**{
        k: tuple(v) if isinstance(v, list) else v for k, v in report["config"].items()
    })
    changed = {f for f in asdict(cfg) if getattr(cfg, f) != getattr(trained, f)}
    if changed - RANGE_FIELDS:
        raise ValueError(f"{sorted(changed - RANGE_FIELDS)} change the models, not the range: "
                         f"retrain instead of rerange")
    out.mkdir(parents=True, exist_ok=True)
    hmm_files = yaml.safe_load((src / HMM_SPEC).read_text())["stiffness"]["models"]
    for name in [*hmm_files, HCRF_FILE]:
        shutil.copyfile(src / name, out / name)
    experts = [r.trial for r in record(cfg, "heldout")]
    novices = [r.trial for r in record(cfg, "novice")]
    pretest = [r.trial for r in record(cfg, "pretest_expert")] if cfg.calibration == "pretest" else None
    report["score_percentiles"], report["ranges"] = set_ranges(out, cfg, hmm_files, experts, novices,
                                                               pretest_experts=pretest)
    report["pretest_cohort"] = _cohort(cfg)
    report["config"] = json.loads(json.dumps(asdict(cfg)))
    (out / "training.json").write_text(json.dumps(report, indent=2))
    return out


def models_current(out_dir: Path, cfg: StylusTrainingConfig) -> bool:
    """True if ``out_dir`` holds both specs trained with exactly ``cfg``."""
    try:
        report = json.loads((Path(out_dir) / "training.json").read_text())
    except (OSError, ValueError):
        return False
    same = report.get("config") == json.loads(json.dumps(asdict(cfg)))
    return same and (Path(out_dir) / HMM_SPEC).is_file() and (Path(out_dir) / HCRF_SPEC).is_file()


def demonstrate(out_dir: str | Path, quick: bool) -> Path:
    """`lbg-net demonstrate ch2`: record the basic-gesture strokes, train the gesture HMMs
    and the HCRF, write both inference specs into ``out_dir`` (thesis eq. 10 ranges).
    ``quick``: a small data set and tiny models (seconds, for a smoke test).
    Progress goes to the ``lbg_net.training`` logger."""
    return train_stylus_models(out_dir, QUICK if quick else StylusTrainingConfig())
