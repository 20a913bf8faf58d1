"""Streaming window scorer: log P(O_n | λ_j) for several HMMs at every sample (eq. 7, 23).

One :class:`StreamingScorer` serves many streams (rigs); each stream keeps a
ring of its last ``window`` samples. ``push`` returns, for every model, the
log-likelihood of the current window, exactly what a full forward pass over
the same window with the same start prior returns (up to float rounding).
During warm-up (fewer than ``window`` samples seen) the window is the samples
seen so far.

Start prior of a window
-----------------------
A sliding window starts mid-motion, so the model's π (= [1, 0, …] for Bakis)
is the wrong prior for its first sample. ``start_prior`` chooses:

- ``"occupancy"`` (default): the model's average state occupancy — the
  posterior occupancy averaged over its training data (``occupancy_``) or,
  for models fitted elsewhere, the average of π Aᵗ over a horizon. The score
  is then a context-free "how well does this window fit somewhere in the
  motion".
- ``"forward"``: the forward prediction from the stream's own past: the
  filtered state distribution of the sample before the window (filtered from
  π at the stream's start, one sample at a time), propagated by A. The score
  is log P(O_window | O_past).
- ``"model"``: π itself (only sensible for windows that start with the motion).

Hot path
--------
No Python loops over states, samples or window positions. Internally every
(state i, component m) pair is a sub-state with transitions
A'[(i,m), (j,m')] = a_ij w_jm' and emission N_jm'(x); the forward recursion
over sub-states gives exactly the mixture HMM's likelihood and saves the
per-sample sum over components. Per push, for all models at once:

1. emission: one matrix-vector product gives every component's density
   exp(log N(x) − c_j), the Gaussian log-density expanded as
   w·[vec(xxᵀ), x, 1] around a common centre; precision Cholesky factors and
   log-determinants are folded into w at construction, and c_j (model j's
   highest density peak) keeps every factor <= 1;
2. forward rows: for each of the n window starts s still alive the scorer
   keeps the unnormalised forward row f_s = (prior_s ⊙ e_s)·M_{s+1}⋯M_t with
   M = A'·diag(e). A new sample multiplies all n rows by M_t in one batched
   (n × S)·(S × S) product and replaces the expired row with prior_t ⊙ e_t;
3. log P(window) = log Σ f_{t−n+1} + L·c_j (L = window length).

Rows cannot overflow (factors <= 1, stochastic rows). If the answer underflows
(a window far outside a model) the window is recomputed exactly in log space
from the ring of raw samples. A scorer is not thread-safe; use one per thread.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from dataclasses import dataclass

import numpy as np

from lbg_net.models.gaussian import LOG_2PI, logsumexp, precision_cholesky, quadratic_form_weights
from lbg_net.models.hmm import GMMHMM

START_PRIORS = ("occupancy", "forward", "model")
_UNDERFLOW = 1e-280


@dataclass
class _StreamState:
    """Per-stream rings over the last n samples; the slot of sample t is t mod n."""

    rows: np.ndarray  # (J, n, S) unnormalised forward rows, one per live window start
    spare: np.ndarray  # (J, n, S) scratch for the row update (no allocation per push)
    samples: np.ndarray  # (n, D) raw samples, for the exact log-space fallback
    priors: np.ndarray  # (n, J, S) start prior of each sample's row ("forward" mode)
    count: int = 0
    filtered: np.ndarray | None = None  # (J, S) running forward filter ("forward" mode)


class StreamingScorer:
    """Score the last ``window`` samples of each stream under several GMM-HMMs.

    models : HMMs sharing ``n_features``; they may differ in K and M.
    window : n, samples per window (thesis: 5 at 50 Hz).
    start_prior : ``"occupancy"``, ``"forward"`` or ``"model"`` (see module doc).
    occupancy_horizon : steps for the π Aᵗ average when a model has no ``occupancy_``.
    """

    def __init__(
        self,
        models: Sequence[GMMHMM],
        window: int = 5,
        start_prior: str = "occupancy",
        occupancy_horizon: int = 100,
    ):
        if not models:
            raise ValueError("at least one model is needed")
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        if start_prior not in START_PRIORS:
            raise ValueError(f"start_prior must be one of {START_PRIORS}, got {start_prior!r}")
        n_features = {m.n_features for m in models}
        if len(n_features) != 1:
            raise ValueError(f"models disagree on n_features: {sorted(n_features)}")
        self.window = int(window)
        self.start_prior = start_prior
        self.n_models = len(models)
        self.n_features = n_features.pop()
        self._build(models, occupancy_horizon)
        self._streams: dict[Hashable, _StreamState] = {}

    # ---------------------------------------------------------------- setup
    def _build(self, models: Sequence[GMMHMM], horizon: int) -> None:
        J, D = self.n_models, self.n_features
        K = max(m.n_components for m in models)
        M = max(m.weights_.shape[1] for m in models)
        self.n_states = K
        S = K * M
        self._shape = (J, K, M)
        # Padding: states and components with weight 0 and density 0 contribute exactly nothing.
        trans = np.zeros((J, K, K))
        weights = np.zeros((J, K, M))
        start = np.zeros((J, K))
        occupancy = np.zeros((J, K))
        means = np.zeros((J, K, M, D))
        covars = np.broadcast_to(np.eye(D), (J, K, M, D, D)).copy()
        real = np.zeros((J, K, M), dtype=bool)
        for j, m in enumerate(models):
            k, mm = m.weights_.shape
            trans[j, :k, :k] = m.transmat_
            weights[j, :k, :mm] = m.weights_
            start[j, :k] = m.startprob_
            occupancy[j, :k] = m.start_occupancy(horizon)
            means[j, :k, :mm] = m.means_
            covars[j, :k, :mm] = m.covars_
            real[j, :k, :mm] = True
        # Sub-state chain: A'[(i,m),(j,m')] = a_ij w_jm', prior'(j,m) = prior_j w_jm.
        sub = np.broadcast_to(
            trans[:, :, None, :, None] * weights[:, None, None, :, :], (J, K, M, K, M)
        )
        self._transmat = np.ascontiguousarray(sub).reshape(J, S, S)
        self._startprob = (start[:, :, None] * weights).reshape(J, S)
        self._occupancy = (occupancy[:, :, None] * weights).reshape(J, S)
        with np.errstate(divide="ignore"):
            self._log_transmat = np.log(self._transmat)
        flat_means = means.reshape(-1, D)
        self._center = flat_means[real.reshape(-1)].mean(axis=0)
        log_w = np.where(real, 0.0, -np.inf).reshape(-1)
        quad = quadratic_form_weights(
            flat_means - self._center, covars.reshape(-1, D, D), log_w
        ).reshape(J, S, -1)
        # c_j: the highest density peak of model j, so every scaled density is <= 1.
        _, log_det = precision_cholesky(covars.reshape(-1, D, D))
        peak = np.where(real.reshape(-1), -0.5 * (D * LOG_2PI + log_det), -np.inf).reshape(J, S)
        self._peak = peak.max(axis=1)  # (J,)
        quad[:, :, -1] -= self._peak[:, None]
        self._quad = quad
        self._ones = np.ones(S)
        self._prior = {"occupancy": self._occupancy, "model": self._startprob, "forward": None}[
            self.start_prior
        ]
        self._features = np.zeros(D * D + D + 1)
        self._features[-1] = 1.0
        self._outer = self._features[: D * D].reshape(D, D)
        self._linear = self._features[D * D : D * D + D]
        # log P(window) = log Σ rows + L·c_j, per window length L.
        self._offsets = [length * self._peak for length in range(self.window + 1)]

    def _new_stream(self) -> _StreamState:
        J, K, M = self._shape
        n = self.window
        return _StreamState(
            rows=np.zeros((J, n, K * M)),
            spare=np.zeros((J, n, K * M)),
            samples=np.zeros((n, self.n_features)),
            priors=np.zeros((n, J, K * M)),
        )

    # ------------------------------------------------------------------ API
    @property
    def streams(self) -> list[Hashable]:
        return list(self._streams)

    def reset(self, stream_id: Hashable) -> None:
        """Forget a stream's history (e.g. a rig restarted its motion)."""
        self._streams.pop(stream_id, None)

    def log_emission(self, x: np.ndarray) -> np.ndarray:
        """log b_k(x) of one sample for every model and state, (n_models, n_states)."""
        J, K, M = self._shape
        return (
            logsumexp(self._log_densities(np.atleast_2d(x))[0].reshape(J, K, M), axis=2)
            + self._peak[:, None]
        )

    def push(self, stream_id: Hashable, x: np.ndarray) -> np.ndarray:
        """Add one sample (n_features,) to a stream; return log P(window | λ_j), shape (n_models,)."""
        if getattr(x, "shape", None) != (self.n_features,):
            x = np.asarray(x, dtype=float)
            if x.shape != (self.n_features,):
                raise ValueError(f"sample must have shape ({self.n_features},), got {x.shape}")
        st = self._streams.get(stream_id)
        if st is None:
            st = self._streams[stream_id] = self._new_stream()
        n = self.window
        t = st.count
        p = t % n
        st.count = t + 1
        st.samples[p] = x
        # Emission of every sub-state of every model: one product, one exp.
        xc = np.subtract(x, self._center, out=self._linear)
        np.multiply(xc[:, None], xc, out=self._outer)
        e = self._quad @ self._features  # (J, S)
        np.exp(e, out=e)
        # Extend every live window start by the new sample, then start a new
        # one in the expired row p.
        if t:
            np.matmul(st.rows, self._transmat, out=st.spare)
            np.multiply(st.spare, e[:, None, :], out=st.rows)
        prior = self._prior if self._prior is not None else self._forward_prior(st)
        new_row = st.rows[:, p]
        np.multiply(prior, e, out=new_row)
        if self._prior is None:
            st.priors[p] = prior
            mass = np.add.reduce(new_row, axis=1, keepdims=True)
            if np.minimum.reduce(mass[:, 0]) > _UNDERFLOW:
                st.filtered = new_row / mass
            else:  # every density underflowed: filter this sample in log space
                with np.errstate(divide="ignore"):
                    log_u = np.log(prior) + self._log_densities(x[None])[0]
                st.filtered = np.exp(log_u - logsumexp(log_u, axis=1)[:, None])
        length = min(n, t + 1)
        start = (t + 1 - n) % n if t + 1 >= n else 0
        total = st.rows[:, start] @ self._ones
        if np.minimum.reduce(total) > _UNDERFLOW:
            np.log(total, out=total)
            total += self._offsets[length]
            return total
        return self._log_space(st, start, length)

    def window_prior(self, stream_id: Hashable) -> np.ndarray:
        """Start prior over states of the stream's current window, (n_models, n_states) (padded states 0)."""
        J, K, M = self._shape
        if self._prior is not None:
            prior = self._prior
        else:
            st = self._streams[stream_id]
            n = self.window
            prior = st.priors[(st.count - n) % n if st.count >= n else 0]
        return prior.reshape(J, K, M).sum(axis=2)

    # ------------------------------------------------------------- internals
    def _forward_prior(self, st: _StreamState) -> np.ndarray:
        """P(S_t | O_1..t−1): the running filter pushed through A' (π' at the stream's start)."""
        if st.filtered is None:
            return self._startprob
        return np.matmul(st.filtered[:, None, :], self._transmat)[:, 0]

    def _log_densities(self, X: np.ndarray) -> np.ndarray:
        """log N(x) − c_j for every sub-state, (T, J, S)."""
        Xc = X - self._center
        T, D = Xc.shape
        feats = np.concatenate(
            [(Xc[:, :, None] * Xc[:, None, :]).reshape(T, D * D), Xc, np.ones((T, 1))], axis=1
        )
        return np.einsum("tf,jsf->tjs", feats, self._quad)

    def _log_space(self, st: _StreamState, start: int, length: int) -> np.ndarray:
        """The window's log-likelihood by an exact log-space forward pass over the raw samples."""
        n = self.window
        slots = [(start + i) % n for i in range(length)]
        log_b = self._log_densities(st.samples[slots])  # (L, J, S)
        prior = self._prior if self._prior is not None else st.priors[start]
        with np.errstate(divide="ignore"):
            la = np.log(prior) + log_b[0]
            for i in range(1, length):
                # log-sum-exp over the predecessor states as one matrix product: shift
                # by each model's max, propagate in the linear domain, return to logs
                # (only terms below e^-745 of the max are lost; a full (S, S)
                # logsumexp per step cost ~10x more, on every out-of-model window)
                m = la.max(axis=1, keepdims=True)
                m[~np.isfinite(m)] = 0.0
                pred = np.matmul(np.exp(la - m)[:, None, :], self._transmat)[:, 0]
                la = np.log(pred) + m + log_b[i]
        return logsumexp(la, axis=1) + self._offsets[length]
