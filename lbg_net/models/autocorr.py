"""Effective sample count of autocorrelated sequences (for BIC on 50 Hz recordings).

Consecutive samples of a 50 Hz demonstration are far from independent: BIC's
p log N penalty with N = frames treats every frame as a fresh observation. The
effective sample count of one demonstration of T frames is

    N_eff = T / τ_int,

τ_int the integrated autocorrelation time,

    τ_int = 1 + 2 Σ_{t=1}^{W} ρ(t),

ρ the normalised autocorrelation function (the biased estimator, by FFT, of the
demonstration's mean-removed samples) and W chosen by Sokal's automatic
windowing: the smallest W with W ≥ c · τ_int(W), c = 5 (Sokal 1997; as
``emcee.autocorr.integrated_time``). An AR(1) process x_t = φ x_{t−1} + ε_t has
τ_int = (1 + φ)/(1 − φ).

A demonstration has several features; :func:`sequence_time` combines their
τ_int with ``combine``:

- ``"max"`` (default): the slowest feature. One effective sample is a stretch
  over which *every* feature has decorrelated; a joint density is not known
  better than its slowest marginal. Conservative: it never counts more
  independent looks than the slowest coordinate allows.
- ``"mean"``: the arithmetic mean over features.

Features constant within a demonstration carry no autocorrelation information
and are left out; a demonstration with every feature constant has τ = T (one
effective sample). τ is capped at T (N_eff ≥ 1).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

COMBINE = ("max", "mean")


def autocorrelation(x: np.ndarray) -> np.ndarray:
    """Normalised autocorrelation ρ(t), t = 0..T−1, of a 1-D series (T,) (biased estimator, FFT)."""
    x = np.asarray(x, dtype=float)
    n = len(x)
    xc = x - x.mean()
    size = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(xc, n=size)
    acf = np.fft.irfft(f * np.conj(f), n=size)[:n]
    if acf[0] <= 0.0:
        raise ValueError("a constant series has no autocorrelation")
    return acf / acf[0]


def integrated_time(x: np.ndarray, c: float = 5.0) -> float:
    """τ_int of a 1-D series (T,) with Sokal's automatic window (smallest W ≥ c·τ_int(W)).

    If no window satisfies the rule (a series shorter than ~c·τ), the estimate at
    the last lag is returned, capped at T: a lower bound of the true τ."""
    x = np.asarray(x, dtype=float)
    n = len(x)
    if n < 2:
        return float(max(n, 1))
    rho = autocorrelation(x)
    taus = 2.0 * np.cumsum(rho) - 1.0  # τ(W) = 1 + 2 Σ_{t=1}^{W} ρ(t)
    ok = np.arange(n) >= c * taus
    w = int(np.argmax(ok)) if ok.any() else n - 1
    return float(min(max(taus[w], 1.0), n))


def feature_times(X: np.ndarray, c: float = 5.0) -> np.ndarray:
    """τ_int of every feature of one sequence X (T, D); NaN for a feature constant in X."""
    X = np.asarray(X, dtype=float)
    if X.ndim != 2:
        raise ValueError(f"expected (T, D), got shape {X.shape}")
    span = np.abs(X).max(axis=0) if len(X) else np.zeros(X.shape[1])
    out = np.full(X.shape[1], np.nan)
    for d in range(X.shape[1]):
        if X[:, d].std() > 1e-12 * max(span[d], 1e-300):
            out[d] = integrated_time(X[:, d], c)
    return out


def sequence_time(X: np.ndarray, combine: str = "max", c: float = 5.0) -> float:
    """τ of one sequence X (T, D): the features' τ_int combined by ``combine`` (see the module)."""
    if combine not in COMBINE:
        raise ValueError(f"combine must be one of {COMBINE}, got {combine!r}")
    taus = feature_times(X, c)
    taus = taus[np.isfinite(taus)]
    if not len(taus):
        return float(max(len(X), 1))
    tau = float(taus.max() if combine == "max" else taus.mean())
    return min(max(tau, 1.0), float(len(X)))


def effective_samples(sequences: Sequence[np.ndarray], combine: str = "max", c: float = 5.0) -> np.ndarray:
    """N_eff = T_i / τ_i of every sequence (n_sequences,), each sequence (T_i, D)."""
    return np.array([len(X) / sequence_time(X, combine, c) for X in sequences])
