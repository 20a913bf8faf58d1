"""Sequence classifiers and skill discrimination.

- :class:`HMMClassifier`: one GMM-HMM per class, label = argmax_j log P(O | λ_j) (eq. 7);
  the number of states per class optionally by BIC.
- :class:`~lbg_net.models.hcrf.HCRF` is itself a classifier (``fit``/``predict``);
  ``HCRFClassifier`` is an alias.
- :class:`SkillDiscriminator`: chapter 3 — an expert and a novice model (HMM
  classifiers, HCRFs or single HMMs); a motion segment belongs to the skill
  level whose model explains it better, a trial to the level with the larger
  summed score over its segments.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from lbg_net.models.bic import select_n_states
from lbg_net.models.gaussian import logsumexp
from lbg_net.models.hcrf import HCRF
from lbg_net.models.hmm import GMMHMM
from lbg_net.models.streaming import StreamingScorer

HCRFClassifier = HCRF


class HMMClassifier:
    """One HMM per class.

    template : hyperparameters of every per-class model (a GMMHMM, not fitted).
    n_states_range : if given, K per class by BIC over this range (else template's K).
    """

    def __init__(self, template: GMMHMM | None = None, n_states_range: Sequence[int] | None = None):
        self.template = template if template is not None else GMMHMM()
        self.n_states_range = list(n_states_range) if n_states_range is not None else None

    def get_params(self) -> dict:
        return {"template": self.template.get_params(), "n_states_range": self.n_states_range}

    def fit(self, sequences: Sequence[np.ndarray], y: Sequence) -> HMMClassifier:
        y = np.asarray(y).astype(str)
        if len(sequences) != len(y):
            raise ValueError(f"{len(sequences)} sequences but {len(y)} labels")
        self.classes_ = np.unique(y)
        self.models_ = []
        self.bic_tables_ = {}
        for label in self.classes_:
            seqs = [s for s, lab in zip(sequences, y) if lab == label]
            if self.n_states_range:
                result = select_n_states(seqs, n_states=self.n_states_range, template=self.template)
                self.models_.append(result.best)
                self.bic_tables_[str(label)] = result.table
            else:
                params = self.template.get_params()
                self.models_.append(GMMHMM(**params, callback=self.template.callback).fit(seqs))
        return self

    def score_matrix(self, sequences: Sequence[np.ndarray]) -> np.ndarray:
        """log P(O_i | λ_j), shape (n_sequences, n_classes)."""
        return np.column_stack([m.score_sequences(list(sequences)) for m in self.models_])

    def predict_log_proba(self, sequences: Sequence[np.ndarray]) -> np.ndarray:
        """Class posteriors under equal class priors, (n_sequences, n_classes)."""
        scores = self.score_matrix(sequences)
        return scores - logsumexp(scores, axis=1)[:, None]

    def predict(self, sequences: Sequence[np.ndarray]) -> np.ndarray:
        return self.classes_[np.argmax(self.score_matrix(sequences), axis=1)]

    def similarity(self, window: np.ndarray) -> float:
        """Eq. 7: GS = max_j log P(O | λ_j)."""
        return float(self.score_matrix([window])[0].max())

    def streaming_scorer(self, window: int = 5, start_prior: str = "occupancy") -> StreamingScorer:
        """A :class:`StreamingScorer` over the per-class models (columns in ``classes_`` order)."""
        return StreamingScorer(self.models_, window=window, start_prior=start_prior)


def segment_score(model, X: np.ndarray, label: str | None = None) -> float:
    """How well ``model`` explains one segment: log P(label | O) or log P(O | λ_label);
    the best class when ``label`` is None; log P(O | λ) for a single HMM."""
    if isinstance(model, GMMHMM):
        return model.score(X)
    scores = (
        model.predict_log_proba([X])[0] if isinstance(model, HCRF) else model.score_matrix([X])[0]
    )
    if label is None:
        return float(scores.max())
    idx = np.flatnonzero(model.classes_.astype(str) == str(label))
    if not len(idx):
        raise ValueError(f"label {label!r} unknown to the model (classes: {list(model.classes_)})")
    return float(scores[idx[0]])


class SkillDiscriminator:
    """Skill level from competing models, e.g. ``{"expert": hcrf_e, "novice": hcrf_r}``."""

    def __init__(self, models: Mapping[str, object]):
        if len(models) < 2:
            raise ValueError("need at least two skill models")
        self.levels = list(models)
        self.models = dict(models)

    def scores(
        self, segments: Sequence[np.ndarray], labels: Sequence[str] | None = None
    ) -> np.ndarray:
        """(n_segments, n_levels) segment scores under each level's model."""
        labels = [None] * len(segments) if labels is None else list(labels)
        return np.array(
            [
                [segment_score(self.models[lv], X, lab) for lv in self.levels]
                for X, lab in zip(segments, labels)
            ]
        )

    def predict(
        self, segments: Sequence[np.ndarray], labels: Sequence[str] | None = None
    ) -> np.ndarray:
        """Skill level of every segment."""
        return np.array(self.levels)[np.argmax(self.scores(segments, labels), axis=1)]

    def predict_trial(
        self, segments: Sequence[np.ndarray], labels: Sequence[str] | None = None
    ) -> str:
        """Skill level of a whole trial: the level with the largest summed segment score."""
        return self.levels[int(np.argmax(self.scores(segments, labels).sum(axis=0)))]
