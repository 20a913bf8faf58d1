"""Helpers for the two ways sequences are passed around.

The estimators follow hmmlearn: ``X`` (n_samples, n_features) with all
sequences concatenated and ``lengths`` (n_sequences,). A list of
(T_i, n_features) arrays is accepted everywhere as well.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def concatenate(X, lengths=None) -> tuple[np.ndarray, np.ndarray]:
    """Return (X (n_samples, n_features) float64, lengths (n_sequences,) int)."""
    if isinstance(X, np.ndarray):
        X = np.asarray(X, dtype=float)
        if X.ndim != 2:
            raise ValueError(f"X must be 2-D (n_samples, n_features), got shape {X.shape}")
        if lengths is None:
            lengths = np.array([X.shape[0]])
        lengths = np.asarray(lengths, dtype=int)
        if lengths.sum() != X.shape[0] or np.any(lengths <= 0):
            raise ValueError(
                f"lengths must be positive and sum to {X.shape[0]}, got sum {lengths.sum()}"
            )
        return X, lengths
    seqs = [np.atleast_2d(np.asarray(s, dtype=float)) for s in X]
    if lengths is not None:
        raise ValueError("lengths must be None when X is a list of sequences")
    if not seqs:
        raise ValueError("no sequences given")
    return np.concatenate(seqs, axis=0), np.array([len(s) for s in seqs], dtype=int)


def split(X: np.ndarray, lengths: np.ndarray) -> list[np.ndarray]:
    """Inverse of :func:`concatenate`."""
    return np.split(X, np.cumsum(lengths)[:-1])


def as_list(X, lengths=None) -> list[np.ndarray]:
    return split(*concatenate(X, lengths))


SequenceList = Sequence[np.ndarray]
