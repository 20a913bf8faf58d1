"""Streaming window scorer: log P(O_n | λ_j) for several HMMs at every sample (eq. 7, 23).

One :class:`StreamingScorer` serves many streams (rigs); each stream keeps its
last ``window`` forward rows. ``push`` returns, for every model, the
log-likelihood of the current window, exactly what a full forward pass over
the same window with the same start prior returns (up to float rounding);
``push_many`` does the same for many streams in one vectorised step. During
warm-up (fewer than ``window`` samples seen) the window is the samples seen so far.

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

1. emission: one matrix-vector product gives every component's log-density
   l = w·[vec(xxᵀ), x, 1] (the Gaussian expanded around a common centre;
   precision factors and log-determinants are folded into w at construction);
   then e = exp(l − m_t) with m_t = max l, model j's best sub-state at this
   sample — so the largest factor is exactly 1, however far the sample lies
   from the training data (a log-sum-exp shift of the emission probabilities);
2. forward rows: for each of the n window starts s still alive the scorer
   keeps the *normalised* forward row f̂_s (sums to one) and its log scale
   a_s = log Σ of the unnormalised row. A new sample multiplies all n rows by
   A'·diag(e) in one batched (n × S)·(S × S) product, renormalises each row
   and adds log(row sum) + m_t to its scale; the expired row is dropped and
   the new start becomes f̂_t ∝ prior_t ⊙ e_t (rows are kept oldest first);
3. log P(window) = a of the oldest live row.

Why this is exact: every row enters a step summing to one and the factors are
<= 1, so nothing overflows; the only loss is entries that underflow below
~1e-308 of their row. As long as each row's new sum stays above ``_UNDERFLOW``
(1e-280) those losses are < 1e-28 relative to the row and the result is exact
to float rounding. Only a step where a row's sum falls below that — the sample
is ~e^-645 less likely in every state the row can reach than in the model's
best state, e.g. a jump across Bakis structural zeros — is redone in log
space (log of the propagated row plus l, shifted by its own maximum), which
is the same recursion as the exact log-space pass :meth:`exact_window_scores`.
That rescue is counted in ``log_space_steps``. A scorer is not thread-safe;
use one per thread.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence

import numpy as np

from lbg_net.models.gaussian import logsumexp, quadratic_form_weights
from lbg_net.models.hmm import GMMHMM

START_PRIORS = ("occupancy", "forward", "model")
_UNDERFLOW = 1e-280


class StreamingScorer:
    """Score the last ``window`` samples of each stream under several GMM-HMMs.

    models : HMMs sharing ``n_features``; they may differ in K and M.
    window : n, samples per window (thesis: 5 at 50 Hz).
    start_prior : ``"occupancy"``, ``"forward"`` or ``"model"`` (see module doc).
    occupancy_horizon : steps for the π Aᵗ average when a model has no ``occupancy_``.

    Per-stream state lives in pooled arrays (one slot per stream) so that
    ``push_many`` advances many streams with one set of array operations:
    ``_rows`` (J, slots, n, S) normalised forward rows, oldest window start first,
    and ``_scale`` (J, slots, n) their log scales (model-major, so the row update
    is one (slots·n, S)·(S, S) product per model); ``_samples`` (slots, n, D) and
    ``_priors`` (slots, n, J, S) are rings (sample t in slot t mod n) of the raw
    samples and start priors, for the exact recomputation and :meth:`window_prior`.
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
        self.log_space_steps = 0  # rows recomputed exactly in log space (see module doc)
        self._build(models, occupancy_horizon)
        self._slots: dict[Hashable, int] = {}
        self._free: list[int] = []
        self._allocate(4)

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
        # Predecessors of every sub-state (P = the largest in-degree; padding has
        # log a = −inf), for the exact log-space recursion: Bakis matrices are
        # sparse, so this is far cheaper than a dense (S, S) log-sum-exp.
        into = np.swapaxes(self._transmat, 1, 2)  # (J, to, from)
        n_pred = max(1, int((into > 0).sum(axis=2).max()))
        self._pred_index = np.argsort(into <= 0, axis=2, kind="stable")[:, :, :n_pred]
        with np.errstate(divide="ignore"):
            self._pred_log_a = np.log(np.take_along_axis(into, self._pred_index, axis=2))
        flat_means = means.reshape(-1, D)
        self._center = flat_means[real.reshape(-1)].mean(axis=0)
        log_w = np.where(real, 0.0, -np.inf).reshape(-1)
        # (F, J·S): [vec(xxᵀ), x, 1] @ quad gives every sub-state's log N(x)
        quad = quadratic_form_weights(flat_means - self._center, covars.reshape(-1, D, D), log_w)
        self._quad = np.ascontiguousarray(quad.T)
        self._prior = {"occupancy": self._occupancy, "model": self._startprob, "forward": None}[
            self.start_prior
        ]
        self._features = np.zeros(D * D + D + 1)
        self._features[-1] = 1.0
        self._outer = self._features[: D * D].reshape(D, D)
        self._linear = self._features[D * D : D * D + D]
        # Rows of a fresh stream: any finite normalised rows; they are dropped
        # before a window reads them (during warm-up only the live rows are read).
        start_rows = self._startprob if self._prior is None else self._prior
        self._fresh_row = start_rows / start_rows.sum(axis=1, keepdims=True)

    def _allocate(self, capacity: int) -> None:
        """Grow the pooled per-stream arrays to ``capacity`` slots (keeps existing streams)."""
        J, K, M = self._shape
        n, S, D = self.window, K * M, self.n_features
        used = 0 if not hasattr(self, "_count") else self._count.shape[0]
        for name, shape, slot_axis in (
            ("_rows", (J, capacity, n, S), 1),
            ("_scale", (J, capacity, n), 1),
            ("_samples", (capacity, n, D), 0),
            ("_priors", (capacity, n, J, S), 0),
            ("_count", (capacity,), 0),
        ):
            arr = np.zeros(shape, dtype=np.int64 if name == "_count" else float)
            if used:
                keep = (slice(None),) * slot_axis + (slice(0, used),)
                arr[keep] = getattr(self, name)
            setattr(self, name, arr)
        self._free.extend(range(capacity - 1, used - 1, -1))

    def _slot(self, stream_id: Hashable) -> int:
        i = self._slots.get(stream_id)
        if i is None:
            if not self._free:
                self._allocate(2 * self._count.shape[0])
            i = self._slots[stream_id] = self._free.pop()
            self._rows[:, i] = self._fresh_row[:, None, :]
            self._scale[:, i] = 0.0
            self._count[i] = 0
        return i

    # ------------------------------------------------------------------ API
    @property
    def streams(self) -> list[Hashable]:
        return list(self._slots)

    def reset(self, stream_id: Hashable) -> None:
        """Forget a stream's history (e.g. a rig restarted its motion)."""
        i = self._slots.pop(stream_id, None)
        if i is not None:
            self._free.append(i)

    def log_emission(self, x: np.ndarray) -> np.ndarray:
        """log b_k(x) of one sample for every model and state, (n_models, n_states)."""
        J, K, M = self._shape
        return logsumexp(self._log_densities(np.atleast_2d(x))[0].reshape(J, K, M), axis=2)

    def push(self, stream_id: Hashable, x: np.ndarray) -> np.ndarray:
        """Add one sample (n_features,) to a stream; return log P(window | λ_j), shape (n_models,)."""
        if getattr(x, "shape", None) != (self.n_features,):
            x = np.asarray(x, dtype=float)
            if x.shape != (self.n_features,):
                raise ValueError(f"sample must have shape ({self.n_features},), got {x.shape}")
        i = self._slot(stream_id)
        n = self.window
        t = int(self._count[i])
        self._count[i] = t + 1
        self._samples[i, t % n] = x
        # log N(x) of every sub-state of every model: one product
        xc = np.subtract(x, self._center, out=self._linear)
        np.multiply(xc[:, None], xc, out=self._outer)
        log_e = (self._features @ self._quad).reshape(self.n_models, -1)  # (J, S)
        if self._prior is not None:
            prior = self._prior
        else:  # "forward": π' first, then the prediction of the newest row (the last filter)
            prior = self._startprob if t == 0 else None
        used, bad = self._advance(self._rows[:, i], self._scale[:, i], log_e, prior)
        if self._prior is None:
            self._priors[i, t % n] = used
        if bad is not None:
            self._rescue(np.array([i]), bad[:, None])
        return self._scale[:, i, max(0, n - 1 - t)].copy()

    def push_many(self, stream_ids: Sequence[Hashable], X: np.ndarray) -> np.ndarray:
        """``push`` for several distinct streams at once: X (B, n_features) -> (B, n_models).

        Equal to pushing each row of X to its stream in turn (up to rounding); all B
        streams advance in one set of array operations.
        """
        X = np.asarray(X, dtype=float)
        B = len(stream_ids)
        if X.shape != (B, self.n_features):
            raise ValueError(f"samples must have shape ({B}, {self.n_features}), got {X.shape}")
        idx = np.fromiter((self._slot(s) for s in stream_ids), dtype=np.intp, count=B)
        if np.unique(idx).size != B:
            raise ValueError("push_many needs distinct streams")
        n, D = self.window, self.n_features
        t = self._count[idx]
        self._count[idx] = t + 1
        self._samples[idx, t % n] = X
        Xc = X - self._center
        feats = np.empty((B, D * D + D + 1))
        feats[:, : D * D] = (Xc[:, :, None] * Xc[:, None, :]).reshape(B, D * D)
        feats[:, D * D : -1] = Xc
        feats[:, -1] = 1.0
        log_e = (feats @ self._quad).reshape(B, self.n_models, -1).transpose(1, 0, 2)  # (J, B, S)
        # contiguous slots (the usual case: the same rigs in the same order) are
        # advanced in place through a view; otherwise gathered and written back
        lo = int(idx[0])
        view = int(idx[-1]) == lo + B - 1 and bool(np.all(np.diff(idx) == 1))
        sel = slice(lo, lo + B) if view else idx
        rows, scale = self._rows[:, sel], self._scale[:, sel]
        if self._prior is not None:
            prior = self._prior[:, None, :]
        elif np.all(t > 0):
            prior = None
        else:  # "forward", some streams at their first sample: those start from π'
            last = np.matmul(rows[:, :, -1, :], self._transmat)  # (J, B, S)
            prior = np.where((t == 0)[None, :, None], self._startprob[:, None, :], last)
        used, bad = self._advance(rows, scale, log_e, prior)
        if self._prior is None:
            self._priors[idx, t % n] = used.transpose(1, 0, 2)
        if not view:
            self._rows[:, idx], self._scale[:, idx] = rows, scale
        if bad is not None:
            self._rescue(idx, bad)
        return self._scale[:, idx, np.maximum(0, n - 1 - t)].T

    def window_prior(self, stream_id: Hashable) -> np.ndarray:
        """Start prior over states of the stream's current window, (n_models, n_states) (padded states 0)."""
        J, K, M = self._shape
        return self._window_prior(self._slots[stream_id]).reshape(J, K, M).sum(axis=2)

    def exact_window_scores(self, stream_id: Hashable) -> np.ndarray:
        """The current window's log P by the exact log-space forward pass over its raw
        samples, (n_models,): the reference ``push`` agrees with up to rounding (slow)."""
        i = self._slots[stream_id]
        start = np.array([max(0, int(self._count[i]) - self.window)])
        return np.array(
            [logsumexp(self._exact_log_forward(i, j, start)[0], axis=0) for j in range(self.n_models)]
        )

    # ------------------------------------------------------------- internals
    def _window_prior(self, slot: int) -> np.ndarray:
        if self._prior is not None:
            return self._prior
        n, count = self.window, int(self._count[slot])
        return self._priors[slot, (count - n) % n if count >= n else 0]

    def _advance(
        self, rows: np.ndarray, scale: np.ndarray, log_e: np.ndarray, prior: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """One sample for rows (J, ..., n, S) and scales (J, ..., n), in place.

        log_e (J, ..., S): log N(x) per sub-state. prior: start prior of the new row,
        broadcastable to (J, ..., S); None = the forward prediction of the newest row
        (the filter of the previous sample). Returns (the prior used, the mask
        (J, ..., n) of rows whose sum underflowed — to be recomputed exactly — or None).
        """
        J, S = rows.shape[0], rows.shape[-1]
        shift = log_e.max(axis=-1)  # (J, ...): the best sub-state's log-density
        e = np.exp(log_e - shift[..., None])  # largest factor exactly 1
        # every row propagated by A': one (rows, S)·(S, S) product per model
        pred = np.matmul(rows.reshape(J, -1, S), self._transmat).reshape(rows.shape)
        if prior is None:
            prior = pred[..., -1, :].copy()
        # oldest first: drop row 0 (its window expired), extend rows 1..n-1, start a new row
        np.multiply(pred[..., 1:, :], e[..., None, :], out=rows[..., :-1, :])
        np.multiply(prior, e, out=rows[..., -1, :])
        total = np.add.reduce(rows, axis=-1)  # (J, ..., n) row sums, <= 1
        bad = None
        if np.minimum.reduce(total, axis=None) > _UNDERFLOW:  # False on NaN too
            rows /= total[..., None]
            np.log(total, out=total)
        else:
            bad = ~(total > _UNDERFLOW)
            with np.errstate(divide="ignore", invalid="ignore"):
                rows /= total[..., None]
                np.log(total, out=total)
        total += shift[..., None]
        scale[..., :-1] = scale[..., 1:]
        scale[..., -1] = 0.0
        scale += total
        return prior, bad

    def _rescue(self, slots: np.ndarray, bad: np.ndarray) -> None:
        """Recompute exactly, from the raw samples, the rows flagged in ``bad`` (J, B, n)
        of the streams in pool ``slots`` (B,) after their latest push."""
        n = self.window
        for j, b in {(int(j), int(b)) for j, b, _ in np.argwhere(bad)}:
            slot = int(slots[b])
            ks = np.flatnonzero(bad[j, b])
            starts = int(self._count[slot]) - n + ks  # sample index each row's window starts at
            live = starts >= 0  # rows before the stream's first sample are never read
            self._rows[j, slot, ks[~live]] = self._fresh_row[j]
            self._scale[j, slot, ks[~live]] = 0.0
            if not np.any(live):
                continue
            ks = ks[live]
            self.log_space_steps += len(ks)
            la = self._exact_log_forward(slot, j, starts[live])  # (R, S)
            with np.errstate(divide="ignore", invalid="ignore"):
                top = la.max(axis=1)
                finite = np.isfinite(top)
                rel = np.exp(la - np.where(finite, top, 0.0)[:, None])
                total = rel.sum(axis=1)
                self._rows[j, slot, ks] = np.where(finite[:, None], rel / total[:, None], 0.0)
                self._scale[j, slot, ks] = np.where(finite, top + np.log(total), top)

    def _exact_log_forward(self, slot: int, j: int, starts: np.ndarray) -> np.ndarray:
        """log α over model j's sub-states at the stream's latest sample, for windows that
        start at sample indices ``starts`` (R,) (all still in the ring); (R, S).

        The log-space forward recursion with an exact log-sum-exp over each
        sub-state's predecessors: nothing is lost however far apart the terms are.
        """
        n, count = self.window, int(self._count[slot])
        first = int(starts.min())
        log_b = self._log_densities(self._samples[slot, [u % n for u in range(first, count)]])
        la = np.full((len(starts), log_b.shape[-1]), -np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            for step, u in enumerate(range(first, count)):
                if step:
                    terms = la[:, self._pred_index[j]] + self._pred_log_a[j]  # (R, S, P)
                    top = terms.max(axis=2)
                    safe = np.where(np.isfinite(top), top, 0.0)
                    la = np.log(np.exp(terms - safe[..., None]).sum(axis=2)) + safe
                la += log_b[step, j]
                begin = starts == u
                if np.any(begin):
                    prior = self._prior if self._prior is not None else self._priors[slot, u % n]
                    la[begin] = np.log(prior[j]) + log_b[step, j]
        return la

    def _log_densities(self, X: np.ndarray) -> np.ndarray:
        """log N(x) for every sub-state, (T, J, S)."""
        Xc = X - self._center
        T, D = Xc.shape
        feats = np.concatenate(
            [(Xc[:, :, None] * Xc[:, None, :]).reshape(T, D * D), Xc, np.ones((T, 1))], axis=1
        )
        return (feats @ self._quad).reshape(T, self.n_models, -1)
