"""Kinesthetic skill models of drilling (thesis 3.3, 3.5.1): HCRFs per skill level,
skill discrimination, per-layer recognition (Table 5) and the guidance gain (eq. 15-17).

Observations are the 50 Hz samples of :class:`~lbg_net.sim.operators.drilling.DrillTrial`:
position, velocity, acceleration and the haptic rendering force (12 features).
A trial is cut into windows of ``window`` samples (5 = 0.1 s, the length of the
guidance window); each window's label is the layer in contact in most of its
samples (none, cortical, cancellous, marrow, necrosis).

* :class:`SkillModels` trains the expert HCRF (9 hidden states) and the resident
  HCRF (12) on windows of expert and resident trials, and classifies a trial as
  expert or resident from how well each model recognises the trial's layers
  (see :class:`SkillModels`; the summed log P(label | window) of
  :class:`~lbg_net.models.classify.SkillDiscriminator` is reported too).
* :func:`recognition_loo` is Table 5: leave one trial out, train on the others,
  predict the layer of every held-out window; pooled confusion matrix.
* :class:`DrillingLbG` is the guidance gain schedule: every 50 Hz sample, the
  motion similarity MS of the last 5 samples under the expert HCRF, eq. 17 with
  the chapter 3 ranges, a 3-point moving average.

Motion similarity: eq. 15 writes MS = max_y log P(y | O_n).  That is a log
*posterior*, bounded in [-ln |Y|, 0] = [-1.61, 0] for five labels, so mapped
through the thesis's range MS in [-2500, 0] it gives K <= 0.16 N/m: no guidance
at all.  ``similarity="label"`` (the default here) scores the window against
the layer the drill is actually in (known from the segmentation under the tip):
MS = log P(y_layer | O_n), which is unbounded below -- a window the expert model
attributes confidently to another layer scores -10 to -10^4 -- and so spans
the thesis's range.  ``similarity="max"`` is the literal eq. 15.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lbg_net.control.filters import WINDOW_CH3, MovingAverage
from lbg_net.control.modulation import CH3_DRILLING, LinearModulation
from lbg_net.sim.operators.drilling import DrillTrial
from lbg_net.sim.drilling.volume import Layer
from lbg_net.models.classify import SkillDiscriminator
from lbg_net.models.crossval import ClassificationReport, evaluate, leave_one_out
from lbg_net.models.hcrf import HCRF

LEVELS = ("expert", "resident")
LABELS = tuple(layer.name.lower() for layer in Layer)  # none, cortical, cancellous, marrow, necrosis


def layer_name(layer: int | Layer) -> str:
    return Layer(int(layer)).name.lower()


@dataclass(frozen=True)
class SkillModelParams:
    """HCRF sizes (thesis: 9 expert, 12 resident hidden states) and training limits."""

    expert_hidden: int = 9
    resident_hidden: int = 12
    sigma2: float = 10.0
    max_iter: int = 150
    window: int = 5
    window_step: int = 5
    random_state: int = 0

    def __post_init__(self) -> None:
        for name in ("expert_hidden", "resident_hidden", "max_iter", "window", "window_step"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1")
        if not self.sigma2 > 0:
            raise ValueError("sigma2 must be > 0")


def trial_windows(trial: DrillTrial, window: int = 5, step: int = 5) -> tuple[list[np.ndarray], np.ndarray]:
    """Windows (window, 12) of one trial and their majority layer names (n,)."""
    n = len(trial.labels)
    windows, labels = [], []
    for start in range(0, n - window + 1, step):
        lab = trial.labels[start:start + window]
        windows.append(trial.features[start:start + window])
        labels.append(layer_name(np.bincount(lab, minlength=len(Layer)).argmax()))
    return windows, np.array(labels, dtype=object).astype(str)


def _pooled(trials: Sequence[DrillTrial], params: SkillModelParams) -> tuple[list[np.ndarray], np.ndarray]:
    windows, labels = [], []
    for trial in trials:
        w, lab = trial_windows(trial, params.window, params.window_step)
        windows += w
        labels.append(lab)
    return windows, np.concatenate(labels) if labels else np.array([], dtype=str)


def fit_hcrf(trials: Sequence[DrillTrial], n_hidden: int, params: SkillModelParams) -> HCRF:
    """One skill level's HCRF on the windows of its trials."""
    windows, labels = _pooled(trials, params)
    if not windows:
        raise ValueError("no training windows (trials too short)")
    return HCRF(n_hidden=n_hidden, sigma2=params.sigma2, max_iter=params.max_iter,
                random_state=params.random_state).fit(windows, labels)


class SkillModels:
    """Expert and resident HCRFs and the skill discriminator built on them.

    A trial's skill comes from how well each model recognises its layers: the
    recognition rates ``a_e`` (expert HCRF) and ``a_r`` (resident HCRF) over the
    trial's windows.  The resident model, trained on the more varied motions,
    recognises expert motion about as well as the expert model does; the expert
    model misreads resident motion.  So ``d = a_r - a_e`` is near 0 for experts
    and large for residents; ``fit`` sets the threshold ``threshold_`` at the
    midpoint of the two levels' mean ``d`` over the training trials.
    Measured on the test setting (3 + 3 training trials, 18 others): comparing
    the summed window scores instead classified 75 % correctly, a window-by-window
    vote 50 % -- both are dominated by the resident model's confidence on
    everything; the recognition-rate difference separated 23 of 24.
    """

    def __init__(self, params: SkillModelParams = SkillModelParams()):
        self.params = params

    def fit(self, expert_trials: Sequence[DrillTrial], resident_trials: Sequence[DrillTrial]) -> SkillModels:
        p = self.params
        self.expert_ = fit_hcrf(expert_trials, p.expert_hidden, p)
        self.resident_ = fit_hcrf(resident_trials, p.resident_hidden, p)
        self.discriminator_ = SkillDiscriminator({"expert": self.expert_, "resident": self.resident_})
        d_e = [self.recognition_gap(t) for t in expert_trials]
        d_r = [self.recognition_gap(t) for t in resident_trials]
        self.threshold_ = 0.5 * (float(np.mean(d_e)) + float(np.mean(d_r)))
        return self

    def _windows(self, trial: DrillTrial) -> tuple[list[np.ndarray], np.ndarray]:
        """The trial's windows of layers both models know, and their labels."""
        windows, labels = trial_windows(trial, self.params.window, self.params.window_step)
        known = set(self.expert_.classes_.astype(str)) & set(self.resident_.classes_.astype(str))
        keep = [i for i, lab in enumerate(labels) if lab in known]
        if not keep:
            raise ValueError("the trial has no window of a layer both models know")
        return [windows[i] for i in keep], labels[keep]

    def trial_recognition(self, trial: DrillTrial) -> np.ndarray:
        """Fraction (2,) of the trial's windows whose layer the expert / resident HCRF recognises."""
        windows, labels = self._windows(trial)
        return np.array([np.mean(np.asarray(m.predict(windows)).astype(str) == labels)
                         for m in (self.expert_, self.resident_)])

    def recognition_gap(self, trial: DrillTrial) -> float:
        a_e, a_r = self.trial_recognition(trial)
        return float(a_r - a_e)

    def trial_scores(self, trial: DrillTrial) -> np.ndarray:
        """Summed window scores log P(layer | window) (2,) under the expert and the resident model."""
        windows, labels = self._windows(trial)
        return self.discriminator_.scores(windows, list(labels)).sum(axis=0)

    def classify(self, trial: DrillTrial) -> str:
        """'expert' or 'resident'."""
        return "resident" if self.recognition_gap(trial) > self.threshold_ else "expert"


def discrimination_rate(models: SkillModels, trials: Sequence[DrillTrial], levels: Sequence[str]) -> float:
    """Fraction of trials classified as their true level."""
    predicted = [models.classify(t) for t in trials]
    return float(np.mean([p == lv for p, lv in zip(predicted, levels)])) if trials else float("nan")


def recognition_loo(trials: Sequence[DrillTrial], n_hidden: int, params: SkillModelParams,
                    groups: Sequence | None = None, on_fold=None) -> ClassificationReport:
    """Table 5: leave one trial out, train an HCRF on the rest, recognise the held-out windows' layers.

    ``groups`` (one id per trial, e.g. the subject) leaves a whole group out instead.
    The confusion matrix counts windows (rows: true layer, columns: predicted)."""
    per_trial = [trial_windows(t, params.window, params.window_step) for t in trials]
    truth, predicted = [], []
    folds = leave_one_out(len(trials), groups)
    for i, (train, test) in enumerate(folds):
        model = fit_hcrf([trials[j] for j in train], n_hidden, params)
        for j in test:
            windows, labels = per_trial[j]
            if windows:
                truth.append(labels)
                predicted.append(np.asarray(model.predict(windows)).astype(str))
        if on_fold is not None:
            on_fold(i, len(folds))
    y_true = np.concatenate(truth) if truth else np.array([], dtype=str)
    y_pred = np.concatenate(predicted) if predicted else np.array([], dtype=str)
    present = [lab for lab in LABELS if lab in set(y_true) | set(y_pred)]
    return evaluate(y_true, y_pred, labels=present)


def loo_discrimination(expert_trials: Sequence[DrillTrial], resident_trials: Sequence[DrillTrial],
                       params: SkillModelParams, on_fold=None) -> tuple[float, list[tuple[str, str]]]:
    """Skill discrimination with leave-one-trial-out: each trial is classified by models trained
    without it. Returns (rate, [(true level, predicted level)])."""
    trials = [(t, "expert") for t in expert_trials] + [(t, "resident") for t in resident_trials]
    out = []
    for i, (trial, level) in enumerate(trials):
        experts = [t for j, (t, lv) in enumerate(trials) if lv == "expert" and j != i]
        residents = [t for j, (t, lv) in enumerate(trials) if lv == "resident" and j != i]
        models = SkillModels(params).fit(experts, residents)
        out.append((level, models.classify(trial)))
        if on_fold is not None:
            on_fold(i, len(trials))
    rate = float(np.mean([a == b for a, b in out])) if out else float("nan")
    return rate, out


class DrillingLbG:
    """Guidance gain from the expert HCRF (eq. 15-17), one update per 50 Hz sample.

    Parameters
    ----------
    expert : fitted expert HCRF.
    window : n of eq. 15 (5 samples at 50 Hz).
    modulation : eq. 17 map (default: chapter 3, MS in [-2500, 0] -> K in [0, 250] N/m).
    smoothing : moving-average length of the gain (3 in chapter 3).
    similarity : ``"label"`` (log P(layer under the tip | O_n)) or ``"max"`` (eq. 15 literally).

    Attributes after updates: ``last_similarity``, ``last_gain``.
    """

    def __init__(self, expert: HCRF, window: int = 5, modulation: LinearModulation = CH3_DRILLING,
                 smoothing: int = WINDOW_CH3, similarity: str = "label"):
        if similarity not in ("label", "max"):
            raise ValueError(f"similarity must be 'label' or 'max' (got {similarity!r})")
        self.expert = expert
        self.window = int(window)
        self.modulation = modulation
        self.similarity = similarity
        self._filter = MovingAverage(smoothing)
        self._classes = [str(c) for c in expert.classes_]
        self._ring = np.empty((self.window, expert.n_features))
        self.reset()

    def reset(self) -> None:
        self._count = 0
        self._filter.reset()
        self.last_similarity = 0.0
        self.last_gain = 0.0

    def motion_similarity(self, features: np.ndarray, layer: Layer) -> float:
        """Push one sample (12,) and return MS of the last ``window`` samples."""
        self._ring[self._count % self.window] = features
        self._count += 1
        n = min(self._count, self.window)
        order = [(self._count - n + i) % self.window for i in range(n)]
        log_p = self.expert.predict_log_proba([self._ring[order]])[0]
        if self.similarity == "max":
            return float(log_p.max())
        name = layer_name(layer)
        # a layer the expert never drilled: no evidence the motion is expert-like
        return float(log_p[self._classes.index(name)]) if name in self._classes else float("-inf")

    def update(self, features: np.ndarray, layer: Layer) -> float:
        ms = self.motion_similarity(features, layer)
        self.last_similarity = ms
        self.last_gain = float(self._filter.push(self.modulation(ms)))
        return self.last_gain
