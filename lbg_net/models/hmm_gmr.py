"""HMM-GMR (thesis eq. 19-22): reference position and velocity from a skill HMM.

Each state i of a single-Gaussian HMM holds a joint Gaussian over (θ, θ̇)
(eq. 19). The GMR weights are the normalised forward variable
h_i = α_{i,t} / Σ_k α_{k,t} (eq. 20), updated one sample at a time. With the
symbols of eq. 21-22 corrected (EQUATIONS.md):

    θ̂  = Σ_i h_i [μ_i^θ  + Σ_i^{θθ̇} (Σ_i^{θ̇})⁻¹ (θ̇ − μ_i^{θ̇})]
    θ̂̇ = Σ_i h_i [μ_i^{θ̇} + Σ_i^{θ̇θ} (Σ_i^θ)⁻¹ (θ − μ_i^θ)]

Which observation drives the forward variable (``weights``):

- ``"joint"`` (default): one forward variable on the joint density
  N(θ, θ̇) — the HMM's own forward variable for o_t = (θ, θ̇), as eq. 20
  writes h_i(o_t) — shared by both outputs. On time-warped demonstrations
  this tracks the phase far better than ``"input"``.
- ``"input"``: each output has its own forward variable whose
  emissions are the marginal density of that output's *input* — N(θ̇) for θ̂,
  N(θ) for θ̂̇. This is GMR's own weighting with the HMM's temporal
  information added; with an uninformative transition matrix (A_ij = π_j) it
  reduces exactly to plain GMR (the ``gmr`` package's ``GMM.predict``).

A stream starts mid-motion, so the forward variable starts from the state
occupancy by default (``start_prior="occupancy"``, as the streaming scorer),
or from π (``"model"``). One object serves many streams (``stream_id``);
it reuses scratch buffers, so it is not thread-safe.

``step_many`` advances many streams (one sample each) in one set of array
operations, equal to ``step`` on each stream in turn up to rounding. The
filter (both paths) shifts each row's log emissions by their maximum before exponentiating
and renormalises (the ratio h_i is unchanged by the shift), so an operator far
from the demonstrations — every density below 1e-300 — costs nothing extra;
only rows whose belief puts (almost) no mass where the sample is likely (sum
after the shift < 1e-280, e.g. a far jump on a Bakis chain) are redone in log
space, all such rows of a call in one vectorised pass (``log_space_rows``).
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence

import numpy as np

from lbg_net.models.gaussian import LOG_2PI, logsumexp, quadratic_form_weights
from lbg_net.models.hmm import GMMHMM

WEIGHTS = ("joint", "input")


class HMMGMR:
    """Per-stream HMM-GMR on top of a fitted single-Gaussian GMMHMM.

    model : GMMHMM with n_mix == 1 over features that include θ and θ̇.
    theta_dims, theta_dot_dims : feature indices of θ and θ̇ (same length).
    """

    def __init__(
        self,
        model: GMMHMM,
        theta_dims: Sequence[int],
        theta_dot_dims: Sequence[int],
        weights: str = "joint",
        start_prior: str = "occupancy",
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
        self._alpha: dict[Hashable, np.ndarray] = {}
        self.log_space_rows = 0  # filter rows redone in log space (see module doc)

    def _build(self) -> None:
        m = self.model
        mu, cov = m.means_[:, 0], m.covars_[:, 0]
        p, v = np.array(self.theta_dims), np.array(self.theta_dot_dims)
        self._transmat = m.transmat_
        self._prior = m.start_occupancy() if self.start_prior == "occupancy" else m.startprob_
        K, dp, dv = mu.shape[0], len(p), len(v)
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
        self._inputs = np.ones(dv + dp + 1)  # [θ̇, θ, 1]
        # Emission log-densities as quadratic forms in the centred input
        # u = [θ̇, θ] − centre: one product with [vec(uuᵀ), u, 1] gives every
        # row's log-densities (cross terms between θ and θ̇ get zero weight in
        # "input" mode).
        n_in = dv + dp
        self._center_in = np.concatenate([mu[:, v].mean(axis=0), mu[:, p].mean(axis=0)])
        mu_in = np.concatenate([mu[:, v], mu[:, p]], axis=1) - self._center_in
        order = np.concatenate([v, p])
        cov_in = cov[:, order][:, :, order]
        blocks = (
            [np.arange(dv), np.arange(dv, n_in)] if self.weights == "input" else [np.arange(n_in)]
        )
        self._n_rows = len(blocks)
        self._quad = np.zeros((len(blocks), K, n_in * n_in + n_in + 1))
        for row, idx in enumerate(blocks):
            q = quadratic_form_weights(mu_in[:, idx], cov_in[:, idx][:, :, idx], np.zeros(K))
            d = len(idx)
            quad = self._quad[row, :, : n_in * n_in].reshape(K, n_in, n_in)
            quad[:, idx[:, None], idx[None, :]] = q[:, : d * d].reshape(K, d, d)
            self._quad[row][:, n_in * n_in + idx] = q[:, d * d : d * d + d]
            # log N − c_row, c_row = the row's highest density peak: densities stay <= 1
            peak = np.max(-0.5 * (d * LOG_2PI + np.linalg.slogdet(cov_in[:, idx][:, :, idx])[1]))
            self._quad[row, :, -1] = q[:, -1] - peak
        self._quad = self._quad.reshape(len(blocks) * K, -1)
        self._features = np.zeros(n_in * n_in + n_in + 1)
        self._features[-1] = 1.0
        self._outer = self._features[: n_in * n_in].reshape(n_in, n_in)
        self._linear = self._features[n_in * n_in : -1]

    # ------------------------------------------------------------------ API
    def reset(self, stream_id: Hashable) -> None:
        self._alpha.pop(stream_id, None)

    def weights_of(self, stream_id: Hashable) -> np.ndarray:
        """Current GMR weights h (n_rows, K): row 0 for θ̂, row 1 for θ̂̇ (one row in joint mode)."""
        return self._alpha[stream_id].copy()

    def step(self, stream_id: Hashable, theta, theta_dot) -> tuple[np.ndarray, np.ndarray]:
        """Feed one observed (θ, θ̇), each (d,) or scalar; return (θ̂ (d,), θ̂̇ (d,))."""
        u = self._inputs
        u[: self._dv] = theta_dot
        u[self._dv : -1] = theta
        c = np.subtract(u[:-1], self._center_in, out=self._linear)
        np.multiply(c[:, None], c, out=self._outer)
        log_b = (self._quad @ self._features).reshape(self._n_rows, self._K)
        alpha = self._alpha.get(stream_id)
        pred = np.broadcast_to(self._prior, log_b.shape) if alpha is None else alpha @ self._transmat
        a = self._filter(pred, log_b)
        self._alpha[stream_id] = a
        per_state = (self._gain @ u).reshape(self._K, -1)  # (K, dp + dv)
        out = a @ per_state
        return out[0, : self._dp], out[-1, self._dp : self._dp + self._dv]

    def step_many(
        self, stream_ids: Sequence[Hashable], theta, theta_dot
    ) -> tuple[np.ndarray, np.ndarray]:
        """``step`` for several distinct streams at once.

        theta (B, d_θ), theta_dot (B, d_θ̇) -> (θ̂ (B, d_θ), θ̂̇ (B, d_θ̇)); equal to
        calling ``step`` on each stream in turn (up to rounding).
        """
        B, dp, dv = len(stream_ids), self._dp, self._dv
        theta = np.asarray(theta, dtype=float).reshape(B, dp)
        theta_dot = np.asarray(theta_dot, dtype=float).reshape(B, dv)
        if len(set(stream_ids)) != B:
            raise ValueError("step_many needs distinct streams")
        n_in = dv + dp
        u = np.empty((B, n_in + 1))  # [θ̇, θ, 1] per stream
        u[:, :dv], u[:, dv:-1], u[:, -1] = theta_dot, theta, 1.0
        c = u[:, :-1] - self._center_in
        feats = np.empty((B, self._quad.shape[1]))
        feats[:, : n_in * n_in] = (c[:, :, None] * c[:, None, :]).reshape(B, -1)
        feats[:, n_in * n_in : -1] = c
        feats[:, -1] = 1.0
        log_b = (feats @ self._quad.T).reshape(B, self._n_rows, self._K)
        # predicted belief: α_{t-1} A for running streams, the prior for new ones
        pred = np.empty_like(log_b)
        old = [b for b, s in enumerate(stream_ids) if s in self._alpha]
        if old:
            prev = np.stack([self._alpha[stream_ids[b]] for b in old])
            pred[old] = prev @ self._transmat
        if len(old) < B:
            new = np.setdiff1d(np.arange(B), old) if old else slice(None)
            pred[new] = self._prior
        a = self._filter(pred, log_b)
        for b, s in enumerate(stream_ids):
            self._alpha[s] = a[b]
        per_state = (u @ self._gain.T).reshape(B, self._K, dp + dv)
        out = a @ per_state  # (B, n_rows, dp + dv)
        return out[:, 0, :dp], out[:, -1, dp:]

    def _filter(self, pred: np.ndarray, log_b: np.ndarray) -> np.ndarray:
        """Normalised forward rows h ∝ pred · b from pred, log_b (..., K).

        A row whose plain product sums to > 1e-20 loses only terms < 1e-288 of its
        total (the limit of a normalised double belief anyway). Other rows are redone
        with the emissions shifted by the row's largest log density: the ratio is
        unchanged, and no term underflows unless it is ~1e-308 below the row's best.
        (Before, only rows summing to < 1e-280 were redone: a far-out sample, every
        density ~1e-200, zeroed states still holding 1e-150 of the belief, which then
        decided later steps: set-points off by up to 18 on the chapter-4 models.)
        Mass below ~1e-308 of the total is lost either way (see docs/models.md).
        """
        # ufunc reduces, not methods: this runs once per sample on the per-rig path
        a = np.exp(log_b)
        a *= pred
        total = np.add.reduce(a, axis=-1, keepdims=True)
        if np.minimum.reduce(total, axis=None) > 1e-20:  # False for NaN too
            a /= total
            return a
        low = ~(total[..., 0] > 1e-20)
        lb, pr = log_b[low], pred[low]
        shifted = pr * np.exp(lb - lb.max(axis=-1, keepdims=True))
        shifted_total = shifted.sum(axis=-1, keepdims=True)
        bad = ~(shifted_total[:, 0] > 1e-280)  # no mass where the sample is likely; NaN
        if np.any(bad):
            shifted_total[bad] = 1.0
            self.log_space_rows += int(bad.sum())
        shifted /= shifted_total
        if np.any(bad):
            shifted[bad] = self._filter_log_space(pr[bad], lb[bad])
        total[low] = 1.0
        a /= total
        a[low] = shifted
        return a

    def _filter_log_space(self, pred: np.ndarray, log_b: np.ndarray) -> np.ndarray:
        """Exact normalised forward variable when every reachable density underflows.

        pred, log_b : (..., K) rows (one stream's rows, or the flagged rows of a batch).

        If the sample is impossible under every state reachable from the last
        belief (structural zeros of a Bakis matrix: an operator far from the
        demonstrations), the forward variable restarts from the prior rather
        than returning NaN set-points.
        """
        with np.errstate(divide="ignore"):
            la = np.log(pred) + log_b
            impossible = ~np.isfinite(la.max(axis=-1))
            if np.any(impossible):
                la[impossible] = np.log(self._prior) + log_b[impossible]
        return np.exp(la - logsumexp(la, axis=-1)[..., None])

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
