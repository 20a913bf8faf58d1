"""Recognition metrics (eq. 11, Table 5) and cross-validation (leave-one-out, k-fold)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np


@dataclass
class ClassificationReport:
    """Confusion matrix and the rates derived from it.

    confusion[i, j]: number of class-i sequences predicted as class j.
    accuracy: overall fraction correct, Σ TP / N.
    recognition_rate: per class TP / (TP + FN) (the thesis' Table 5 rates).
    binary_accuracy: per class (TP + TN) / (TP + FP + FN + TN), eq. 11 one-vs-rest.
    """

    labels: list[str]
    confusion: np.ndarray

    @property
    def n(self) -> int:
        return int(self.confusion.sum())

    @property
    def accuracy(self) -> float:
        return float(np.trace(self.confusion) / max(self.n, 1))

    @property
    def recognition_rate(self) -> np.ndarray:
        support = self.confusion.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.diag(self.confusion) / support

    @property
    def binary_accuracy(self) -> np.ndarray:
        tp = np.diag(self.confusion)
        fp = self.confusion.sum(axis=0) - tp
        fn = self.confusion.sum(axis=1) - tp
        tn = self.n - tp - fp - fn
        return (tp + tn) / max(self.n, 1)

    def format(self) -> str:
        """Accuracy, per-class rates and the confusion matrix as a text table."""
        width = max(8, *(len(label) for label in self.labels)) + 1
        lines = [f"accuracy: {100 * self.accuracy:.1f} % ({np.trace(self.confusion)}/{self.n})", ""]
        lines.append("class".ljust(width) + "n".rjust(6) + "rate %".rjust(9) + "eq.11 %".rjust(9))
        for label, support, rate, acc in zip(
            self.labels, self.confusion.sum(axis=1), self.recognition_rate, self.binary_accuracy
        ):
            lines.append(
                label.ljust(width) + f"{support:6d}" + f"{100 * rate:9.1f}" + f"{100 * acc:9.1f}"
            )
        lines += ["", "confusion (rows: true, columns: predicted)"]
        lines.append(
            "".ljust(width) + "".join(label[: width - 1].rjust(width) for label in self.labels)
        )
        for label, row in zip(self.labels, self.confusion):
            lines.append(label.ljust(width) + "".join(f"{v:{width}d}" for v in row))
        return "\n".join(lines)


def evaluate(
    y_true: Sequence, y_pred: Sequence, labels: Sequence | None = None
) -> ClassificationReport:
    y_true, y_pred = np.asarray(y_true).astype(str), np.asarray(y_pred).astype(str)
    if y_true.shape != y_pred.shape:
        raise ValueError(f"{len(y_true)} true labels but {len(y_pred)} predictions")
    labels = [
        str(v)
        for v in (labels if labels is not None else np.unique(np.concatenate([y_true, y_pred])))
    ]
    index = {label: i for i, label in enumerate(labels)}
    confusion = np.zeros((len(labels), len(labels)), dtype=int)
    for t, p in zip(y_true, y_pred):
        confusion[index[t], index[p]] += 1
    return ClassificationReport(labels, confusion)


def k_fold(
    y: Sequence, k: int, random_state: int | None = None
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Stratified k folds: (train indices, test indices) pairs; every sample is tested once."""
    y = np.asarray(y)
    if k < 2 or k > len(y):
        raise ValueError(f"k must be in [2, {len(y)}], got {k}")
    rng = np.random.default_rng(random_state)
    fold_of = np.empty(len(y), dtype=int)
    offset = 0
    for label in np.unique(y):
        idx = rng.permutation(np.flatnonzero(y == label))
        fold_of[idx] = (
            np.arange(len(idx)) + offset
        ) % k  # continue round-robin so folds stay balanced
        offset += len(idx)
    return [(np.flatnonzero(fold_of != f), np.flatnonzero(fold_of == f)) for f in range(k)]


def leave_one_out(n: int, groups: Sequence | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """Leave one sample (or one group, e.g. one trial's segments) out at a time."""
    groups = np.arange(n) if groups is None else np.asarray(groups)
    if len(groups) != n:
        raise ValueError(f"{len(groups)} groups for {n} samples")
    return [(np.flatnonzero(groups != g), np.flatnonzero(groups == g)) for g in np.unique(groups)]


def cross_validate(
    make_classifier: Callable[[], object],
    sequences: Sequence[np.ndarray],
    y: Sequence,
    folds: list[tuple[np.ndarray, np.ndarray]],
    on_fold: Callable[[int, int], None] | None = None,
) -> ClassificationReport:
    """Fit a fresh classifier per fold (``fit(sequences, y)``/``predict(sequences)``); pool the test predictions."""
    y = np.asarray(y).astype(str)
    predictions = np.empty(len(y), dtype=object)
    for i, (train, test) in enumerate(folds):
        clf = make_classifier().fit([sequences[j] for j in train], y[train])
        predictions[test] = np.asarray(clf.predict([sequences[j] for j in test])).astype(str)
        if on_fold is not None:
            on_fold(i, len(folds))
    return evaluate(y, predictions.astype(str), labels=np.unique(y))
