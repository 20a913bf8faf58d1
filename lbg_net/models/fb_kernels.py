"""Compiled scaled forward and backward passes for Baum-Welch training (batched over
padded sequences): :func:`lbg_net.models.forward_backward.forward_scaled` and
``backward_scaled`` written as loops over sequences, steps and states.

The NumPy passes take one small (N × K) @ (K × K) product and three array calls per
step: at K = 3..30 and N = 3..30 sequences a step is a few hundred flops behind ~20 µs
of call overhead, and training spends most of its time there (ch.4's BIC grid: 17 of
25 s). Same formulas, same step order; each inner sum runs over the previous states in
index order, so the results equal NumPy's up to the rounding of sums BLAS takes in
another order (tests/models/test_fb_kernels.py). Logarithms and exponentials stay in
NumPy, outside the loops, so the pinned SIMD dispatch (lbg_net/simd.py) still decides
their last bits. Divisions by a zero scale give inf/NaN as NumPy's do
(``error_model="numpy"``), which the callers detect.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import njit

from lbg_net.numba_cache import ensure_cache_dir

ensure_cache_dir(__file__)

_F8 = numba.float64
_JIT = dict(cache=True, error_model="numpy", boundscheck=False, nogil=True)


@njit(numba.void(_F8[::1], _F8[:, ::1], _F8[:, :, ::1], _F8[:, :, ::1], _F8[:, ::1]), **_JIT)
def forward_pass(startprob, transmat, emis, alpha, scale):
    """α̂ (N, T, K) and the scales c (N, T), written into ``alpha`` and ``scale``."""
    n_seq, n_steps, n_states = emis.shape
    for n in range(n_seq):
        s = 0.0
        for j in range(n_states):
            a = startprob[j] * emis[n, 0, j]
            alpha[n, 0, j] = a
            s += a
        scale[n, 0] = s
        for j in range(n_states):
            alpha[n, 0, j] /= s
        for t in range(1, n_steps):
            s = 0.0
            for j in range(n_states):
                acc = 0.0
                for i in range(n_states):
                    acc += alpha[n, t - 1, i] * transmat[i, j]
                a = acc * emis[n, t, j]
                alpha[n, t, j] = a
                s += a
            scale[n, t] = s
            for j in range(n_states):
                alpha[n, t, j] /= s


@njit(numba.void(_F8[:, ::1], _F8[:, :, ::1], _F8[:, ::1], _F8[:, :, ::1], _F8[::1]), **_JIT)
def backward_pass(transmat, emis, scale, beta, work):
    """β̂ (N, T, K) scaled by the forward scales ``scale`` (N, T), written into ``beta``;
    ``work`` (K,) is scratch."""
    n_seq, n_steps, n_states = emis.shape
    for n in range(n_seq):
        for i in range(n_states):
            beta[n, n_steps - 1, i] = 1.0
        for t in range(n_steps - 2, -1, -1):
            for j in range(n_states):
                work[j] = emis[n, t + 1, j] * beta[n, t + 1, j]
            c = scale[n, t + 1]
            for i in range(n_states):
                acc = 0.0
                for j in range(n_states):
                    acc += work[j] * transmat[i, j]
                beta[n, t, i] = acc / c


def forward(startprob: np.ndarray, transmat: np.ndarray, emis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(alpha_hat (N, T, K), scale (N, T)) of emissions ``emis`` (N, T, K)."""
    emis = np.ascontiguousarray(emis, dtype=np.float64)
    alpha = np.empty_like(emis)
    scale = np.empty(emis.shape[:2])
    forward_pass(np.ascontiguousarray(startprob, dtype=np.float64),
                 np.ascontiguousarray(transmat, dtype=np.float64), emis, alpha, scale)
    return alpha, scale


def backward(transmat: np.ndarray, emis: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """beta_hat (N, T, K) of emissions ``emis`` (N, T, K) with forward scales ``scale`` (N, T)."""
    emis = np.ascontiguousarray(emis, dtype=np.float64)
    beta = np.empty_like(emis)
    backward_pass(np.ascontiguousarray(transmat, dtype=np.float64), emis,
                  np.ascontiguousarray(scale, dtype=np.float64), beta, np.empty(emis.shape[2]))
    return beta
