"""Scaled (non-log) forward-backward and log-space Viterbi, batched over sequences.

Emissions enter as ``log_b`` (T, K) per sequence. Each row is shifted by its
maximum before exponentiating (``e_t = exp(log_b_t − m_t)``, max 1), and the
forward variable is renormalised every step (scale ``c_t``), so
``log P(O) = Σ_t (log c_t + m_t)`` never under- or overflows.

Sequences of different lengths are padded to a common length with emission 1
in every state. That padding is exact, not an approximation: after the real
end, rows of A sum to one, so the scale factors are 1 (log 0) and the backward
variable at the true last step is exactly the vector of ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class PaddedBatch:
    """Sequences laid out as (N, T_max, ...) with a validity mask (N, T_max)."""

    lengths: np.ndarray
    mask: np.ndarray

    @classmethod
    def from_lengths(cls, lengths: np.ndarray) -> PaddedBatch:
        lengths = np.asarray(lengths, dtype=int)
        t_max = int(lengths.max())
        mask = np.arange(t_max)[None, :] < lengths[:, None]
        return cls(lengths, mask)

    def pad(self, flat: np.ndarray, fill: float) -> np.ndarray:
        """(sum(lengths), ...) -> (N, T_max, ...)."""
        out = np.full(self.mask.shape + flat.shape[1:], fill, dtype=flat.dtype)
        out[self.mask] = flat
        return out


def scaled_emissions(log_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """log_b (..., K) -> (e (..., K) with max 1, shift m (...,))."""
    shift = log_b.max(axis=-1)
    shift = np.where(np.isfinite(shift), shift, 0.0)
    return np.exp(log_b - shift[..., None]), shift


#: ``backend`` of the training passes: "numba" (lbg_net.models.fb_kernels, the default) or
#: "numpy" (the reference below)
FB_BACKENDS = ("numba", "numpy")


def _check_backend(backend: str) -> None:
    if backend not in FB_BACKENDS:
        raise ValueError(f"backend must be one of {FB_BACKENDS}, got {backend!r}")


def forward_scaled(
    startprob: np.ndarray, transmat: np.ndarray, emis: np.ndarray, backend: str = "numba"
) -> tuple[np.ndarray, np.ndarray]:
    """Normalised forward variables and log scales.

    emis: (N, T, K) scaled emissions. Returns alpha_hat (N, T, K) (each row
    sums to one) and log_c (N, T). −inf in log_c means the observation is
    impossible under the model. ``backend``: "numba" (compiled loops) or "numpy".
    """
    _check_backend(backend)
    if backend == "numba":
        from lbg_net.models import fb_kernels

        alpha, scale = fb_kernels.forward(startprob, transmat, emis)
        with np.errstate(divide="ignore"):
            return alpha, np.log(scale)
    n_seq, n_steps, _n_states = emis.shape
    alpha = np.empty_like(emis)
    scale = np.empty((n_seq, n_steps))
    a = startprob * emis[:, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        for t in range(n_steps):
            if t:
                a = (alpha[:, t - 1] @ transmat) * emis[:, t]
            s = a.sum(axis=1)
            scale[:, t] = s
            alpha[:, t] = a / s[:, None]
        return alpha, np.log(scale)


def backward_scaled(transmat: np.ndarray, emis: np.ndarray, log_c: np.ndarray,
                    backend: str = "numba") -> np.ndarray:
    """Backward variables scaled with the forward scales. Returns beta_hat (N, T, K).
    ``backend``: "numba" (compiled loops) or "numpy"."""
    _check_backend(backend)
    scale = np.exp(log_c)
    if backend == "numba":
        from lbg_net.models import fb_kernels

        return fb_kernels.backward(transmat, emis, scale)
    _n_seq, n_steps, _n_states = emis.shape
    beta = np.empty_like(emis)
    beta[:, -1] = 1.0
    for t in range(n_steps - 2, -1, -1):
        beta[:, t] = ((emis[:, t + 1] * beta[:, t + 1]) @ transmat.T) / scale[:, t + 1, None]
    return beta


def log_likelihoods(startprob, transmat, log_b: np.ndarray) -> np.ndarray:
    """log P(O_n | λ) per padded sequence. log_b (N, T, K) (padding = 0).

    Sequences whose scaled pass underflows (an observation whose every
    reachable state has a density below ~1e-308 relative to the best state),
    or whose scaled backward pass overflows (a state lost to the forward pass's
    underflow that the future favours beyond ~1e308), are redone exactly in log space.
    """
    emis, shift = scaled_emissions(log_b)
    _, log_c = forward_scaled(startprob, transmat, emis)
    out = log_c.sum(axis=1) + shift.sum(axis=1)
    bad = ~np.isfinite(out) | (log_c.min(axis=1) < -600.0)
    # A state whose α̂ underflowed to 0 is lost to the scaled forward pass; if the future
    # favours it by more than ~1e308 the lost paths dominate and log P is wrong. Exactly
    # then the scaled backward variable overflows (see posteriors_log).
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        beta = backward_scaled(transmat, emis, np.where(np.isfinite(log_c), log_c, 0.0))
    bad |= ~np.isfinite(beta).reshape(len(beta), -1).all(axis=1)
    if np.any(bad):
        with np.errstate(divide="ignore"):
            log_start, log_trans = np.log(startprob), np.log(transmat)
        out[bad] = [forward_log(log_start, log_trans, seq) for seq in log_b[bad]]
    return out


def forward_log(log_startprob: np.ndarray, log_transmat: np.ndarray, log_b: np.ndarray) -> float:
    """log P(O | λ) of one sequence by the log-space forward recursion (slow, exact). log_b (T, K)."""
    from lbg_net.models.gaussian import logsumexp

    la = log_startprob + log_b[0]
    for t in range(1, len(log_b)):
        la = logsumexp(la[:, None] + log_transmat, axis=0) + log_b[t]
    return float(logsumexp(la, axis=0))


def viterbi(
    log_startprob: np.ndarray, log_transmat: np.ndarray, log_b: np.ndarray
) -> tuple[float, np.ndarray]:
    """Most likely state path of one sequence. log_b (T, K). Returns (log prob, path (T,))."""
    n_steps, n_states = log_b.shape
    delta = log_startprob + log_b[0]
    back = np.empty((n_steps, n_states), dtype=np.intp)
    for t in range(1, n_steps):
        cand = delta[:, None] + log_transmat  # (from, to)
        back[t] = np.argmax(cand, axis=0)
        delta = cand[back[t], np.arange(n_states)] + log_b[t]
    path = np.empty(n_steps, dtype=np.intp)
    path[-1] = int(np.argmax(delta))
    for t in range(n_steps - 1, 0, -1):
        path[t - 1] = back[t, path[t]]
    return float(delta[path[-1]]), path


def posteriors_log(
    log_startprob: np.ndarray, log_transmat: np.ndarray, log_b: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """State posteriors of one sequence by the log-space forward-backward (slow, exact).

    log_b (T, K). Returns (gamma (T, K), Σ_t ξ_t (K, K), log P(O | λ)). The E-step uses it
    for the sequences whose scaled backward pass overflows: a state whose scaled forward
    variable has underflowed to 0 (the past rules it out beyond 1e-308) while the future
    favours it by more than 1e308 has β̂ = ∞, and α̂ β̂ = 0 · ∞ is NaN; in log space the
    product is finite and exact.
    """
    from lbg_net.models.gaussian import logsumexp

    n_steps, n_states = log_b.shape
    la = np.empty((n_steps, n_states))
    lb = np.zeros((n_steps, n_states))
    with np.errstate(divide="ignore"):
        la[0] = log_startprob + log_b[0]
        for t in range(1, n_steps):
            la[t] = logsumexp(la[t - 1][:, None] + log_transmat, axis=0) + log_b[t]
        for t in range(n_steps - 2, -1, -1):
            lb[t] = logsumexp(log_transmat + (log_b[t + 1] + lb[t + 1])[None, :], axis=1)
    log_p = float(logsumexp(la[-1], axis=0))
    gamma = np.exp(la + lb - log_p)
    # ξ summed over t: exp(la_t(i) + log a_ij + log b_{t+1}(j) + lb_{t+1}(j) − log P)
    right = log_b[1:] + lb[1:]                                   # (T-1, K)
    log_xi = la[:-1, :, None] + log_transmat[None] + right[:, None, :] - log_p
    xi_sum = np.exp(logsumexp(log_xi, axis=0)) if n_steps > 1 else np.zeros((n_states, n_states))
    return gamma, xi_sum, log_p
