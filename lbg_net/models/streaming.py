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
  filtered state distribution just before the window (computed from π at the
  stream's start, one sample at a time as samples leave the window),
  propagated by A. The score is log P(O_window | O_past).
- ``"model"``: π itself (only sensible for windows that start with the motion).

Hot path
--------
No Python loops over states, samples or window positions. Per push, for all
models at once:

1. emission: one matrix-vector product gives every component's log-density
   (the Gaussian log-density expanded as w·[vec(xxᵀ), x, 1] around a common
   centre; precision Cholesky factors, log-determinants and log weights are
   folded into w at construction), then scaled to e_t = exp(log b_t − m_t);
2. forward rows: the scorer keeps, for each of the n window starts s still
   alive, the unnormalised forward row f_s = (prior_s ⊙ e_s)·M_{s+1}⋯M_t with
   M = A·diag(e). A new sample multiplies all n rows by M_t in one batched
   (n × K)·(K × K) product and replaces the expired row with prior_t ⊙ e_t;
3. log P(window) = log Σ f_{t−n+1} + Σ m over the window.

Rows are products of at most n scaled emissions (max 1) and stochastic rows,
so they cannot overflow; if the answer underflows (a window far outside a
model), the window is recomputed from the ring of emissions with per-step
renormalisation — slower but exact. A scorer is not thread-safe; use one per
thread.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from dataclasses import dataclass

import numpy as np

from lbg_net.models.gaussian import quadratic_form_weights
from lbg_net.models.hmm import GMMHMM

START_PRIORS = ("occupancy", "forward", "model")
_UNDERFLOW = 1e-280


@dataclass
class _StreamState:
    """Per-stream rings over the last n samples; the slot of sample t is t mod n."""

    rows: np.ndarray  # (J, n, K) unnormalised forward rows, one per live window start
    emis: np.ndarray  # (n, J, K) scaled emissions e_t (for the renormalised fallback)
    priors: np.ndarray  # (n, J, K) start prior used by the row of sample t
    shift: np.ndarray  # (n, J) log-scale m_t of e_t; unfilled slots are 0
    count: int = 0
    filtered: np.ndarray | None = None  # (J, K) running forward filter, "forward" mode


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
        # Padding states: prior 0, no way in, emission 0 -> contribute exactly nothing.
        self._transmat = np.zeros((J, K, K))
        self._startprob = np.zeros((J, K))
        self._occupancy = np.zeros((J, K))
        means = np.zeros((J, K, M, D))
        covars = np.broadcast_to(np.eye(D), (J, K, M, D, D)).copy()
        log_w = np.full((J, K, M), -np.inf)
        for j, m in enumerate(models):
            k, mm = m.weights_.shape
            self._transmat[j] = np.eye(K)
            self._transmat[j, :k, :k] = m.transmat_
            self._startprob[j, :k] = m.startprob_
            self._occupancy[j, :k] = m.start_occupancy(horizon)
            means[j, :k, :mm] = m.means_
            covars[j, :k, :mm] = m.covars_
            with np.errstate(divide="ignore"):
                log_w[j, :k, :mm] = np.log(m.weights_)
        # Expanding the quadratic form around a common centre keeps its terms small.
        self._center = means.reshape(-1, D)[np.isfinite(log_w).reshape(-1)].mean(axis=0)
        quad = quadratic_form_weights(means.reshape(-1, D) - self._center, covars.reshape(-1, D, D), log_w.reshape(-1))
        self._quad = quad.reshape(J, K * M, -1)
        self._shape = (J, K, M)
        self._ones = np.ones(K)
        self._prior = {"occupancy": self._occupancy, "model": self._startprob, "forward": None}[self.start_prior]
        self._features = np.zeros(D * D + D + 1)
        self._features[-1] = 1.0
        self._outer = self._features[: D * D].reshape(D, D)
        self._linear = self._features[D * D : D * D + D]

    def _new_stream(self) -> _StreamState:
        J, K, _ = self._shape
        n = self.window
        return _StreamState(
            rows=np.zeros((J, n, K)),
            emis=np.zeros((n, J, K)),
            priors=np.zeros((n, J, K)),
            shift=np.zeros((n, J)),
        )

    # ------------------------------------------------------------------ API
    @property
    def streams(self) -> list[Hashable]:
        return list(self._streams)

    def reset(self, stream_id: Hashable) -> None:
        """Forget a stream's history (e.g. a rig restarted its motion)."""
        self._streams.pop(stream_id, None)

    def emission(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Scaled emission of one sample for all models: e (J, K) with max 1, and its log-scale m (J,)."""
        J, K, _ = self._shape
        e, shift = np.empty((J, K)), np.empty(J)
        self._emission_into(x, e, shift)
        return e, shift

    def _emission_into(self, x: np.ndarray, e_out: np.ndarray, shift_out: np.ndarray) -> None:
        """Write e (J, K) and m (J,) of sample x straight into the stream's ring slots."""
        if getattr(x, "shape", None) != (self.n_features,):
            x = np.asarray(x, dtype=float)
            if x.shape != (self.n_features,):
                raise ValueError(f"sample must have shape ({self.n_features},), got {x.shape}")
        J, K, M = self._shape
        xc = np.subtract(x, self._center, out=self._linear)
        np.multiply(xc[:, None], xc, out=self._outer)
        log_c = self._quad @ self._features  # (J, K*M)
        shift = np.maximum.reduce(log_c, axis=1, out=shift_out)  # ufunc: skips the .max wrapper
        log_c -= shift[:, None]
        e = np.exp(log_c, out=log_c)
        if M == 1:
            e_out[...] = e
        elif M == 2:
            np.add(e[:, 0::2], e[:, 1::2], out=e_out)
        else:
            np.add.reduce(e.reshape(J, K, M), axis=2, out=e_out)

    def push(self, stream_id: Hashable, x: np.ndarray) -> np.ndarray:
        """Add one sample (n_features,) to a stream; return log P(window | λ_j), shape (n_models,)."""
        st = self._streams.get(stream_id)
        if st is None:
            st = self._streams[stream_id] = self._new_stream()
        n = self.window
        t = st.count
        p = t % n
        e = st.emis[p]
        self._emission_into(x, e, st.shift[p])
        st.count = t + 1
        # Extend every live window start by the new sample, then start a new one
        # in the expired row p.
        if t:
            st.rows = (st.rows @ self._transmat) * e[:, None, :]
        prior = self._prior if self._prior is not None else self._forward_prior(st)
        new_row = st.rows[:, p]
        np.multiply(prior, e, out=new_row)
        if self._prior is None:
            st.priors[p] = prior
            st.filtered = new_row / np.add.reduce(new_row, axis=1, keepdims=True)
        start = (t + 1 - n) % n if t + 1 >= n else 0
        total = st.rows[:, start] @ self._ones
        # Unfilled slots hold shift 0, so summing the whole ring is right during warm-up too.
        log_shift = np.add.reduce(st.shift, axis=0)
        if np.minimum.reduce(total) > _UNDERFLOW:
            np.log(total, out=total)
            total += log_shift
            return total
        return self._renormalised(st, start, t) + log_shift

    def window_prior(self, stream_id: Hashable) -> np.ndarray:
        """Start prior of the stream's current window, (n_models, n_states) (padded states 0)."""
        if self._prior is not None:
            return self._prior.copy()
        st = self._streams[stream_id]
        n = self.window
        start = (st.count - n) % n if st.count >= n else 0
        return st.priors[start].copy()

    # ------------------------------------------------------------- internals
    def _forward_prior(self, st: _StreamState) -> np.ndarray:
        """P(S_t | O_1..t−1): the running filter pushed through A (π at the stream's start)."""
        if st.filtered is None:
            return self._startprob
        return np.matmul(st.filtered[:, None, :], self._transmat)[:, 0]

    def _renormalised(self, st: _StreamState, start: int, t: int) -> np.ndarray:
        """The window's log-likelihood by a renormalised forward pass over the emission ring."""
        n = self.window
        length = min(t + 1, n)
        slots = [(start + i) % n for i in range(length)]
        prior = self._prior if self._prior is not None else st.priors[start]
        log_total = np.zeros(self.n_models)
        with np.errstate(divide="ignore", invalid="ignore"):
            a = prior * st.emis[slots[0]]
            for i, slot in enumerate(slots):
                if i:
                    a = np.matmul(a[:, None, :], self._transmat)[:, 0] * st.emis[slot]
                s = a.sum(axis=1)
                log_total += np.log(s)
                a = a / s[:, None]
        return log_total
