"""Chapter 2 gesture models from simulated expert demonstrations.

1. Demonstrations: the expert operator of :mod:`lbg_net.sim.operators.stylus`
   traces the square and the peg task (the default route and ``peg_routes`` random
   ones) with guidance off (:func:`run_trial`).
2. Features: (x, ẋ, ẍ) = ``CH2_FEATURES`` at 50 Hz, built by the same
   :class:`~lbg_net.guidance.features.FeatureSampler` the inference engine runs (ẍ is the
   difference of consecutive 50 Hz velocities), so models see at run time exactly
   what they were trained on. The operator's ground-truth gesture labels segment
   the demonstrations (rest before the first gesture is dropped).
3. Models (ch. 2.4.2, 2.5.1): one Bakis GMM-HMM per gesture (15 states,
   2 mixtures), and one HCRF (15 hidden states) over the gesture labels, trained
   on ``window``-sample windows, as it scores them at run time (eq. 8).
4. Similarity range of eq. 10. The thesis maps GS ∈ [-400, 0] to K ∈ [0, 222] N/m.
   With SI features the 5-sample window scores are nowhere near that range: an
   expert's HMM window log-likelihood is positive (densities of mm-scale positions
   are >> 1 per m), an unguided novice's is a few hundred to a few thousand below;
   an HCRF's GS = max_y log P(y | O) lies in [-log 6, 0]. So by default
   (``calibration="mean_gain"``) the range is recalibrated from held-out runs, like
   the thesis's pretest: S_max = median GS of expert windows, S_min such that
   unguided novice windows get on average ``target_gain`` (the CS-HG gain, 118 N/m)
   -- the learned modes then differ from CS-HG in *when* they guide, not in how
   much on average. ``"percentile"`` puts S_min at the ``s_min_percentile`` of
   novice windows (as :mod:`lbg_net.training.drive`); ``"thesis"`` keeps [-400, 0].
   The measured score percentiles are written to ``training.json``.
5. Output: model files (npz + JSON), ``inference_hmm.yaml`` and
   ``inference_hcrf.yaml`` (the :class:`~lbg_net.guidance.inference.InferenceSpec` the
   inference service and the study load) and ``training.json`` (data summary,
   recognition accuracies, score scales, the ranges chosen).
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import yaml

from lbg_net.sim.operators.stylus import (
    GESTURE_LABELS,
    StylusOperator,
    StylusTrial,
    TaskPath,
    peg_task,
    run_trial,
    square_task,
    stylus_preset,
)
from lbg_net.guidance.features import FEATURES, FeatureSampler
from lbg_net.bus.messages import StylusState

log = logging.getLogger("lbg_net.training")

CH2_FEATURES = ("px", "py", "pz", "vx_s", "vy_s", "vz_s", "ax_s", "ay_s", "az_s")
RATE_HZ = 50.0
HMM_SPEC = "inference_hmm.yaml"
HCRF_SPEC = "inference_hcrf.yaml"
HCRF_FILE = "gestures_hcrf.npz"


@dataclass(frozen=True)
class StylusTrainingConfig:
    demonstrations: int = 6  # expert runs per task route
    peg_routes: int = 2  # random peg routes besides the default one
    square_side_m: float = 0.10
    heldout: int = 2  # expert runs per route kept for the recognition accuracy
    calibration_runs: int = 2  # expert and novice runs per route for the S range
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
    calibration: Literal["mean_gain", "percentile", "thesis"] = "mean_gain"
    target_gain: float = 118.0
    s_min_percentile: float = 10.0
    thesis_s_min: float = -400.0
    thesis_s_max: float = 0.0
    seed: int = 1000  # demonstration seeds start here (studies use small seeds)

    def __post_init__(self) -> None:
        for name in (
            "demonstrations",
            "heldout",
            "calibration_runs",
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
        if self.peg_routes < 0:
            raise ValueError("peg_routes must be >= 0")
        if not 0 <= self.k_min <= self.k_max:
            raise ValueError("need 0 <= k_min <= k_max")
        if not self.k_min <= self.target_gain <= self.k_max:
            raise ValueError("target_gain must lie in [k_min, k_max]")
        if not 0 < self.s_min_percentile < 100:
            raise ValueError("s_min_percentile must be in (0, 100)")


QUICK = StylusTrainingConfig(
    demonstrations=3,
    peg_routes=1,
    heldout=1,
    calibration_runs=1,
    n_states=5,
    n_iter=8,
    hcrf_hidden=6,
    hcrf_max_iter=40,
)


# --------------------------------------------------------------------------- data


def task_routes(cfg: StylusTrainingConfig) -> list[TaskPath]:
    """The square, the default peg route and ``peg_routes`` random ones (seeded by cfg.seed)."""
    routes = [square_task(cfg.square_side_m), peg_task()]
    return routes + [peg_task(cfg.seed + r) for r in range(cfg.peg_routes)]


def record(routes: list[TaskPath], skill: str, n: int, seed: int) -> list[StylusTrial]:
    """``n`` unguided runs of each route by ``skill``, seeds from ``seed``."""
    return [
        run_trial(StylusOperator(route, stylus_preset(skill), seed=seed + k * len(routes) + r))
        for k in range(n)
        for r, route in enumerate(routes)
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


# --------------------------------------------------------------------------- calibration


def window_similarities(spec_path: Path, trials: list[StylusTrial]) -> np.ndarray:
    """GS of every in-gesture 50 Hz window of ``trials`` through the inference engine
    itself (GS = the max of its finite scores)."""
    from lbg_net.guidance.inference import InferenceEngine
    from lbg_net.training.drive import load_inference_spec

    engine = InferenceEngine(load_inference_spec(spec_path))
    gs = []
    for k, trial in enumerate(trials):
        msgs, labels = trial_messages(trial, engine.spec.rate_hz)
        for i, msg in enumerate(msgs):
            scores = np.asarray(engine.step(k, {"stylus": msg}).scores)
            finite = scores[np.isfinite(scores)]
            if i >= engine.spec.window and labels[i] >= 0:
                gs.append(finite.max() if finite.size else -np.inf)
    gs = np.asarray(gs)
    return gs[np.isfinite(gs)]


def similarity_range(
    expert: np.ndarray, novice: np.ndarray, cfg: StylusTrainingConfig
) -> tuple[float, float]:
    """(S_min, S_max) of eq. 10 (see the module docstring)."""
    from lbg_net.control.modulation import LinearModulation

    if cfg.calibration == "thesis":
        return cfg.thesis_s_min, cfg.thesis_s_max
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


def _percentiles(a: np.ndarray) -> dict[str, float]:
    return {f"p{q}": float(np.percentile(a, q)) for q in (5, 25, 50, 75, 95)} if a.size else {}


# --------------------------------------------------------------------------- pipeline


def train_stylus_models(
    out_dir: str | Path, cfg: StylusTrainingConfig = StylusTrainingConfig(), quiet: bool = True
) -> Path:
    """Record, train, calibrate; write the model files, both inference specs and
    ``training.json`` into ``out_dir``; return ``out_dir``."""
    from lbg_net.models.modelfile import save_model

    def say(msg: str) -> None:
        log.info(msg)
        if not quiet:
            print(msg, flush=True)

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    routes = task_routes(cfg)
    demos = record(routes, "expert", cfg.demonstrations, cfg.seed)
    heldout = record(routes, "expert", cfg.heldout, cfg.seed + 300)
    feats = [trial_features(t) for t in demos]
    held = [trial_features(t) for t in heldout]
    segments = [s for X, L in feats for s in gesture_segments(X, L)]
    say(
        f"recorded {len(demos)} expert demonstrations ({len(segments)} gesture segments) on "
        f"{len(routes)} routes in {time.perf_counter() - t0:.1f} s"
    )

    t0 = time.perf_counter()
    hmms = fit_gesture_hmms(segments, cfg)
    held_segments = [s for X, L in held for s in gesture_segments(X, L)]
    hmm_acc = accuracy(
        hmms.predict([s for _, s in held_segments]), [lab for lab, _ in held_segments]
    )
    say(
        f"trained {len(hmms.classes_)} gesture HMMs ({cfg.n_states} states, {cfg.n_mix} mixtures) in "
        f"{time.perf_counter() - t0:.1f} s; held-out segment accuracy {100 * hmm_acc:.1f} %"
    )
    t0 = time.perf_counter()
    windows, y = zip(
        *[
            w
            for X, L in feats
            for w in zip(*gesture_windows(X, L, cfg.window, cfg.hcrf_window_step))
        ]
    )
    hcrf = fit_gesture_hcrf(list(windows), list(y), cfg)
    hw, hy = zip(*[w for X, L in held for w in zip(*gesture_windows(X, L, cfg.window, 1))])
    hcrf_acc = accuracy(hcrf.predict(list(hw)), hy)
    hmm_window_acc = accuracy(hmms.predict(list(hw)), hy)
    say(
        f"trained HCRF ({cfg.hcrf_hidden} hidden states, {len(windows)} windows) in "
        f"{time.perf_counter() - t0:.1f} s; held-out window accuracy HCRF {100 * hcrf_acc:.1f} %, "
        f"HMMs {100 * hmm_window_acc:.1f} %"
    )

    units = [FEATURES[n][1] for n in CH2_FEATURES]
    summary = {
        "source": "lbg_net.sim.operators.stylus expert, guidance off",
        "demonstrations": len(demos),
        "segments": len(segments),
        "routes": [r.name for r in routes],
    }
    hmm_files = []
    for label, model in zip(hmms.classes_, hmms.models_):
        p = save_model(
            out / f"hmm_{label}.npz", model, CH2_FEATURES, units, {**summary, "gesture": str(label)}
        )
        hmm_files.append(p.name)
    save_model(out / HCRF_FILE, hcrf, CH2_FEATURES, units, {**summary, "windows": len(windows)})

    # provisional specs (thesis range) to score the calibration runs through the engine
    specs = {
        "hmm": write_spec(
            out / HMM_SPEC, hmm_files, (cfg.thesis_s_min, cfg.thesis_s_max), cfg, "provisional"
        ),
        "hcrf": write_spec(
            out / HCRF_SPEC, [HCRF_FILE], (cfg.thesis_s_min, cfg.thesis_s_max), cfg, "provisional"
        ),
    }
    experts = record(routes, "expert", cfg.calibration_runs, cfg.seed + 500)
    novices = record(routes, "novice", cfg.calibration_runs, cfg.seed + 700)
    scales, ranges = {}, {}
    for kind, spec in specs.items():
        e, n = window_similarities(spec, experts), window_similarities(spec, novices)
        ranges[kind] = similarity_range(e, n, cfg)
        scales[kind] = {"expert": _percentiles(e), "novice": _percentiles(n)}
        files = hmm_files if kind == "hmm" else [HCRF_FILE]
        write_spec(spec, files, ranges[kind], cfg, f"{kind}, calibration {cfg.calibration}")
        say(
            f"{kind}: window GS expert median {np.median(e):.3g}, novice median {np.median(n):.3g}; "
            f"eq. 10 range [{ranges[kind][0]:.4g}, {ranges[kind][1]:.4g}] -> K [{cfg.k_min:g}, {cfg.k_max:g}] N/m"
        )
    report = {
        "config": asdict(cfg),
        "summary": summary,
        "accuracy": {
            "hmm_segments": hmm_acc,
            "hmm_windows": hmm_window_acc,
            "hcrf_windows": hcrf_acc,
        },
        "score_percentiles": scales,
        "ranges": {k: {"s_min": v[0], "s_max": v[1]} for k, v in ranges.items()},
    }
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
    """`lbg-net demonstrate ch2`: record expert demonstrations, train the gesture HMMs
    and the HCRF, calibrate and write both inference specs into ``out_dir``.
    ``quick``: a small data set and tiny models (seconds, for a smoke test).
    Progress goes to the ``lbg_net.training`` logger."""
    return train_stylus_models(out_dir, QUICK if quick else StylusTrainingConfig())
