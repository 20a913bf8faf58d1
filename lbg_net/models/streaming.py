"""Streaming window scorer: log P(O_n | λ_j) for several HMMs at every sample (eq. 7, 23).

One :class:`StreamingScorer` serves many streams (rigs); each stream keeps its
last ``window`` forward rows. ``push`` returns, for every model, the
log-likelihood of the current window, exactly what a full forward pass over
the same window with the same start prior returns (up to float rounding);
``push_many`` does the same for many streams in one vectorised step, and ``push``
is ``push_many`` for one stream (one implementation, ``_push``). During warm-up
(fewer than ``window`` samples seen) the window is the samples seen so far.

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
per-sample sum over components. Per push, for all models (and, in
``push_many``, all streams) at once:

1. emission: one matrix-vector product gives every component's scaled
   log-density l − c_j = w·vec(z zᵀ), z = [x, 1] (the Gaussian expanded around a
   common centre; precision factors, log-determinants and c_j, model j's
   highest density peak, are folded into w at construction), so every factor
   e = exp(l − c_j) is <= 1;
2. forward rows: for each of the n window starts s still alive the scorer
   keeps the forward row f_s and a log correction a_s (a ring: the row of
   start t is slot t mod n). A new sample multiplies all n rows by A'·diag(e)
   in one batched (n × S)·(S × S) product and replaces the expired row with
   prior_t ⊙ e_t (a = 0);
3. log P(window) = log Σ f_start + a_start + L·c_j (L = window length).

When a row's sum falls below its limit (below; far from the training data
every e underflows), the step is redone with the emissions shifted by this
sample's best sub-state instead of the peak
(e' = exp(l − max l), a log-sum-exp shift: the largest factor is exactly 1),
and every row is renormalised to sum one, its log sum going into a_s. So
out-of-model windows stay on the same scaled path, just two products dearer.

Why this is exact: factors are <= 1, so nothing overflows; the only loss is
entries that underflow below ~1e-308 (absolute). What was lost can later
outgrow what was kept only by the factor the kept mass has shrunk since
(relative to the largest factor, 1). So each row carries a limit: its sum must
stay above ``_UNDERFLOW`` (1e-280) times everything its renormalisations have
divided it by since it started (renormalising magnifies old losses by the same
amount). While that holds, what was lost is < 1e-24 of what is kept, far below
rounding. A row that falls below its limit even with the shifted emissions —
the window is, along every path the row still holds, ~e^-645 less likely than
the model's best state sample by sample, e.g. jumps back across Bakis
structural zeros — is recomputed from the ring of raw samples by the exact
log-space recursion (log-sum-exp over each sub-state's predecessors; the same
as :meth:`exact_window_scores`) and its limit starts afresh. Those rows are
counted in ``log_space_steps``.
A scorer is not thread-safe; use one per thread.

Backends
--------
``backend="numba"`` (default) runs this step, the exact log-space recomputation
included, as one compiled loop over streams, models and ring places
(:func:`lbg_net.models.kernels.scorer_push`: the same arithmetic and branches,
minus ~40 NumPy calls per push; the redo with shifted emissions is decided per
stream instead of per batch); ``"numpy"`` runs the array code below, the
reference. Both go through ``_push`` and keep the same per-stream state, so the
backend may be switched at any time (``scorer.backend = "numpy"``).
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence

import numpy as np

from lbg_net.models.gaussian import (
    LOG_2PI,
    logsumexp,
    outer_features,
    precision_cholesky,
    quadratic_form_weights,
)
from lbg_net.models.backends import BACKENDS, Backend  # noqa: F401  (BACKENDS: the choices)
from lbg_net.models.hmm import GMMHMM

START_PRIORS = ("occupancy", "forward", "model")
_UNDERFLOW = 1e-280
# OpenBLAS hands large products to a second thread (here somewhere between 6e5 and
# 2.5e6 multiply-adds). At these sizes the hand-off costs more than it saves and,
# on a loaded 2-core machine, waits for the other core: a (1000 × 50)·(50 × 50)
# product (200 rigs' rows) took 1.7 ms, 26x a (250 × 50) one. Batched products are
# therefore cut into row blocks that stay on one thread.
_ONE_BLAS_THREAD = 200_000


def _matmul_in_row_blocks(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a (..., R, K) @ b (..., K, N), computed in row blocks small enough for one BLAS thread."""
    rows, inner = a.shape[-2:]
    block = max(1, _ONE_BLAS_THREAD // (inner * b.shape[-1]))
    if rows <= block:
        return np.matmul(a, b)
    out = np.empty(np.broadcast_shapes(a.shape[:-2], b.shape[:-2]) + (rows, b.shape[-1]))
    for r in range(0, rows, block):
        np.matmul(a[..., r : r + block, :], b, out=out[..., r : r + block, :])
    return out


class StreamingScorer(Backend):
    """Score the last ``window`` samples of each stream under several GMM-HMMs.

    models : HMMs sharing ``n_features``; they may differ in K and M.
    window : n, samples per window (thesis: 5 at 50 Hz).
    start_prior : ``"occupancy"``, ``"forward"`` or ``"model"`` (see module doc).
    occupancy_horizon : steps for the π Aᵗ average when a model has no ``occupancy_``.
    backend : ``"numba"`` (compiled step) or ``"numpy"`` (the reference; module doc).

    Per-stream state lives in pooled arrays (one slot per stream) so that
    ``push_many`` advances many streams with one set of array operations. All
    are rings over the last n samples (sample t in place t mod n): ``_rows``
    (J, slots, n, S) forward rows, ``_extra`` (J, slots, n) their log
    corrections and ``_limit`` their underflow limits (model-major, so the row update is one (slots·n, S)·(S, S)
    product per model); ``_samples`` (slots, n, D) and ``_priors`` (slots, n, J, S),
    the raw samples and start priors, for the exact recomputation and
    :meth:`window_prior`.
    """

    def __init__(
        self,
        models: Sequence[GMMHMM],
        window: int = 5,
        start_prior: str = "occupancy",
        occupancy_horizon: int = 100,
        backend: str = "numba",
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
        self.shifted_steps = 0  # pushes whose emissions were re-shifted (see module doc)
        self.log_space_steps = 0  # rows recomputed exactly in log space (see module doc)
        self._build(models, occupancy_horizon)
        self.backend = backend
        self._slots: dict[Hashable, int] = {}
        self._one = None   # push's buffers for one known stream (slot index, sample row)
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
        self._state_transmat, self._mix_weights = trans, weights  # its factors (compiled step)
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
        # (F, J·S): vec(z zᵀ) @ quad, z = [x − centre, 1], gives every sub-state's log N(x) − c_j
        quad = quadratic_form_weights(
            flat_means - self._center, covars.reshape(-1, D, D), log_w
        ).reshape(J, S, -1)
        # c_j: the highest density peak of model j, so every scaled density is <= 1.
        _, log_det = precision_cholesky(covars.reshape(-1, D, D))
        peak = np.where(real.reshape(-1), -0.5 * (D * LOG_2PI + log_det), -np.inf).reshape(J, S)
        self._peak = peak.max(axis=1)  # (J,)
        quad[:, :, -1] -= self._peak[:, None]
        self._quad = np.ascontiguousarray(quad.reshape(J * S, -1).T)  # (F, J·S)
        # log P(window) = log Σ f + a + L·c_j, per window length L: (n + 1, J)
        self._offsets = np.arange(self.window + 1)[:, None] * self._peak
        self._prior = {"occupancy": self._occupancy, "model": self._startprob, "forward": None}[
            self.start_prior
        ]

    def _compiled_args(self):
        """The compiled step and its model constants (importing the kernels compiles or loads them)."""
        from lbg_net.models.kernels import scorer_push

        # A' = a_ij w_jm' in its factors: the states' predecessors (P = the largest
        # in-degree of A; padding a = 0) and the mixture weights
        into = np.swapaxes(self._state_transmat, 1, 2)  # (J, to, from)
        n_pred = max(1, int((into > 0).sum(axis=2).max()))
        pred_index = np.ascontiguousarray(np.argsort(into <= 0, axis=2, kind="stable")[:, :, :n_pred])
        pred_a = np.ascontiguousarray(np.take_along_axis(into, pred_index, axis=2))
        # vec(z zᵀ) is symmetric: the quadratic form on its upper triangle, off-diagonal weights summed
        D1 = self.n_features + 1
        quad = self._quad.reshape(D1, D1, -1)
        upper = np.triu_indices(D1)
        quad_upper = quad[upper] + np.where((upper[0] != upper[1])[:, None], quad[upper[1], upper[0]], 0.0)
        prior = self._startprob if self._prior is None else self._prior
        with np.errstate(divide="ignore"):
            log_weights, pred_log_a = np.log(self._mix_weights), np.log(pred_a)
        return scorer_push, (
            self._center, np.ascontiguousarray(quad_upper), np.ascontiguousarray(prior), self._startprob,
            self._prior is None, np.ascontiguousarray(self._mix_weights), log_weights, pred_index, pred_a,
            pred_log_a, np.ascontiguousarray(self._offsets), _UNDERFLOW,
        )

    def _allocate(self, capacity: int) -> None:
        """Grow the pooled per-stream arrays to ``capacity`` slots (keeps existing streams)."""
        J, K, M = self._shape
        n, S, D = self.window, K * M, self.n_features
        used = 0 if not hasattr(self, "_count") else self._count.shape[0]
        for name, shape, slot_axis in (
            ("_rows", (J, capacity, n, S), 1),
            ("_extra", (J, capacity, n), 1),
            ("_limit", (J, capacity, n), 1),
            ("_samples", (capacity, n, D), 0),
            ("_priors", (capacity, n, J, S), 0),
            ("_count", (capacity,), 0),
            ("_dirty_until", (capacity,), 0),
        ):
            arr = np.zeros(shape, dtype=np.int64 if name in ("_count", "_dirty_until") else float)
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
            self._rows[:, i] = 0.0  # slots not yet started are never read
            self._extra[:, i] = 0.0
            self._limit[:, i] = _UNDERFLOW
            self._count[i] = 0
            self._dirty_until[i] = -1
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
        return logsumexp(self._log_densities(np.atleast_2d(x))[0].reshape(J, K, M), axis=2) + self._peak[:, None]

    def push(self, stream_id: Hashable, x: np.ndarray) -> np.ndarray:
        """Add one sample (n_features,) to a stream; return log P(window | λ_j), shape (n_models,)."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n_features,):
            raise ValueError(f"sample must have shape ({self.n_features},), got {x.shape}")
        slot = self._slots.get(stream_id)
        if self._kernel is None or slot is None:   # the NumPy path, or a new stream
            return self._push(np.array([self._slot(stream_id)]), x[None])[0]
        # one known stream through the kernel: _push_compiled's call, on buffers kept for it
        # (the per-call array set-up was a large part of a push's time)
        one = self._one
        if one is None:
            one = self._one = (np.zeros(1, dtype=np.intp), np.empty((1, self.n_features)))
        idx, X = one
        idx[0] = slot
        X[0] = x
        return self._push_compiled(idx, X)[0]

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
        return self._push(idx, X)

    def window_prior(self, stream_id: Hashable) -> np.ndarray:
        """Start prior over states of the stream's current window, (n_models, n_states) (padded states 0)."""
        J, K, M = self._shape
        return self._window_prior(self._slots[stream_id]).reshape(J, K, M).sum(axis=2)

    def exact_window_scores(self, stream_id: Hashable) -> np.ndarray:
        """The current window's log P by the exact log-space forward pass over its raw
        samples, (n_models,): the reference ``push`` agrees with up to rounding (slow)."""
        J, count = self.n_models, int(self._count[self._slots[stream_id]])
        per_model = np.full(J, 1, dtype=np.intp)
        la = self._exact_log_forward(
            per_model * self._slots[stream_id], np.arange(J),
            per_model * max(0, count - self.window), per_model * (count - 1),
        )
        return logsumexp(la, axis=1)

    # ------------------------------------------------------------- internals
    def _push(self, idx: np.ndarray, X: np.ndarray) -> np.ndarray:
        """One sample X[b] (B, D) for each distinct stream slot idx[b] (B,); (B, n_models).
        The one implementation of ``push`` and ``push_many``."""
        if self._kernel is not None:
            return self._push_compiled(idx, X)
        B, n = len(idx), self.window
        t = self._count[idx]
        self._count[idx] = t + 1
        place = t % n  # ring place of this sample (place − 1: the previous one)
        self._samples[idx, place] = X
        log_e = self._log_densities(X).transpose(1, 0, 2)  # (J, B, S)
        # contiguous slots (one stream, or the same rigs in the same order) are
        # advanced in place through a view; otherwise gathered and written back
        lo = int(idx[0])
        view = int(idx[-1]) == lo + B - 1 and (B == 1 or bool(np.all(np.diff(idx) == 1)))
        sel = slice(lo, lo + B) if view else idx
        rows, extra, limit = self._rows[:, sel], self._extra[:, sel], self._limit[:, sel]
        if self._prior is not None:
            prior, fresh = self._prior[:, None, :], None
        else:  # "forward": streams at their first sample start from π'
            prior, fresh = None, (t == 0)
        warm = bool(np.minimum.reduce(t) < n - 1)  # a window still shorter than n
        clean = bool(np.minimum.reduce(t - self._dirty_until[idx]) > 0)
        # ring places: one scalar when every stream is at the same place and, while a
        # window is short, the same sample (one stream, or rigs that started together:
        # basic indexing, views), else one per stream
        if B == 1 or (bool(np.all(place == place[0])) and (not warm or bool(np.all(t == t[0])))):
            streams, place, t0 = slice(None), int(place[0]), int(t[0])
            live = (slice(None), slice(None), slice(0, t0 + 1)) if warm else None
            first = (place + 1) % n if t0 >= n - 1 else 0  # the window's first row
            offset = self._offsets[min(n, t0 + 1)][:, None]  # (J, 1)
        else:
            streams = np.arange(B)
            live = (slice(None), np.arange(n)[None, :] <= t[:, None]) if warm else None
            first = np.where(t >= n - 1, (place + 1) % n, 0)
            offset = self._offsets[np.minimum(n, t + 1)].T  # (J, B)
        total, used, bad = self._advance(
            rows, extra, limit, log_e, prior, fresh, new=(slice(None), streams, place),
            prev=(slice(None), streams, place - 1), live=live, clean=clean,
        )
        if self._prior is None:
            self._priors[idx, place] = used.transpose(1, 0, 2)
        if not view:
            self._rows[:, idx], self._extra[:, idx], self._limit[:, idx] = rows, extra, limit
        if total is None:  # redone with shifted emissions (all rows now sum to one)
            self._dirty_until[idx] = t + n
            if bad is not None:
                self._rescue(idx, bad)
            out = self._extra[:, sel][:, streams, first] + offset  # (a new array, not a view)
        else:
            out = np.log(total[:, streams, first]) + offset
            if not clean:  # corrections are 0 unless a row was renormalised in the last n samples
                out += extra[:, streams, first]
        return out.T

    def _push_compiled(self, idx: np.ndarray, X: np.ndarray) -> np.ndarray:
        """``_push`` by the compiled kernel (the exact log-space recomputation included)."""
        kernel, consts = self._kernel
        if not (X.flags.c_contiguous and X.flags.writeable):
            X = np.array(X, order="C")
        out = np.empty((len(idx), self.n_models))
        shifted, exact = kernel(idx, X, *consts, self._rows, self._extra, self._limit, self._samples,
                                self._priors, self._count, self._dirty_until, out)
        self.shifted_steps += shifted
        self.log_space_steps += exact
        return out

    def _window_prior(self, slot: int) -> np.ndarray:
        if self._prior is not None:
            return self._prior
        n, count = self.window, int(self._count[slot])
        return self._priors[slot, (count - n) % n if count >= n else 0]

    def _advance(self, rows, extra, limit, log_e, prior, fresh, *, new, prev, live, clean):
        """One sample for rows (J, ..., n, S), corrections and limits (J, ..., n), in place.

        log_e (J, ..., S): log N(x) − c_j per sub-state (overwritten). prior: start
        prior of the new row, broadcastable to (J, ..., S); None = the forward
        prediction of the row at ``prev`` (the filter of the previous sample), with
        π' where ``fresh`` (...,) is true. ``new``/``prev`` index the (J, ..., S)
        rows of this and the previous sample; ``live`` selects the rows in use (None: all).
        ``clean``: no row was renormalised in the last n samples, so every correction
        is 0 and every limit ``_UNDERFLOW`` (nothing to reset or compare against).
        Returns (row sums (J, ..., n), or None if the step was redone with shifted
        emissions and every row now sums to one; the prior used; the mask (J, ..., n)
        of rows to recompute exactly, or None).
        """
        J, S = rows.shape[0], rows.shape[-1]
        # every row propagated by A': one (rows, S)·(S, S) product per model
        pred = _matmul_in_row_blocks(rows.reshape(J, -1, S), self._transmat).reshape(rows.shape)
        if prior is None:
            last = pred[prev]
            with np.errstate(invalid="ignore"):
                prior = last / np.add.reduce(last, axis=-1, keepdims=True)
            if fresh is not None and np.any(fresh):
                prior = np.where(fresh[None, :, None], self._startprob[:, None, :], prior)
        e = np.exp(log_e)
        np.multiply(pred, e[..., None, :], out=rows)
        rows[new] = prior * e
        total = np.add.reduce(rows, axis=-1)
        if clean:
            if np.minimum.reduce(total if live is None else total[live], axis=None) > _UNDERFLOW:
                return total, prior, None  # False on NaN too
        else:
            extra[new] = 0.0
            limit[new] = _UNDERFLOW
            above = total > limit
            if (above if live is None else above[live]).all():
                return total, prior, None
        # Far from the model: shift by this sample's best sub-state and renormalise.
        self.shifted_steps += 1
        shift = log_e.max(axis=-1)  # (J, ...) <= 0
        e = np.exp(np.subtract(log_e, shift[..., None], out=log_e), out=log_e)
        np.multiply(pred, e[..., None, :], out=rows)
        rows[new] = prior * e
        total = np.add.reduce(rows, axis=-1)
        bad = ~(total > limit)
        with np.errstate(divide="ignore", invalid="ignore"):
            rows /= total[..., None]
            extra += np.log(total)
            limit /= total  # renormalising magnifies what was lost before (see module doc)
        extra += shift[..., None]
        if live is not None:  # places of windows not yet started are never read
            in_use = np.zeros(bad.shape, dtype=bool)
            in_use[live] = True
            bad &= in_use
        return None, prior, (bad if np.any(bad) else None)

    def _rescue(self, slots: np.ndarray, bad: np.ndarray) -> None:
        """Recompute exactly, from the raw samples, the rows flagged in ``bad`` (J, B, n)
        of the streams in pool ``slots`` (B,) after their latest push (all in one pass)."""
        n = self.window
        j, b, k = np.nonzero(bad)
        slot = slots[b]
        t = self._count[slot] - 1  # each stream's latest sample
        start = t - (t - k) % n  # the sample each ring place's window starts at
        keep = start >= 0
        j, slot, k, t, start = j[keep], slot[keep], k[keep], t[keep], start[keep]
        if not len(j):
            return
        self.log_space_steps += len(j)
        la = self._exact_log_forward(slot, j, start, t)  # (R, S), log α
        with np.errstate(divide="ignore", invalid="ignore"):
            top = la.max(axis=1)
            finite = np.isfinite(top)
            rel = np.exp(la - np.where(finite, top, 0.0)[:, None])
            total = rel.sum(axis=1)
            self._rows[j, slot, k] = np.where(finite[:, None], rel / total[:, None], 0.0)
            log_p = np.where(finite, top + np.log(total), top)
            self._extra[j, slot, k] = log_p - (t - start + 1) * self._peak[j]
            self._limit[j, slot, k] = _UNDERFLOW

    def _exact_log_forward(self, slot, j, start, t) -> np.ndarray:
        """log α at sample t of window rows that start at sample ``start``, for model ``j``
        of the stream in pool ``slot`` (all (R,), samples still in the ring); (R, S).

        The log-space forward recursion with an exact log-sum-exp over each
        sub-state's predecessors: nothing is lost however far apart the terms are.
        All rows advance together, aligned on their latest sample.
        """
        n, R, D = self.window, len(j), self.n_features
        ages = np.arange(int((t - start).max()), -1, -1)  # oldest first
        u = t[:, None] - ages  # (R, A) sample index of each step
        samples = self._samples[slot[:, None], u % n]  # (R, A, D); before a start: unused
        log_b = self._log_densities(samples.reshape(-1, D)).reshape(R, len(ages), self.n_models, -1)
        rows = np.arange(R)
        log_b = log_b[rows, :, j] + self._peak[j][:, None, None]  # (R, A, S) log N(x)
        prior = self._prior[j] if self._prior is not None else self._priors[slot, start % n, j]
        pred_index, pred_log_a = self._pred_index[j], self._pred_log_a[j]  # (R, S, P)
        la = np.full((R, log_b.shape[-1]), -np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            for step in range(len(ages)):
                if step:
                    terms = la[rows[:, None, None], pred_index] + pred_log_a  # (R, S, P)
                    top = terms.max(axis=2)
                    safe = np.where(np.isfinite(top), top, 0.0)
                    la = np.log(np.exp(terms - safe[..., None]).sum(axis=2)) + safe
                la += log_b[:, step]
                begin = u[:, step] == start
                if np.any(begin):
                    la[begin] = np.log(prior[begin]) + log_b[begin, step]
        return la

    def _log_densities(self, X: np.ndarray) -> np.ndarray:
        """log N(x) − c_j for every sub-state, (T, J, S)."""
        T, D = X.shape
        z = np.ones((T, D + 1))
        np.subtract(X, self._center, out=z[:, :D])
        return _matmul_in_row_blocks(outer_features(z), self._quad).reshape(T, self.n_models, -1)
