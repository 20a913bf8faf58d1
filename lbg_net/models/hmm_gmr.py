"""HMM-GMR (thesis eq. 19-22): reference position and velocity from a skill HMM.

Each state i of a single-Gaussian HMM holds a joint Gaussian over (θ, θ̇)
(eq. 19). The GMR weights are the normalised forward variable
h_i = α_{i,t} / Σ_k α_{k,t} (eq. 20), updated one sample at a time. With the
symbols of eq. 21-22 corrected (EQUATIONS.md):

    θ̂  = Σ_i h_i [μ_i^θ  + Σ_i^{θθ̇} (Σ_i^{θ̇})⁻¹ (θ̇ − μ_i^{θ̇})]
    θ̂̇ = Σ_i h_i [μ_i^{θ̇} + Σ_i^{θ̇θ} (Σ_i^θ)⁻¹ (θ − μ_i^θ)]

Which observation drives the forward variable (``weights``):

- ``"thesis"`` (default): eq. 20 as printed, α_{i,t} = (Σ_k α_{k,t−1} a_ki)
  N(θ_t; μ_i^θ, Σ_i^θ) — one forward variable on the marginal density of θ,
  shared by both outputs (Calinon's HMM-GMR [98], which the thesis cites: the
  forward variable runs on the regression's input, the position).
- ``"joint"``: one forward variable on the joint density N(θ, θ̇), shared by
  both outputs (the HMM's own forward variable for o_t = (θ, θ̇)).
- ``"input"``: each output has its own forward variable whose emissions are
  the marginal density of that output's *input* — N(θ̇) for θ̂, N(θ) for θ̂̇
  (so its θ̂̇ equals ``"thesis"``'s). This is GMR's own weighting with the HMM's
  temporal information added; with an uninformative transition matrix
  (A_ij = π_j) it reduces exactly to plain GMR (the ``gmr`` package's ``GMM.predict``).

A stream starts mid-motion, so the forward variable starts from the state
occupancy by default (``start_prior="occupancy"``, as the streaming scorer),
or from π (``"model"``). One object serves many streams (``stream_id``); it is
not thread-safe.

The filter is exact: each stream's belief is held as normalised log h, and the
prediction log Σ_k h_k a_ki is a log-sum-exp over each state's predecessors,
one ``np.logaddexp`` per diagonal of A that holds a transition (Bakis with
max_jump = 1: two; ergodic: 2K − 1, i.e. the dense (B, K, K) log-sum-exp).
So no belief mass is lost however small — an operator far from the
demonstrations (every density below 1e-300, beliefs with tails of e^-10000)
gets the same set-points as an exact log-space filter, and a state the
operator is approaching keeps its weight until the samples reach it. ``step``
is ``step_many`` for one stream: there is one code path. ``backend="numba"``
(default) runs it as a compiled loop over streams and states
(:func:`lbg_net.models.kernels.gmr_step`, the same arithmetic minus the NumPy call
overhead); ``"numpy"`` runs the array code, the reference. Both keep the same
per-stream state: the backend may be switched at any time.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence

import numpy as np

from lbg_net.models.gaussian import StackedGaussians, logsumexp
from lbg_net.models.backends import BACKENDS, Backend  # noqa: F401  (BACKENDS: the choices)
from lbg_net.models.hmm import GMMHMM

WEIGHTS = ("thesis", "joint", "input")


class HMMGMR(Backend):
    """Per-stream HMM-GMR on top of a fitted single-Gaussian GMMHMM.

    model : GMMHMM with n_mix == 1 over features that include θ and θ̇.
    theta_dims, theta_dot_dims : feature indices of θ and θ̇.
    weights : ``"thesis"``, ``"joint"`` or ``"input"`` (module doc).
    start_prior : ``"occupancy"`` or ``"model"``.
    backend : ``"numba"`` (compiled step) or ``"numpy"`` (the reference; module doc).
    """

    def __init__(
        self,
        model: GMMHMM,
        theta_dims: Sequence[int],
        theta_dot_dims: Sequence[int],
        weights: str = "thesis",
        start_prior: str = "occupancy",
        backend: str = "numba",
    ):
        if model.weights_.shape[1] != 1:
            raise ValueError(
                f"HMM-GMR needs one Gaussian per state (n_mix=1), got n_mix={model.weights_.shape[1]}"
            )
        if weights not in WEIGHTS:
            raise ValueError(f"weights must be one of {WEIGHTS}, got {weights!r}")
        if start_prior not in ("occupancy", "model"):
            raise ValueError(f"start_prior must be 'occupancy' or 'model', got {start_prior!r}")
        self.theta_dims = [int(i) for i in theta_dims]
        self.theta_dot_dims = [int(i) for i in theta_dot_dims]
        if (
            not self.theta_dims
            or not self.theta_dot_dims
            or set(self.theta_dims) & set(self.theta_dot_dims)
        ):
            raise ValueError("theta_dims and theta_dot_dims must be non-empty and disjoint")
        self.model = model
        self.weights = weights
        self.start_prior = start_prior
        self._build()
        self.backend = backend
        self._not_fresh = np.zeros(0, dtype=bool)  # the kernel's "no new stream" flags
        self._one = None   # step's buffers for one known stream (idx, u, fresh, θ̂, θ̂̇)
        # per-stream state in a pool: log h (up to a constant) of the stream in slot i is _log_h[i]
        self._slots: dict[Hashable, int] = {}
        self._free: list[int] = []
        self._log_h = np.zeros((0, self._n_rows, self._K))
        # the last batch's ids and slots: a batch repeated every cycle (a pool of streams, a
        # convergence check from 1000 starts) skips the per-id lookups; a reset forgets it
        self._last_batch: tuple[list, np.ndarray] | None = None

    def _build(self) -> None:
        m = self.model
        mu, cov = m.means_[:, 0], m.covars_[:, 0]
        p, v = np.array(self.theta_dims), np.array(self.theta_dot_dims)
        self._prior = m.start_occupancy() if self.start_prior == "occupancy" else m.startprob_
        with np.errstate(divide="ignore"):
            self._log_prior = np.log(self._prior)
            log_a = np.log(m.transmat_)
        K, dp, dv = mu.shape[0], len(p), len(v)
        # The diagonals of A that hold transitions, as (to, from, log a_ij along it):
        # log Σ_i h_i a_ij is then one logaddexp per diagonal over shifted slices.
        self._bands = []
        offsets = np.unique(np.subtract(*np.nonzero(m.transmat_.T)))  # j − i
        for offset in sorted(offsets, key=abs):  # the main diagonal first
            to = np.arange(max(0, offset), K + min(0, offset))
            self._bands.append((slice(to[0], to[-1] + 1), slice(to[0] - offset, to[-1] + 1 - offset),
                                log_a[to - offset, to]))
        self._K, self._dp, self._dv = K, dp, dv
        # Per-state regressions of each output on its input, stacked so one
        # matrix-vector product on [θ̇, θ] gives every state's (θ̂_i, θ̂̇_i).
        reg_pos = np.linalg.solve(cov[:, v][:, :, v], cov[:, v][:, :, p]).transpose(
            0, 2, 1
        )  # Σ^{θθ̇} (Σ^{θ̇})⁻¹
        reg_vel = np.linalg.solve(cov[:, p][:, :, p], cov[:, p][:, :, v]).transpose(
            0, 2, 1
        )  # Σ^{θ̇θ} (Σ^θ)⁻¹
        gain = np.zeros((K, dp + dv, dv + dp))
        gain[:, :dp, :dv] = reg_pos
        gain[:, dp:, dv:] = reg_vel
        self._gain = gain.reshape(K * (dp + dv), dv + dp)
        offset = np.concatenate(
            [
                mu[:, p] - np.einsum("kij,kj->ki", reg_pos, mu[:, v]),
                mu[:, v] - np.einsum("kij,kj->ki", reg_vel, mu[:, p]),
            ],
            axis=1,
        )
        # [gain | offset] acting on [θ̇, θ, 1]: the offset rides in the same product.
        self._gain = np.hstack([self._gain, offset.reshape(-1, 1)])
        # Emission log-densities of each filter row from the whitened residual
        # (u − centre − μ_k) U_k of its block of the input u = [θ̇, θ] (StackedGaussians;
        # accurate to rounding of ‖·‖² also 1000 σ out, where a quadratic form in u
        # would cancel large terms). Row 0 weights θ̂, row −1 θ̂̇.
        n_in = dv + dp
        self._center_in = np.concatenate([mu[:, v].mean(axis=0), mu[:, p].mean(axis=0)])
        mu_in = np.concatenate([mu[:, v], mu[:, p]], axis=1) - self._center_in
        order = np.concatenate([v, p])
        cov_in = cov[:, order][:, :, order]
        blocks = {
            "thesis": [slice(dv, n_in)],  # N(θ)
            "joint": [slice(0, n_in)],  # N(θ, θ̇)
            "input": [slice(0, dv), slice(dv, n_in)],  # N(θ̇) for θ̂, N(θ) for θ̂̇
        }[self.weights]
        self._n_rows = len(blocks)
        # every row's Gaussians side by side: y = (u − centre) P − offset, and the
        # Mahalanobis distances of all rows and states are (y ⊙ y) S, S summing each
        # Gaussian's columns (two products, no reduction over a short axis)
        parts = [(b, StackedGaussians.build(mu_in[:, b], cov_in[:, b, b], np.zeros(K))) for b in blocks]
        self._proj = np.zeros((n_in, sum(g.proj.shape[1] for _, g in parts)))
        self._sum = np.zeros((self._proj.shape[1], len(parts) * K))
        col = 0
        for r, (b, g) in enumerate(parts):
            width = g.proj.shape[1]
            self._proj[b, col : col + width] = g.proj
            self._sum[col : col + width, r * K : (r + 1) * K] = np.kron(np.eye(K), np.ones((g.n_dims, 1)))
            col += width
        self._offset = np.concatenate([g.offset for _, g in parts])
        self._log_const = np.concatenate([g.log_const for _, g in parts])

    def _compiled_args(self):
        """The compiled step and its model constants (importing the kernels compiles or loads them)."""
        from lbg_net.models.kernels import gmr_step

        K = self._K
        widths = np.rint(self._sum.sum(axis=0)).astype(np.intp)  # columns of Gaussian g = r K + k
        band_offset = np.array([to.start - frm.start for to, frm, _ in self._bands], dtype=np.intp)
        band_log_a = np.full((len(self._bands), K), -np.inf)
        for q, (to, _, log_a) in enumerate(self._bands):
            band_log_a[q, to] = log_a
        return gmr_step, (
            np.ascontiguousarray(self._center_in), np.ascontiguousarray(self._proj),
            np.ascontiguousarray(self._offset), np.ascontiguousarray(self._log_const),
            np.concatenate([[0], np.cumsum(widths)]).astype(np.intp), band_offset, band_log_a,
            np.ascontiguousarray(self._log_prior, dtype=float), np.ascontiguousarray(self._gain),
        )

    # ------------------------------------------------------------------ API
    @property
    def streams(self) -> list[Hashable]:
        return list(self._slots)

    def reset(self, stream_id: Hashable) -> None:
        i = self._slots.pop(stream_id, None)
        if i is not None:
            self._free.append(i)
            self._last_batch = None

    def weights_of(self, stream_id: Hashable) -> np.ndarray:
        """Current GMR weights h (n_rows, K): row 0 for θ̂, row 1 for θ̂̇ (one row unless "input")."""
        return np.exp(self.log_weights_of(stream_id))

    def log_weights_of(self, stream_id: Hashable) -> np.ndarray:
        """log h (n_rows, K), exact also where h underflows (−inf: impossible states)."""
        la = self._log_h[self._slots[stream_id]]
        return la - logsumexp(la, axis=-1)[:, None]

    def step(self, stream_id: Hashable, theta, theta_dot) -> tuple[np.ndarray, np.ndarray]:
        """Feed one observed (θ, θ̇), each (d,) or scalar; return (θ̂ (d,), θ̂̇ (d,))."""
        slot = self._slots.get(stream_id)
        if self._kernel is None or slot is None:   # the NumPy path, or a new stream
            theta_hat, theta_dot_hat = self.step_many((stream_id,), theta, theta_dot)
            return theta_hat[0], theta_dot_hat[0]
        # one known stream through the kernel: the same call as step_many's, on buffers kept
        # for it (the per-call array set-up was most of a step's time, not the kernel)
        one = self._one
        if one is None:
            u = np.ones((1, self._dv + self._dp + 1))
            one = self._one = (np.zeros(1, dtype=np.intp), u, u[0, :self._dv], u[0, self._dv:-1],
                               np.zeros(1, dtype=bool))
        idx, u, u_dot, u_theta, fresh = one
        idx[0] = slot
        try:
            u_dot[:], u_theta[:] = theta_dot, theta
        except ValueError:   # e.g. (1, d)
            u_dot[:], u_theta[:] = np.ravel(theta_dot), np.ravel(theta)
        theta_hat, theta_dot_hat = self._run_kernel(idx, u, fresh)
        return theta_hat[0], theta_dot_hat[0]

    def step_many(
        self, stream_ids: Sequence[Hashable], theta, theta_dot
    ) -> tuple[np.ndarray, np.ndarray]:
        """``step`` for several distinct streams at once (one sample each).

        theta (B, d_θ), theta_dot (B, d_θ̇) -> (θ̂ (B, d_θ), θ̂̇ (B, d_θ̇)), in one set of
        array operations: two products for the emission log-densities of every row and
        state, one logaddexp per band of A, one batched product for the outputs.
        """
        B, dp, dv = len(stream_ids), self._dp, self._dv
        if B > 1 and len(set(stream_ids)) != B:
            raise ValueError("step_many needs distinct streams")
        u = np.empty((B, dv + dp + 1))  # [θ̇, θ, 1] per stream
        u[:, -1] = 1.0
        try:
            u[:, :dv], u[:, dv:-1] = theta_dot, theta
        except ValueError:  # e.g. (B,) for d = 1
            u[:, :dv], u[:, dv:-1] = np.reshape(theta_dot, (B, dv)), np.reshape(theta, (B, dp))
        if self._kernel is not None:
            return self._step_compiled(stream_ids, u)
        y = (u[:, :-1] - self._center_in) @ self._proj
        y -= self._offset
        y *= y
        log_b = (self._log_const - 0.5 * (y @ self._sum)).reshape(B, self._n_rows, self._K)
        idx, fresh = self._slots_of(stream_ids)
        la = self._predict(self._log_h[idx], fresh)
        la += log_b
        top = np.maximum.reduce(la, axis=-1, keepdims=True)
        if not np.minimum.reduce(top, axis=None) > -np.inf:  # NaN rows stay NaN
            dead = (top == -np.inf)[..., 0]  # impossible from the belief: restart from the prior
            la[dead] = self._log_prior + log_b[dead]
            top[dead] = np.max(la[dead], axis=-1, keepdims=True)
        la -= top
        self._log_h[idx] = la  # log h up to a constant (its maximum is 0)
        h = np.exp(la)
        h /= np.add.reduce(h, axis=-1, keepdims=True)
        per_state = (u @ self._gain.T).reshape(B, self._K, dp + dv)
        out = h @ per_state  # (B, n_rows, dp + dv)
        return out[:, 0, :dp], out[:, -1, dp:]

    # ------------------------------------------------------------- internals
    def _step_compiled(self, stream_ids: Sequence[Hashable], u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``step_many`` from u = [θ̇, θ, 1] (B, ·) by the compiled kernel."""
        idx, fresh = self._slots_of(stream_ids)
        B = len(idx)
        if fresh is None:
            if len(self._not_fresh) < B:
                self._not_fresh = np.zeros(2 * B, dtype=bool)
            fresh = self._not_fresh[:B]
        return self._run_kernel(idx, u, fresh)

    def _run_kernel(self, idx: np.ndarray, u: np.ndarray, fresh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The compiled step of pool slots idx (B,) from u (B, ·), new streams ``fresh`` (B,)."""
        kernel, consts = self._kernel
        theta_hat, theta_dot_hat = np.empty((len(idx), self._dp)), np.empty((len(idx), self._dv))
        kernel(idx, u, fresh, *consts, self._log_h, theta_hat, theta_dot_hat)
        return theta_hat, theta_dot_hat

    def _slots_of(self, stream_ids: Sequence[Hashable]) -> tuple[np.ndarray, np.ndarray | None]:
        """Pool slots of the streams (allocated for new ones) and which are new (None: none)."""
        ids = stream_ids if type(stream_ids) is list else list(stream_ids)
        last = self._last_batch
        if last is not None and last[0] == ids:
            return last[1].copy(), None
        idx = np.empty(len(stream_ids), dtype=np.intp)
        fresh = None
        for b, s in enumerate(stream_ids):
            i = self._slots.get(s)
            if i is None:
                if not self._free:
                    used = self._log_h.shape[0]
                    self._log_h = np.concatenate([self._log_h, np.zeros((max(4, used),) + self._log_h.shape[1:])])
                    self._free.extend(range(self._log_h.shape[0] - 1, used - 1, -1))
                i = self._slots[s] = self._free.pop()
                if fresh is None:
                    fresh = np.zeros(len(stream_ids), dtype=bool)
                fresh[b] = True
            idx[b] = i
        if len(ids) > 1:
            self._last_batch = (list(ids), idx.copy())
        return idx, fresh

    def _predict(self, log_h: np.ndarray, fresh: np.ndarray | None) -> np.ndarray:
        """log Σ_i h_i a_ij for rows log_h (B, rows, K); the log prior for ``fresh`` streams.

        Exact: a log-sum-exp over each state's predecessors, one ``logaddexp`` per
        diagonal of A (nothing is exponentiated, so nothing underflows).
        """
        (to, frm, log_a), *rest = self._bands
        if to == slice(0, self._K):  # the main diagonal (sorted first)
            out = log_h + log_a
        else:
            out = np.full(log_h.shape, -np.inf)
            rest = self._bands
        for to, frm, log_a in rest:
            np.logaddexp(out[..., to], log_h[..., frm] + log_a, out=out[..., to])
        if fresh is not None:
            out[fresh] = self._log_prior
        return out

    def predict_sequence(
        self, theta: np.ndarray, theta_dot: np.ndarray, stream_id: Hashable = "_sequence"
    ) -> tuple[np.ndarray, np.ndarray]:
        """Run :meth:`step` along whole arrays (T, d); returns (θ̂ (T, d), θ̂̇ (T, d))."""
        self.reset(stream_id)
        theta = np.asarray(theta, dtype=float).reshape(len(theta), -1)
        theta_dot = np.asarray(theta_dot, dtype=float).reshape(len(theta_dot), -1)
        out = [self.step(stream_id, a, b) for a, b in zip(theta, theta_dot)]
        self.reset(stream_id)
        return np.array([o[0] for o in out]), np.array([o[1] for o in out])
