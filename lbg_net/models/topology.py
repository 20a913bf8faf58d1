"""Transition structure: Bakis (left-to-right) and ergodic.

The structure is a boolean mask of allowed transitions. Baum-Welch keeps
disallowed entries exactly zero (their expected counts are zero), so the mask
also defines which entries of ``transmat_`` are free parameters for BIC.
"""

from __future__ import annotations

import numpy as np

TOPOLOGIES = ("bakis", "ergodic")


def transition_mask(n_states: int, topology: str, max_jump: int = 1) -> np.ndarray:
    """Allowed transitions (n_states, n_states) bool.

    Bakis: from state i to i, i+1, ..., i+max_jump (clipped at the last state).
    """
    if topology == "ergodic":
        return np.ones((n_states, n_states), dtype=bool)
    if topology != "bakis":
        raise ValueError(f"topology must be one of {TOPOLOGIES}, got {topology!r}")
    if max_jump < 0:
        raise ValueError(f"max_jump must be >= 0, got {max_jump}")
    i, j = np.indices((n_states, n_states))
    return (j >= i) & (j - i <= max_jump)


def start_mask(n_states: int, topology: str) -> np.ndarray:
    """Allowed initial states: state 0 only for Bakis, all for ergodic."""
    if topology == "bakis":
        mask = np.zeros(n_states, dtype=bool)
        mask[0] = True
        return mask
    return np.ones(n_states, dtype=bool)


def count_free_transition_parameters(mask: np.ndarray) -> int:
    """Free parameters of a row-stochastic matrix with structural zeros."""
    per_row = mask.sum(axis=-1)
    return int(np.sum(np.maximum(per_row - 1, 0)))


def mean_occupancy(startprob: np.ndarray, transmat: np.ndarray, horizon: int) -> np.ndarray:
    """Average state distribution (1/H) Σ_{t<H} π Aᵗ over ``horizon`` steps.

    For a Bakis model the stationary distribution sits entirely on the last
    state, so the average over a typical sequence length is the meaningful
    "where might a window start" distribution.
    """
    dist = np.asarray(startprob, dtype=float).copy()
    total = np.zeros_like(dist)
    for _ in range(max(int(horizon), 1)):
        total += dist
        dist = dist @ transmat
    return total / total.sum()
