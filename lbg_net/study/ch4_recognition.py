"""Chapter 4 recognition accuracy (thesis 4.3.1: 85.2 %), leave one subject out.

The thesis does not say what was recognised; here: is a window of motion an
expert's or a novice's? Classes are the training people: the expert subjects
(their demonstrations and held-out runs) and the pretest novices. For every
person in turn, an expert and a novice Bakis GMM-HMM (λ_K's features, its K
unless ``n_states`` is given, lowered to what the remaining data supports) are
fitted on everyone else, and every window of that person's drives is
classified by the larger log P(O_n | λ) — computed by the run-time
:class:`~lbg_net.models.streaming.StreamingScorer` with the inference spec's
window and start prior, exactly as the inference service scores a window.
Reported per window and per drive (majority of its windows).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lbg_net.guidance.inference import InferenceSpec
from lbg_net.models.crossval import evaluate
from lbg_net.training.drive import DriveTrainingConfig, TrainingDrives, one_blas_thread, supports

CLASSES = ("expert", "novice")


@dataclass(frozen=True)
class RecognitionConfig:
    enabled: bool = True
    n_states: int | None = None     # None: the trained λ_K's K
    n_mix: int | None = None        # None: training.n_mix
    n_iter: int = 10

    def __post_init__(self) -> None:
        if self.n_states is not None and self.n_states < 1:
            raise ValueError(f"n_states must be >= 1 (got {self.n_states})")
        if self.n_iter < 1:
            raise ValueError(f"n_iter must be >= 1 (got {self.n_iter})")


def _fit(X: list[np.ndarray], k: int, m: int, cfg: RecognitionConfig, training: DriveTrainingConfig):
    from lbg_net.models.hmm import GMMHMM

    while k > 1 and supports(X, k, m) is not None:
        k -= 1
    model = GMMHMM(n_components=k, n_mix=m, topology="bakis", n_iter=cfg.n_iter, min_covar=training.min_covar,
                   init_refine=training.init_refine, random_state=training.seed)
    with one_blas_thread():
        return model.fit(X)


def classify_windows(models, drives, window: int, start_prior: str) -> list[np.ndarray]:
    """Per drive, the class index (into ``models``) of every full window; -1 where no model scores it."""
    from lbg_net.models.streaming import StreamingScorer

    scorer = StreamingScorer(models, window=window, start_prior=start_prior)
    out = []
    for d, X in enumerate(drives):
        labels = []
        for t, x in enumerate(X):
            s = scorer.push(d, x)
            if t >= window - 1:
                labels.append(int(np.argmax(s)) if np.isfinite(s).any() else -1)
        out.append(np.array(labels, dtype=int))
    return out


def leave_one_subject_out(drives: TrainingDrives, features, window: int, start_prior: str, k: int, m: int,
                          cfg: RecognitionConfig, training: DriveTrainingConfig):
    """(window report, drive report, K used per fold) over every training person."""
    people = drives.by_subject()
    label_of = {p: next(c for c in CLASSES if p.startswith(c)) for p in people}
    for c in CLASSES:
        if sum(label_of[p] == c for p in people) < 2:
            raise ValueError(f"recognition needs >= 2 {c} subjects to leave one out "
                             "(training.experts / training.calibration_runs)")
    y_win, p_win, y_drv, p_drv, ks = [], [], [], [], []
    for held in people:
        models = []
        for c in CLASSES:
            X = [t.features(features) for p, ts in people.items() if p != held and label_of[p] == c for t in ts]
            models.append(_fit(X, k, m, cfg, training))
        ks.append([int(mm.n_components) for mm in models])
        for labels in classify_windows(models, [t.features(features) for t in people[held]], window, start_prior):
            names = np.array([CLASSES[i] if i >= 0 else "none" for i in labels])
            y_win += [label_of[held]] * len(names)
            p_win += names.tolist()
            votes = [int(np.sum(labels == i)) for i in range(len(CLASSES))]
            y_drv.append(label_of[held])
            p_drv.append(CLASSES[int(np.argmax(votes))])
    labels = list(CLASSES) + (["none"] if "none" in p_win else [])
    return evaluate(y_win, p_win, labels), evaluate(y_drv, p_drv, list(CLASSES)), ks


def recognition_report(drives: TrainingDrives, spec: InferenceSpec, spec_path, cfg: RecognitionConfig,
                       training: DriveTrainingConfig) -> tuple[str, dict]:
    from lbg_net.models.modelfile import load_model

    mf = load_model(spec.stiffness.models[0])
    k = cfg.n_states or int(mf.model.n_components)
    m = cfg.n_mix or training.n_mix
    windows, per_drive, ks = leave_one_subject_out(drives, mf.feature_names, spec.window, spec.start_prior, k, m,
                                                   cfg, training)
    head = (f"Recognition (expert vs novice), leave one subject out over {len(drives.by_subject())} people; "
            f"features {', '.join(mf.feature_names)}; windows of n = {spec.window} scored by the run-time "
            f"StreamingScorer (start prior {spec.start_prior!r}); K target {k}, used per fold "
            f"(expert, novice) {sorted({tuple(x) for x in ks})}, {m} mixtures. Thesis: 85.2 %.")
    text = "\n\n".join([head, "per window", windows.format(), "per drive (majority of its windows)",
                        per_drive.format()]) + "\n"
    summary = {"window_accuracy": windows.accuracy, "drive_accuracy": per_drive.accuracy,
               "windows": windows.n, "drives": per_drive.n, "n_states_target": k, "n_mix": m,
               "n_states_per_fold": ks, "window": spec.window, "start_prior": spec.start_prior,
               "thesis_accuracy": 0.852}
    return text, summary

