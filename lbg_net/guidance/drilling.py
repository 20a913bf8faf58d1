"""Kinesthetic skill models of drilling (thesis 3.3, 3.5.1): HCRFs per skill level,
skill discrimination, per-layer recognition (Table 5) and the guidance gain (eq. 15-17).

Observations are the 50 Hz samples of :class:`~lbg_net.sim.operators.drilling.DrillTrial`:
position, velocity, acceleration and the haptic rendering force (12 features).
A trial is cut into windows of ``window`` samples (5 = 0.1 s, the length of the
guidance window).

What uses the recorded layers and what does not:

* **Training and evaluation** use them, as the thesis did ("the data sets were
  segmented into the five class labels"): :func:`fit_hcrf` labels each window
  with the layer in contact in most of its samples, :func:`recognition_loo`
  (Table 5) scores the held-out windows against them.
* **Run time never does.**  :class:`DrillingLbG` (the guidance gain) and
  :meth:`SkillModels.classify` (skill discrimination) see only the 12 features.
  The one exception is :class:`TrueLayerLbG`, an ablation that is handed the
  simulator's layer under the tip and says so (``reads_true_layer``).

Feature units (``SkillModelParams.feature_units``): the simulator records SI (m, m/s,
m/s², N); ``"mm"`` feeds the models position, velocity and acceleration in mm, mm/s,
mm/s² (the Phantom's API units) and the force in N, in training, scoring and at run
time alike (:func:`feature_scale`). The HCRF standardises every feature by its
training mean and standard deviation, so a per-feature change of units leaves z, the
fitted weights and every posterior the same up to rounding: MS is unit-free, and the
printed [-2500, 0] covers the same MS in mm as in SI (measured: docs/chapter3.md).

Motion similarity, eq. 15: MS = max_y log P(y | O_n, θ*) over the last n = 5
samples under the expert HCRF (eq. 13, a normalised posterior).  Eq. 15 prints
``arg max``; the value it feeds to eq. 17 is the maximum itself.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from lbg_net.control.filters import WINDOW_CH3, MovingAverage
from lbg_net.control.modulation import CH3_DRILLING, LinearModulation
from lbg_net.models.crossval import ClassificationReport, evaluate, leave_one_out
from lbg_net.models.hcrf import HCRF, HCRFWindowScorer
from lbg_net.sim.drilling.volume import Layer
from lbg_net.sim.operators.drilling import DrillTrial

LEVELS = ("expert", "resident")
LABELS = tuple(layer.name.lower() for layer in Layer)  # none, cortical, cancellous, marrow, necrosis
Discrimination = Literal["label_vote", "sum", "threshold"]
DISCRIMINATION_METHODS: tuple[str, ...] = ("label_vote", "sum", "threshold")


def layer_name(layer: int | Layer) -> str:
    return Layer(int(layer)).name.lower()


FeatureUnits = Literal["SI", "mm"]
#: the 12 features of a DrillTrial: position, velocity, acceleration (3 each), force (3)
_MM = np.r_[np.full(9, 1e3), np.ones(3)]


def feature_scale(units: FeatureUnits) -> np.ndarray | None:
    """The per-feature factor from the simulator's SI features to ``units`` (None for SI)."""
    if units == "SI":
        return None
    if units == "mm":
        return _MM
    raise ValueError(f"feature_units must be 'SI' or 'mm' (got {units!r})")


def in_units(features: np.ndarray, scale: np.ndarray | None) -> np.ndarray:
    return features if scale is None else features * scale


@dataclass(frozen=True)
class SkillModelParams:
    """HCRF sizes (thesis: 9 expert, 12 resident hidden states), training limits and the
    units the models see the features in."""

    expert_hidden: int = 9
    resident_hidden: int = 12
    sigma2: float = 10.0
    max_iter: int = 150
    window: int = 5
    window_step: int = 5
    random_state: int = 0
    feature_units: FeatureUnits = "SI"

    def __post_init__(self) -> None:
        feature_scale(self.feature_units)  # a bad unit name is an error here
        for name in ("expert_hidden", "resident_hidden", "max_iter", "window", "window_step"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1")
        if not self.sigma2 > 0:
            raise ValueError("sigma2 must be > 0")


def feature_windows(features: np.ndarray, window: int = 5, step: int = 5) -> list[np.ndarray]:
    """Consecutive windows (window, 12) of a trial's features; no labels involved."""
    return [features[s:s + window] for s in range(0, len(features) - window + 1, step)]


def trial_windows(trial: DrillTrial, window: int = 5, step: int = 5,
                  units: FeatureUnits = "SI") -> tuple[list[np.ndarray], np.ndarray]:
    """Training view: the windows of one trial (features in ``units``) and their majority layer names (n,)."""
    windows = feature_windows(in_units(trial.features, feature_scale(units)), window, step)
    labels = [layer_name(np.bincount(trial.labels[s:s + window], minlength=len(Layer)).argmax())
              for s in range(0, len(trial.labels) - window + 1, step)]
    return windows, np.array(labels, dtype=object).astype(str)


def _pooled(trials: Sequence[DrillTrial], params: SkillModelParams) -> tuple[list[np.ndarray], np.ndarray]:
    windows, labels = [], []
    for trial in trials:
        w, lab = trial_windows(trial, params.window, params.window_step, params.feature_units)
        windows += w
        labels.append(lab)
    return windows, np.concatenate(labels) if labels else np.array([], dtype=str)


def fit_hcrf(trials: Sequence[DrillTrial], n_hidden: int, params: SkillModelParams) -> HCRF:
    """One skill level's HCRF on the labelled windows of its trials."""
    windows, labels = _pooled(trials, params)
    if not windows:
        raise ValueError("no training windows (trials too short)")
    return HCRF(n_hidden=n_hidden, sigma2=params.sigma2, max_iter=params.max_iter,
                random_state=params.random_state).fit(windows, labels)


def window_similarity(model: HCRF, windows: Sequence[np.ndarray]) -> np.ndarray:
    """Eq. 15 per window: max_y log P(y | O_n) under ``model``, shape (n,)."""
    if not windows:
        return np.zeros(0)
    return model.predict_log_proba(list(windows)).max(axis=1)


# --------------------------------------------------------------------------- skill discrimination


@dataclass(frozen=True)
class TrialScores:
    """Both skill models on one trial's windows (features only).

    Attributes
    ----------
    expert_ms, resident_ms : (n,) eq. 15 similarity of every window under each model.
    segments : (n,) the layer the expert HCRF recognises in each window (its segmentation).
    """

    expert_ms: np.ndarray
    resident_ms: np.ndarray
    segments: np.ndarray

    @property
    def gap(self) -> float:
        """Mean resident-model minus mean expert-model similarity."""
        return float(self.resident_ms.mean() - self.expert_ms.mean())

    def label_votes(self) -> dict[str, str]:
        """Per recognised motion label: the level whose model is more similar on its windows."""
        votes = {}
        for label in dict.fromkeys(self.segments.tolist()):
            sel = self.segments == label
            votes[str(label)] = "expert" if self.expert_ms[sel].mean() >= self.resident_ms[sel].mean() \
                else "resident"
        return votes

    def by_sum(self) -> str:
        return "expert" if self.expert_ms.sum() >= self.resident_ms.sum() else "resident"

    def by_label_vote(self) -> str:
        votes = list(self.label_votes().values())
        n_expert, n_resident = votes.count("expert"), votes.count("resident")
        if n_expert == n_resident:
            return self.by_sum()
        return "expert" if n_expert > n_resident else "resident"


class SkillModels:
    """Expert and resident HCRFs and the skill discrimination built on them (thesis 3.5.3).

    A trial is classified from its motion alone.  Each window gets the eq. 15
    similarity under both models; the expert HCRF segments the trial into the
    motion labels it recognises.  ``classify(trial, method)``:

    * ``"label_vote"`` (thesis, default): each recognised motion label goes to
      the model more similar on that label's windows; the trial goes to the level
      with more labels (a tie: the larger summed similarity).
    * ``"sum"``: the level whose model has the larger summed similarity over the trial.
    * ``"threshold"``: a trained cut on :attr:`TrialScores.gap`, the midpoint of
      the two levels' mean gap over the training trials (set by :meth:`fit`).
    """

    def __init__(self, params: SkillModelParams = SkillModelParams()):
        self.params = params

    def fit(self, expert_trials: Sequence[DrillTrial], resident_trials: Sequence[DrillTrial]) -> SkillModels:
        p = self.params
        return self.with_models(fit_hcrf(expert_trials, p.expert_hidden, p),
                                fit_hcrf(resident_trials, p.resident_hidden, p),
                                expert_trials, resident_trials)

    def with_models(self, expert: HCRF, resident: HCRF, expert_trials: Sequence[DrillTrial],
                    resident_trials: Sequence[DrillTrial]) -> SkillModels:
        """Use already trained models; the threshold comes from the given training trials."""
        self.expert_, self.resident_ = expert, resident
        d_e = [self.trial_scores(t).gap for t in expert_trials]
        d_r = [self.trial_scores(t).gap for t in resident_trials]
        self.threshold_ = 0.5 * (float(np.mean(d_e)) + float(np.mean(d_r)))
        return self

    def trial_scores(self, trial: DrillTrial) -> TrialScores:
        windows = feature_windows(in_units(trial.features, feature_scale(self.params.feature_units)),
                                  self.params.window, self.params.window_step)
        if not windows:
            raise ValueError(f"the trial is shorter than one window ({self.params.window} samples)")
        log_e = self.expert_.predict_log_proba(windows)
        return TrialScores(expert_ms=log_e.max(axis=1),
                           resident_ms=window_similarity(self.resident_, windows),
                           segments=np.asarray(self.expert_.classes_)[log_e.argmax(axis=1)].astype(str))

    def classify(self, trial: DrillTrial, method: Discrimination = "label_vote") -> str:
        """'expert' or 'resident'."""
        return decide(self.trial_scores(trial), method, self.threshold_)


def decide(scores: TrialScores, method: Discrimination, threshold: float) -> str:
    """The level one discrimination ``method`` gives a trial's scores."""
    if method == "label_vote":
        return scores.by_label_vote()
    if method == "sum":
        return scores.by_sum()
    if method == "threshold":
        return "resident" if scores.gap > threshold else "expert"
    raise ValueError(f"unknown discrimination method {method!r} (one of {DISCRIMINATION_METHODS})")


def discrimination_rate(models: SkillModels, trials: Sequence[DrillTrial], levels: Sequence[str],
                        method: Discrimination = "label_vote") -> float:
    """Fraction of trials classified as their true level."""
    predicted = [models.classify(t, method) for t in trials]
    return float(np.mean([p == lv for p, lv in zip(predicted, levels)])) if trials else float("nan")


# --------------------------------------------------------------------------- Table 5


@dataclass(frozen=True)
class Fold:
    """One leave-one-out fold: the held-out trial indices and the model trained without them."""

    test: tuple[int, ...]
    model: HCRF


def _fit_fold(job) -> object:
    trials, n_hidden, params = job
    return fit_hcrf(trials, n_hidden, params)


def loo_folds(trials: Sequence[DrillTrial], n_hidden: int, params: SkillModelParams,
              groups: Sequence | None = None, on_fold=None, pool=None) -> list[Fold]:
    """Leave one trial out (or one group, e.g. a subject): a model per fold, trained on the rest.
    With ``pool`` (a ``concurrent.futures`` executor) the folds are fitted in its processes:
    each fit depends on its training trials and ``params`` only, so the folds are the same."""
    splits = leave_one_out(len(trials), groups)
    jobs = [([trials[j] for j in train], n_hidden, params) for train, _ in splits]
    fitted = map(_fit_fold, jobs) if pool is None else pool.map(_fit_fold, jobs)
    folds = []
    for i, ((_, test), model) in enumerate(zip(splits, fitted)):
        folds.append(Fold(tuple(int(j) for j in test), model))
        if on_fold is not None:
            on_fold(i, len(splits))
    return folds


def recognition_report(trials: Sequence[DrillTrial], folds: Sequence[Fold],
                       params: SkillModelParams) -> ClassificationReport:
    """Table 5: the layer of every held-out window predicted by its fold's model.

    The confusion matrix counts windows (rows: true layer, columns: predicted)."""
    truth, predicted = [], []
    for fold in folds:
        for j in fold.test:
            windows, labels = trial_windows(trials[j], params.window, params.window_step, params.feature_units)
            if windows:
                truth.append(labels)
                predicted.append(np.asarray(fold.model.predict(windows)).astype(str))
    y_true = np.concatenate(truth) if truth else np.array([], dtype=str)
    y_pred = np.concatenate(predicted) if predicted else np.array([], dtype=str)
    present = [lab for lab in LABELS if lab in set(y_true) | set(y_pred)]
    return evaluate(y_true, y_pred, labels=present)


def recognition_loo(trials: Sequence[DrillTrial], n_hidden: int, params: SkillModelParams,
                    groups: Sequence | None = None, on_fold=None) -> ClassificationReport:
    """Table 5 in one call: :func:`loo_folds` then :func:`recognition_report`."""
    return recognition_report(trials, loo_folds(trials, n_hidden, params, groups, on_fold), params)


# --------------------------------------------------------------------------- guidance gain


class DrillingLbG:
    """Guidance gain from the expert HCRF (eq. 15-17), one update per 50 Hz sample.

    Parameters
    ----------
    expert : fitted expert HCRF.
    window : n of eq. 15 (5 samples at 50 Hz).
    modulation : eq. 17 map (default: chapter 3, MS in [-2500, 0] -> K in [0, 250] N/m).
    smoothing : moving-average length of the gain (3 in chapter 3).
    feature_units : the units ``expert`` was trained in (the SI samples pushed are converted).

    ``update(features)`` sees the 12 features only.  Attributes after updates:
    ``last_similarity``, ``last_gain``.
    """

    reads_true_layer = False

    def __init__(self, expert: HCRF, window: int = 5, modulation: LinearModulation = CH3_DRILLING,
                 smoothing: int = WINDOW_CH3, feature_units: FeatureUnits = "SI"):
        self.expert = expert
        self.window = int(window)
        self._scale = feature_scale(feature_units)
        self.modulation = modulation
        self._scorer = HCRFWindowScorer(expert, self.window)
        self._filter = MovingAverage(smoothing)
        self.reset()

    def reset(self) -> None:
        self._scorer.reset(0)
        self._filter.reset()
        self.last_similarity = 0.0
        self.last_gain = 0.0

    def window_log_proba(self, features: np.ndarray) -> np.ndarray:
        """Push one sample (12,); log P(y | O_n) of the last ``window`` samples, (n_classes,)."""
        return self._scorer.push(0, in_units(features, self._scale))

    def motion_similarity(self, features: np.ndarray) -> float:
        """Push one sample (12,) and return eq. 15, max_y log P(y | O_n)."""
        return float(self.window_log_proba(features).max())

    def _gain(self, ms: float) -> float:
        self.last_similarity = ms
        self.last_gain = float(self._filter.push(self.modulation(ms)))
        return self.last_gain

    def update(self, features: np.ndarray) -> float:
        return self._gain(self.motion_similarity(features))


class TrueLayerLbG(DrillingLbG):
    """Ablation, simulation only: MS = log P(y_true | O_n) with y_true the simulator's layer.

    A real system does not know the layer under the tip; this variant measures
    what that knowledge would change.  A layer the expert never drilled scores
    -inf (eq. 17 then gives K_max).
    """

    reads_true_layer = True

    def __init__(self, expert: HCRF, window: int = 5, modulation: LinearModulation = CH3_DRILLING,
                 smoothing: int = WINDOW_CH3, feature_units: FeatureUnits = "SI"):
        super().__init__(expert, window, modulation, smoothing, feature_units)
        self._classes = [str(c) for c in expert.classes_]

    def similarity_to_layer(self, features: np.ndarray, layer: Layer) -> float:
        log_p = self.window_log_proba(features)
        name = layer_name(layer)
        return float(log_p[self._classes.index(name)]) if name in self._classes else float("-inf")

    def update(self, features: np.ndarray) -> float:
        raise TypeError("TrueLayerLbG needs the true layer: call update_with_true_layer")

    def update_with_true_layer(self, features: np.ndarray, layer: Layer) -> float:
        return self._gain(self.similarity_to_layer(features, layer))


Similarity = Literal["max", "true_layer"]


def make_lbg(expert: HCRF, similarity: Similarity, window: int, modulation: LinearModulation,
             smoothing: int, feature_units: FeatureUnits = "SI") -> DrillingLbG:
    """The guidance gain source for a similarity setting (``"max"``: eq. 15, the default)."""
    if similarity == "max":
        return DrillingLbG(expert, window, modulation, smoothing, feature_units)
    if similarity == "true_layer":
        return TrueLayerLbG(expert, window, modulation, smoothing, feature_units)
    raise ValueError(f"similarity must be 'max' or 'true_layer' (got {similarity!r})")


def motion_similarities(expert: HCRF, trials: Sequence[DrillTrial], similarity: Similarity = "max",
                        window: int = 5, feature_units: FeatureUnits = "SI") -> list[np.ndarray]:
    """Per trial, the streaming MS at every sample (the run-time scorer, no gain filter);
    the first ``window - 1`` values are of partial windows. ``true_layer`` reads the recorded layers."""
    lbg = make_lbg(expert, similarity, window, CH3_DRILLING, 1, feature_units)
    out = []
    for trial in trials:
        lbg.reset()
        out.append(np.array([lbg.similarity_to_layer(row, Layer(int(label))) if similarity == "true_layer"
                             else lbg.motion_similarity(row) for row, label in zip(trial.features, trial.labels)]))
    return out


def pretest_ms_min(expert: HCRF, trials: Sequence[DrillTrial], similarity: Similarity = "max",
                   percentile: float = 5.0, window: int = 5, feature_units: FeatureUnits = "SI") -> float:
    """MS_min from a 'pretest': a low percentile of the expert model's MS over ``trials``.

    The thesis chose [MS_min, MS_max] "based on the results of a pretest user
    study"; this replaces its -2500 with the ``percentile`` of what the expert
    HCRF actually gives resident motion, so eq. 17 spans K_min..K_max over the
    motions it will meet.  With ``similarity="true_layer"`` the pretest reads the
    recorded layers (that variant reads them at run time too).
    """
    values = np.concatenate(motion_similarities(expert, trials, similarity, window, feature_units) or [np.zeros(0)])
    finite = values[np.isfinite(values)]
    if not finite.size:
        raise ValueError("the pretest trials gave no finite motion similarity")
    return float(np.percentile(finite, percentile))
