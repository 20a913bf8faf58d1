"""Hidden Conditional Random Field (Quattoni et al.; thesis eq. 5, 6, 13, 14).

    P(y | O, θ) = Σ_S exp ψ(y, S, O; θ) / Σ_{y', S} exp ψ(y', S, O; θ)

with a chain of hidden states s_1..s_T ∈ {1..H} under every label and

    ψ(y, S, O) = Σ_t [ φ(o_t) · W[s_t] + λ[y, s_t] ] + Σ_{t>1} τ[y, s_{t−1}, s_t]

- observation-state potentials W (H, 2D): φ(o) = [o, o²] on standardised
  features, i.e. a Gaussian-like (linear + quadratic) score of o in state s;
- label-state potentials λ (Y, H);
- state-state potentials τ (Y, H, H): one transition structure per label.

Training maximises L(θ) = Σ_i log P(y_i | O_i) − ‖θ‖² / 2σ² (eq. 6) with
L-BFGS (scipy) on the analytic gradient. The sum over hidden paths is exact:
a forward-backward pass per label, in scaled (renormalised) probability space
with every potential shifted by its maximum, so it is equivalent to log-space
marginalisation but runs as batched matrix products. Sequences of equal length
are batched together.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from lbg_net.models.gaussian import logsumexp

# A new batch starts when a sequence is this much longer than the batch's shortest.
_BUCKET_RATIO = 1.5


@dataclass
class _Batch:
    """Sequences padded to one length: features (N, T, F) (0 after the end),
    label indices (N,), validity mask (N, T) and lengths (N,)."""

    phi: np.ndarray
    labels: np.ndarray
    mask: np.ndarray
    lengths: np.ndarray


class HCRF:
    """HCRF sequence classifier.

    Parameters
    ----------
    n_hidden : hidden states H (shared by all labels; transitions per label).
    sigma2 : variance σ² of the Gaussian prior on all weights.
    max_iter, tol : L-BFGS limits (``tol`` is scipy's ``ftol`` on the objective).
    init_scale : std-dev of the random initial weights (breaks state symmetry).
    random_state : seed of the initial weights.
    callback : called as ``callback(iteration, log_likelihood)`` after every L-BFGS iteration.
    """

    def __init__(
        self,
        n_hidden: int = 15,
        sigma2: float = 10.0,
        max_iter: int = 300,
        tol: float = 1e-7,
        init_scale: float = 0.1,
        random_state: int | None = None,
        callback: Callable[[int, float], None] | None = None,
    ):
        self.n_hidden = n_hidden
        self.sigma2 = sigma2
        self.max_iter = max_iter
        self.tol = tol
        self.init_scale = init_scale
        self.random_state = random_state
        self.callback = callback

    def get_params(self) -> dict:
        return {
            "n_hidden": int(self.n_hidden),
            "sigma2": float(self.sigma2),
            "max_iter": int(self.max_iter),
            "tol": float(self.tol),
            "init_scale": float(self.init_scale),
            "random_state": self.random_state,
        }

    # ----------------------------------------------------------- features
    def _phi(self, X: np.ndarray) -> np.ndarray:
        """[z, z²] of standardised features z; X (..., D) -> (..., 2D)."""
        z = (X - self.feature_mean_) / self.feature_scale_
        return np.concatenate([z, z * z], axis=-1)

    @property
    def n_features(self) -> int:
        return int(self.feature_mean_.shape[0])

    def _batches(
        self, sequences: Sequence[np.ndarray], labels: np.ndarray | None
    ) -> tuple[list[_Batch], list[np.ndarray]]:
        """Bucket sequences of similar length and pad each bucket (exact, see
        :meth:`_log_partition`). Returns batches and each batch's original indices."""
        lengths = np.array([len(s) for s in sequences])
        if np.any(lengths == 0):
            raise ValueError("empty sequence")
        order = np.argsort(lengths, kind="stable")
        buckets, current = [], [order[0]]
        for i in order[1:]:
            if lengths[i] > _BUCKET_RATIO * lengths[current[0]]:
                buckets.append(current)
                current = []
            current.append(i)
        buckets.append(current)
        batches, index = [], []
        for idx in map(np.array, buckets):
            t_max = int(lengths[idx].max())
            mask = np.arange(t_max)[None, :] < lengths[idx, None]
            phi = np.zeros((len(idx), t_max, 2 * self.n_features))
            for row, i in enumerate(idx):
                phi[row, : lengths[i]] = self._phi(np.asarray(sequences[i], dtype=float))
            lab = labels[idx] if labels is not None else np.zeros(len(idx), dtype=int)
            batches.append(_Batch(phi, lab, mask, lengths[idx]))
            index.append(idx)
        return batches, index

    # ------------------------------------------------------------ params
    def _shapes(self):
        H, F, Y = self.n_hidden, 2 * self.n_features, len(self.classes_)
        return (H, F), (Y, H), (Y, H, H)

    def _unpack(self, theta: np.ndarray):
        shapes = self._shapes()
        out, pos = [], 0
        for shape in shapes:
            size = int(np.prod(shape))
            out.append(theta[pos : pos + size].reshape(shape))
            pos += size
        return out

    def _pack(self) -> np.ndarray:
        return np.concatenate(
            [self.obs_weights_.ravel(), self.label_weights_.ravel(), self.trans_weights_.ravel()]
        )

    # ------------------------------------------------------- inference core
    def _log_partition(self, batch: _Batch, W, lam, tau, need_grad: bool):
        """log Z_y(O) per sequence and label (N, Y); with need_grad also what the gradient needs.

        Returns (log_z, node_marg (Y, N, T, H), edge_expectation) where
        ``edge_expectation(wy)`` = Σ_n wy[y, n] Σ_t P(s_t = h, s_{t+1} = h' | y, O_n), (Y, H, H).

        Fast path: scaled forward-backward per label with potentials shifted by
        their maxima (per step and label for nodes, per label for edges), so
        every exponential is <= 1 and the shifts are added back to log Z. If
        that underflows (extreme weights, e.g. an L-BFGS line-search probe),
        the batch is redone in log space.

        Padding is exact: after a sequence's end the forward variable is carried
        over unchanged (scale 1), the backward variable is 1, and padded steps
        get zero marginals.
        """
        phi, mask = batch.phi, batch.mask
        N, T, F = phi.shape
        Y, H = lam.shape
        node = (phi.reshape(N * T, F) @ W.T).reshape(N, T, H)
        u = node[None] + lam[:, None, None, :]  # (Y, N, T, H)
        u = np.where(mask[None, :, :, None], u, 0.0)
        u_shift = u.max(axis=3, keepdims=True)
        e = np.exp(u - u_shift)
        tau_shift = tau.max(axis=(1, 2))  # (Y,)
        G = np.exp(tau - tau_shift[:, None, None])  # (Y, H, H)
        alpha = np.empty_like(e)
        scale = np.ones((Y, N, T))
        a = e[:, :, 0]
        padded_any = not mask.all()
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for t in range(T):
                if t:
                    a = (alpha[:, :, t - 1] @ G) * e[:, :, t]
                    if padded_any:
                        a = np.where(mask[None, :, t, None], a, alpha[:, :, t - 1])
                s = a.sum(axis=2)
                scale[:, :, t] = s
                alpha[:, :, t] = a / s[:, :, None]
            log_z = (
                np.log(scale).sum(axis=2)
                + u_shift[..., 0].sum(axis=2)
                + (batch.lengths - 1)[None, :] * tau_shift[:, None]
            )  # (Y, N)
        if not np.all(np.isfinite(log_z)) or scale.min() < 1e-250:
            return self._log_partition_log_space(u, tau, mask, need_grad)
        if not need_grad:
            return log_z.T, None, None
        beta = np.ones_like(e)
        G_t = np.swapaxes(G, 1, 2)
        for t in range(T - 2, -1, -1):
            b = ((e[:, :, t + 1] * beta[:, :, t + 1]) @ G_t) / scale[:, :, t + 1, None]
            beta[:, :, t] = np.where(mask[None, :, t + 1, None], b, 1.0) if padded_any else b
        node_marg = alpha * beta * mask[None, :, :, None]  # (Y, N, T, H)
        right = e[:, :, 1:] * beta[:, :, 1:] / scale[:, :, 1:, None] * mask[None, :, 1:, None]
        right = right.reshape(Y, N * (T - 1), H)
        left = alpha[:, :, :-1]

        def edge_expectation(wy: np.ndarray) -> np.ndarray:
            lw = (left * wy[:, :, None, None]).reshape(Y, N * (T - 1), H)
            return G * (np.swapaxes(lw, 1, 2) @ right)

        return log_z.T, node_marg, edge_expectation

    @staticmethod
    def _log_partition_log_space(u: np.ndarray, tau: np.ndarray, mask: np.ndarray, need_grad: bool):
        """Same as the fast path, in log space (slow, never under- or overflows)."""
        Y, _N, T, H = u.shape
        valid = mask[None, :, :, None]
        la = np.empty_like(u)
        la[:, :, 0] = u[:, :, 0]
        for t in range(1, T):
            step = u[:, :, t] + logsumexp(la[:, :, t - 1, :, None] + tau[:, None], axis=2)
            la[:, :, t] = np.where(valid[:, :, t], step, la[:, :, t - 1])
        log_z = logsumexp(la[:, :, -1], axis=2)  # (Y, N)
        if not need_grad:
            return log_z.T, None, None
        lb = np.zeros_like(u)
        for t in range(T - 2, -1, -1):
            step = logsumexp(
                tau[:, None] + (u[:, :, t + 1] + lb[:, :, t + 1])[:, :, None, :], axis=3
            )
            lb[:, :, t] = np.where(valid[:, :, t + 1], step, 0.0)
        node_marg = np.exp(la + lb - log_z[:, :, None, None]) * valid

        def edge_expectation(wy: np.ndarray) -> np.ndarray:
            out = np.zeros((Y, H, H))
            for t in range(T - 1):
                log_xi = (
                    la[:, :, t, :, None]
                    + tau[:, None]
                    + (u[:, :, t + 1] + lb[:, :, t + 1])[:, :, None, :]
                )
                xi = np.exp(log_xi - log_z[:, :, None, None]) * valid[:, :, t + 1, :, None]
                out += np.einsum("yn,ynhk->yhk", wy, xi)
            return out

        return log_z.T, node_marg, edge_expectation

    def _objective(self, theta: np.ndarray, batches: list[_Batch]) -> tuple[float, np.ndarray]:
        """Negative penalised conditional log-likelihood and its gradient."""
        W, lam, tau = self._unpack(theta)
        gW, glam, gtau = np.zeros_like(W), np.zeros_like(lam), np.zeros_like(tau)
        total = 0.0
        for batch in batches:
            log_z, node_marg, edge_expectation = self._log_partition(
                batch, W, lam, tau, need_grad=True
            )
            log_norm = logsumexp(log_z, axis=1)
            n = np.arange(len(batch.labels))
            total += float(np.sum(log_z[n, batch.labels] - log_norm))
            # d log P(y_i|O_i) = Σ_y (δ(y, y_i) − P(y|O_i)) E_{S|y,O_i}[features]
            w = -np.exp(log_z - log_norm[:, None])  # (N, Y)
            w[n, batch.labels] += 1.0
            wy = w.T  # (Y, N)
            N, T, F = batch.phi.shape
            H = W.shape[0]
            resp = np.einsum("yn,ynth->nth", wy, node_marg)
            gW += resp.reshape(N * T, H).T @ batch.phi.reshape(N * T, F)
            glam += np.einsum("yn,ynth->yh", wy, node_marg)
            if T > 1:
                gtau += edge_expectation(wy)
        penalty = 0.5 * float(theta @ theta) / self.sigma2
        grad = np.concatenate([gW.ravel(), glam.ravel(), gtau.ravel()]) - theta / self.sigma2
        return -(total - penalty), -grad

    # ------------------------------------------------------------------ fit
    def fit(self, sequences: Sequence[np.ndarray], y: Sequence) -> HCRF:
        """sequences: list of (T_i, D) arrays; y: one label per sequence."""
        if len(sequences) != len(y):
            raise ValueError(f"{len(sequences)} sequences but {len(y)} labels")
        self.classes_, labels = np.unique(np.asarray(y), return_inverse=True)
        X = np.concatenate([np.atleast_2d(np.asarray(s, dtype=float)) for s in sequences])
        self.feature_mean_ = X.mean(axis=0)
        scale = X.std(axis=0)
        self.feature_scale_ = np.where(scale > 0, scale, 1.0)
        batches, _ = self._batches(sequences, labels)
        rng = np.random.default_rng(self.random_state)
        size = sum(int(np.prod(s)) for s in self._shapes())
        theta0 = rng.normal(scale=self.init_scale, size=size)
        self.history_: list[float] = []

        def on_iteration(
            intermediate_result,
        ):  # this parameter name makes scipy pass .fun (no recompute)
            value = -float(intermediate_result.fun)
            self.history_.append(value)
            if self.callback is not None:
                self.callback(len(self.history_) - 1, value)

        from scipy.optimize import minimize  # here, not at import: the run-time services never fit
        result = minimize(
            self._objective,
            theta0,
            args=(batches,),
            jac=True,
            method="L-BFGS-B",
            callback=on_iteration,
            options={"maxiter": self.max_iter, "ftol": self.tol, "gtol": 1e-6, "maxcor": 20},
        )
        self.obs_weights_, self.label_weights_, self.trans_weights_ = (
            p.copy() for p in self._unpack(result.x)
        )
        self.n_iter_ = int(result.nit)
        self.converged_ = bool(result.success)
        self.objective_ = -float(result.fun)
        return self

    # -------------------------------------------------------------- predict
    def predict_log_proba(self, sequences: Sequence[np.ndarray]) -> np.ndarray:
        """log P(y | O_i) for every sequence and class, shape (n_sequences, n_classes)."""
        batches, index = self._batches(list(sequences), None)
        out = np.empty((len(sequences), len(self.classes_)))
        for batch, idx in zip(batches, index):
            log_z, _, _ = self._log_partition(
                batch, self.obs_weights_, self.label_weights_, self.trans_weights_, need_grad=False
            )
            out[idx] = log_z - logsumexp(log_z, axis=1)[:, None]
        return out

    def predict_proba(self, sequences: Sequence[np.ndarray]) -> np.ndarray:
        return np.exp(self.predict_log_proba(sequences))

    def predict(self, sequences: Sequence[np.ndarray]) -> np.ndarray:
        return self.classes_[np.argmax(self.predict_log_proba(sequences), axis=1)]

    def similarity(self, window: np.ndarray) -> float:
        """Eq. 8 / 15: max_y log P(y | O_n) for one window (n, D)."""
        return float(self.predict_log_proba([window])[0].max())


class HCRFWindowScorer:
    """log P(y | O_n) over the last ``window`` samples of each stream (eq. 8, 15).

    ``push(stream_id, x)`` returns (n_classes,) log-probabilities of the current
    window (the samples so far during warm-up); their max is the similarity.

    Same scheme as :class:`~lbg_net.models.streaming.StreamingScorer`: per label,
    one unnormalised forward row per live window start, all extended by one
    batched product per sample. Potentials are shifted by a per-sample maximum
    common to all labels (and the transitions by one global maximum), which
    cancels in P(y | O); if a label's row underflows, the window is rescored
    exactly with :meth:`HCRF.predict_log_proba`.
    """

    def __init__(self, model: HCRF, window: int = 5):
        self.model = model
        self.window = int(window)
        tau = model.trans_weights_
        self._G = np.exp(tau - tau.max())  # (Y, H, H)
        self._W = model.obs_weights_
        self._lam = model.label_weights_
        self._streams: dict = {}

    def reset(self, stream_id) -> None:
        self._streams.pop(stream_id, None)

    def push(self, stream_id, x: np.ndarray) -> np.ndarray:
        st = self._streams.get(stream_id)
        n = self.window
        Y, H = self._lam.shape
        if st is None:
            st = self._streams[stream_id] = {
                "rows": np.zeros((Y, n, H)),
                "samples": np.empty((n, self.model.n_features)),
                "count": 0,
            }
        t = st["count"]
        p = t % n
        st["count"] = t + 1
        st["samples"][p] = x
        u = self._W @ self.model._phi(np.asarray(x, dtype=float)) + self._lam  # (Y, H)
        e = np.exp(u - u.max())
        rows = st["rows"]
        if t:
            rows = st["rows"] = (rows @ self._G) * e[:, None, :]
        rows[:, p] = e
        length = min(t + 1, n)
        start = (t + 1 - n) % n if t + 1 >= n else 0
        z = rows[:, start].sum(axis=1)
        if z.min() > 1e-280:
            log_z = np.log(z)
            return log_z - logsumexp(log_z, axis=0)
        order = [(start + i) % n for i in range(length)]
        return self.model.predict_log_proba([st["samples"][order]])[0]
