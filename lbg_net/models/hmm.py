"""Continuous HMM with full-covariance Gaussian-mixture emissions (thesis eq. 4, 18).

Learned attributes are named and shaped as hmmlearn's ``GMMHMM`` with
``covariance_type="full"``, so parameters can be copied in either direction:

- ``startprob_`` (K,), ``transmat_`` (K, K), ``weights_`` (K, M),
  ``means_`` (K, M, D), ``covars_`` (K, M, D, D).

Differences from hmmlearn that matter on real data:

- the covariance floor is applied in *every* M-step (by eigenvalue clipping,
  see :func:`gaussian.floor_covariances`), not only at initialisation, so
  variances cannot collapse on near-constant features; and by default it is
  relative to each feature's variance in the training data
  (``covar_floor="relative"``: ``min_covar`` is a fraction, not feature units²
  as in hmmlearn), so data of any scale trains the same model;
- Bakis topology is built in; its structural zeros stay exactly zero;
- initialisation is uniform temporal segmentation (Bakis) or k-means (ergodic);
- the E-step is batched over all sequences (see :mod:`forward_backward`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lbg_net.models import forward_backward as fb
from lbg_net.models.gaussian import StackedGaussians, floor_covariances, logsumexp
from lbg_net.models.sequences import concatenate, split
from lbg_net.models.topology import (
    count_free_transition_parameters,
    mean_occupancy,
    start_mask,
    transition_mask,
)

INITS = ("auto", "segmentation", "kmeans", "none")
COVAR_FLOORS = ("relative", "absolute")
# A feature whose training variance is below (this x its largest |value|)² is constant
# to within rounding; its relative floor uses a reference variance of 1 (feature units²).
_CONSTANT_FEATURE = 1e-12
# Counts below this are treated as "state/component unused": keep its old parameters.
_MIN_COUNT = 1e-8


@dataclass
class _Stats:
    log_likelihood: float
    start: np.ndarray
    trans: np.ndarray
    comp_resp: np.ndarray  # (n_samples, K*M)
    occupancy: np.ndarray  # (K,)


class GMMHMM:
    """HMM with M full-covariance Gaussian components per state.

    Parameters
    ----------
    n_components : number of hidden states K.
    n_mix : Gaussian components M per state.
    topology : ``"bakis"`` (left-to-right, jumps up to ``max_jump``) or ``"ergodic"``.
    max_jump : Bakis only; 1 allows i→i and i→i+1.
    n_iter, tol : EM stops after ``n_iter`` iterations or when the
        log-likelihood gains less than ``tol``.
    min_covar : the covariance floor. Every covariance Σ is kept ⪰ F = diag(f) (in
        F's metric its eigenvalues are clipped at 1, the exact constrained M-step).
    covar_floor : how ``min_covar`` sets f (the floor of each feature's variance):
        ``"relative"`` (default): f_d = min_covar · var_d, var_d the variance of
        feature d over all training samples (a feature constant in the training
        data: var_d := 1 feature unit²); the default 1e-3 lets no state's
        variance fall below 0.1 % of the feature's spread, whatever its units.
        ``"absolute"``: f_d = min_covar in feature units² (hmmlearn's ``min_covar``;
        this class's only floor before floors became relative).
    init : ``"auto"`` (segmentation for Bakis, k-means for ergodic),
        ``"segmentation"``, ``"kmeans"``, or ``"none"`` (use the parameters already set).
    init_refine : rounds of Viterbi re-segmentation after the initial split (0 = off).
    random_state : seed for k-means and sampling.
    callback : called as ``callback(iteration, log_likelihood)`` after each E-step.

    Learned: ``startprob_``, ``transmat_``, ``weights_``, ``means_``, ``covars_``,
    ``covar_floor_`` (D,) the floor f of the last fit (feature units²),
    ``occupancy_``, ``history_`` (log-likelihood per E-step), ``converged_`` (EM stopped
    by ``tol``, not by ``n_iter``), ``n_iter_`` (EM iterations used: E-steps run).
    """

    def __init__(
        self,
        n_components: int = 1,
        n_mix: int = 1,
        topology: str = "bakis",
        max_jump: int = 1,
        n_iter: int = 100,
        tol: float = 1e-2,
        min_covar: float = 1e-3,
        covar_floor: str = "relative",
        init: str = "auto",
        init_refine: int = 5,
        random_state: int | None = None,
        callback: Callable[[int, float], None] | None = None,
    ):
        self.n_components = n_components
        self.n_mix = n_mix
        self.topology = topology
        self.max_jump = max_jump
        self.n_iter = n_iter
        self.tol = tol
        self.min_covar = min_covar
        self.covar_floor = covar_floor
        self.init = init
        self.init_refine = init_refine
        self.random_state = random_state
        self.callback = callback

    # ------------------------------------------------------------------ params
    def get_params(self) -> dict:
        """Hyperparameters (JSON-serialisable), scikit-learn style."""
        return {
            "n_components": int(self.n_components),
            "n_mix": int(self.n_mix),
            "topology": self.topology,
            "max_jump": int(self.max_jump),
            "n_iter": int(self.n_iter),
            "tol": float(self.tol),
            "min_covar": float(self.min_covar),
            "covar_floor": self.covar_floor,
            "init": self.init,
            "init_refine": int(self.init_refine),
            "random_state": self.random_state,
        }

    @property
    def n_features(self) -> int:
        return int(self.means_.shape[-1])

    def transition_mask(self) -> np.ndarray:
        return transition_mask(self.n_components, self.topology, self.max_jump)

    def _log_params(self):
        with np.errstate(divide="ignore"):
            return np.log(self.startprob_), np.log(self.transmat_)

    def _gaussians(self) -> StackedGaussians:
        K, M, D = self.means_.shape
        with np.errstate(divide="ignore"):
            log_w = np.log(self.weights_).reshape(K * M)
        return StackedGaussians.build(
            self.means_.reshape(K * M, D), self.covars_.reshape(K * M, D, D), log_w
        )

    # -------------------------------------------------------------- emissions
    def _component_log_prob(
        self, X: np.ndarray, gauss: StackedGaussians | None = None
    ) -> np.ndarray:
        """(n_samples, K*M) weighted component log-densities."""
        return (gauss or self._gaussians()).log_prob(X)

    def _emission_log_prob(self, X: np.ndarray) -> np.ndarray:
        """log b_k(x_t) (n_samples, K)."""
        logc = self._component_log_prob(X)
        return logsumexp(logc.reshape(X.shape[0], *self.weights_.shape), axis=2)

    # ----------------------------------------------------------------- scores
    def score_sequences(self, X, lengths=None) -> np.ndarray:
        """log P(O_i | λ) for each sequence, shape (n_sequences,)."""
        self._check_fitted()
        X, lengths = concatenate(X, lengths)
        batch = fb.PaddedBatch.from_lengths(lengths)
        log_b = batch.pad(self._emission_log_prob(X), 0.0)
        return fb.log_likelihoods(self.startprob_, self.transmat_, log_b)

    def score(self, X, lengths=None) -> float:
        """Total log-likelihood of all sequences (as hmmlearn's ``score``)."""
        return float(self.score_sequences(X, lengths).sum())

    def similarity(self, X) -> float:
        """Window similarity of eq. 7 for one model: log P(O | λ)."""
        return self.score(X)

    def decode(self, X, lengths=None) -> tuple[float, np.ndarray]:
        """Viterbi: (joint log-probability of the best paths, states (n_samples,))."""
        self._check_fitted()
        X, lengths = concatenate(X, lengths)
        log_start, log_trans = self._log_params()
        log_b = self._emission_log_prob(X)
        total, paths = 0.0, []
        for seq_log_b in split(log_b, lengths):
            logp, path = fb.viterbi(log_start, log_trans, seq_log_b)
            total += logp
            paths.append(path)
        return total, np.concatenate(paths)

    def predict(self, X, lengths=None) -> np.ndarray:
        """Most likely state of every sample (Viterbi), shape (n_samples,)."""
        return self.decode(X, lengths)[1]

    def predict_proba(self, X, lengths=None) -> np.ndarray:
        """Posterior state probabilities γ_t(i) = P(q_t = i | O) of every sample
        (forward-backward over each sequence), shape (n_samples, K)."""
        self._check_fitted()
        X, lengths = concatenate(X, lengths)
        K, M = self.weights_.shape
        resp = self._e_step(X, fb.PaddedBatch.from_lengths(lengths)).comp_resp
        return resp.reshape(-1, K, M).sum(axis=2)

    def sample(
        self, n_samples: int = 1, random_state: int | np.random.Generator | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Draw one sequence. Returns X (n_samples, D) and states (n_samples,)."""
        self._check_fitted()
        rng = np.random.default_rng(self.random_state if random_state is None else random_state)
        K, M, D = self.means_.shape
        chol = np.linalg.cholesky(self.covars_)
        states = np.empty(n_samples, dtype=int)
        X = np.empty((n_samples, D))
        state = rng.choice(K, p=self.startprob_)
        for t in range(n_samples):
            if t:
                state = rng.choice(K, p=self.transmat_[state])
            comp = rng.choice(M, p=self.weights_[state])
            states[t] = state
            X[t] = self.means_[state, comp] + chol[state, comp] @ rng.standard_normal(D)
        return X, states

    # -------------------------------------------------------------------- fit
    def fit(self, X, lengths=None) -> GMMHMM:
        """Baum-Welch on one or more sequences. X (n_samples, D) + lengths, or a list."""
        if self.init not in INITS:
            raise ValueError(f"init must be one of {INITS}, got {self.init!r}")
        X, lengths = concatenate(X, lengths)
        self.covar_floor_ = self.floor_for(X)
        if self.init != "none":
            self._initialise(X, lengths)
        else:
            self._check_fitted()
        self.history_ = []
        self.converged_, stats = self._run_em(
            X, lengths, self.n_iter, self.tol, self.history_, self.callback
        )
        self.n_iter_ = len(self.history_)
        # Occupancy at the final parameters: the start prior of sliding windows.
        self.occupancy_ = (
            stats.occupancy
            if self.converged_
            else self._e_step(X, fb.PaddedBatch.from_lengths(lengths)).occupancy
        )
        return self

    def floor_for(self, X: np.ndarray) -> np.ndarray:
        """The per-feature covariance floor f (D,) that ``fit`` uses on data X (n_samples, D)."""
        if self.covar_floor not in COVAR_FLOORS:
            raise ValueError(f"covar_floor must be one of {COVAR_FLOORS}, got {self.covar_floor!r}")
        if not self.min_covar > 0:
            raise ValueError(f"min_covar must be > 0, got {self.min_covar!r}")
        if self.covar_floor == "absolute":
            return np.full(X.shape[1], float(self.min_covar))
        var = X.var(axis=0)
        constant = var <= (_CONSTANT_FEATURE * np.abs(X).max(axis=0)) ** 2
        return float(self.min_covar) * np.where(constant, 1.0, var)

    def _run_em(self, X, lengths, n_iter, tol, history, callback) -> tuple[bool, _Stats]:
        """Baum-Welch iterations on the current parameters. Returns (converged, last E-step stats)."""
        center = X.mean(axis=0)
        Xc = X - center
        outer = (Xc[:, :, None] * Xc[:, None, :]).reshape(X.shape[0], -1)
        batch = fb.PaddedBatch.from_lengths(lengths)
        stats = None
        for it in range(n_iter):
            stats = self._e_step(X, batch)
            history.append(stats.log_likelihood)
            if callback is not None:
                callback(it, stats.log_likelihood)
            if it and stats.log_likelihood - history[-2] < tol:
                return True, stats
            self._m_step(Xc, center, outer, stats)
        return False, stats

    def _e_step(self, X: np.ndarray, batch: fb.PaddedBatch) -> _Stats:
        K, M = self.weights_.shape
        logc = self._component_log_prob(X)
        log_b = logsumexp(logc.reshape(-1, K, M), axis=2)
        emis, shift = fb.scaled_emissions(batch.pad(log_b, 0.0))
        alpha, log_c = fb.forward_scaled(self.startprob_, self.transmat_, emis)
        log_likelihood = float(log_c.sum() + shift.sum())
        # a sequence whose scaled forward pass underflowed (every reachable state's density
        # below ~1e-308 of the best one's at some step) is redone exactly in log space below
        underflow = ~np.isfinite(log_c).all(axis=1)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            beta = fb.backward_scaled(self.transmat_, emis, np.where(underflow[:, None], 0.0, log_c)
                                      if underflow.any() else log_c)
            # Σ_t ξ_t = A ⊙ Σ_t α̂_tᵀ (e_{t+1} β̂_{t+1} / c_{t+1}), padded steps excluded.
            right = emis[:, 1:] * beta[:, 1:] / np.exp(log_c[:, 1:, None])
            right *= batch.mask[:, 1:, None]
            trans = self.transmat_ * (alpha[:, :-1].reshape(-1, K).T @ right.reshape(-1, K))
            gamma_padded = alpha * beta
        exact = np.zeros(len(beta), dtype=bool)
        if underflow.any() or not (np.isfinite(beta).all() and np.isfinite(trans).all()):
            # A sequence whose scaled backward pass overflowed (β̂ = ∞ on a state whose α̂
            # underflowed to 0, or a count e β̂ / c = ∞ on a transition A forbids: 0 · ∞),
            # or whose forward pass underflowed, gets its posteriors in log space, exactly
            # (fb.posteriors_log).
            with np.errstate(over="ignore", invalid="ignore"):
                per_seq = np.where(self.transmat_ > 0,
                                   self.transmat_ * (np.swapaxes(alpha[:, :-1], 1, 2) @ right), 0.0)
            exact = underflow | ~(np.isfinite(beta).reshape(len(beta), -1).all(axis=1)
                                  & np.isfinite(per_seq).reshape(len(per_seq), -1).all(axis=1))
            per_seq[exact] = 0.0
            gamma_padded[exact] = 0.0
            trans = per_seq.sum(axis=0)
        if np.any(exact):
            with np.errstate(divide="ignore"):
                log_start, log_trans = np.log(self.startprob_), np.log(self.transmat_)
            log_b_padded = batch.pad(log_b, 0.0)
            # the scaled log P of such a sequence is wrong too (it lost those paths)
            log_likelihood = float(log_c[~exact].sum() + shift[~exact].sum())
            for i in np.flatnonzero(exact):
                n = int(batch.lengths[i])
                g, xi, log_p = fb.posteriors_log(log_start, log_trans, log_b_padded[i, :n])
                if not np.isfinite(log_p):
                    raise FloatingPointError(
                        f"training sequence {i} is impossible under the current parameters (log P = -inf "
                        "in log space too: an extreme outlier, or a Bakis model that cannot reach the states "
                        "explaining it); check the data or raise min_covar")
                gamma_padded[i, :n] = g
                trans = trans + xi
                log_likelihood += log_p
        gamma = gamma_padded[batch.mask]
        comp_resp = (
            gamma[:, :, None] * np.exp(logc.reshape(-1, K, M) - log_b[:, :, None])
        ).reshape(-1, K * M)
        return _Stats(
            log_likelihood, gamma_padded[:, 0].sum(0), trans, comp_resp, gamma.mean(axis=0)
        )

    def _m_step(self, Xc: np.ndarray, center: np.ndarray, outer: np.ndarray, stats: _Stats) -> None:
        K, M, D = self.means_.shape
        self.startprob_ = stats.start / stats.start.sum()
        row = stats.trans.sum(axis=1, keepdims=True)
        used_rows = row[:, 0] > _MIN_COUNT
        self.transmat_[used_rows] = stats.trans[used_rows] / row[used_rows]
        counts = stats.comp_resp.sum(axis=0)  # (K*M,)
        used = counts > _MIN_COUNT
        safe = np.where(used, counts, 1.0)
        mean_c = (stats.comp_resp.T @ Xc) / safe[:, None]
        second = (stats.comp_resp.T @ outer).reshape(K * M, D, D) / safe[:, None, None]
        covars = second - mean_c[:, :, None] * mean_c[:, None, :]
        covars = floor_covariances(covars, self.covar_floor_)
        means = self.means_.reshape(K * M, D).copy()
        old_cov = self.covars_.reshape(K * M, D, D).copy()
        means[used] = mean_c[used] + center
        old_cov[used] = covars[used]
        state_counts = counts.reshape(K, M).sum(axis=1)
        used_states = state_counts > _MIN_COUNT
        weights = self.weights_.copy()
        weights[used_states] = counts.reshape(K, M)[used_states] / state_counts[used_states, None]
        self.means_ = means.reshape(K, M, D)
        self.covars_ = old_cov.reshape(K, M, D, D)
        self.weights_ = weights

    # ----------------------------------------------------------- initialise
    def _initialise(self, X: np.ndarray, lengths: np.ndarray) -> None:
        """Hard segmentation, then segmental k-means (Viterbi re-segmentation, as HTK's HInit).

        Geometric state durations make a uniform segmentation mix neighbouring
        states; a few Viterbi rounds pull each state back onto its own data
        before EM starts, which avoids most poor local optima.
        """
        K = self.n_components
        rng = np.random.default_rng(self.random_state)
        method = self.init
        if method == "auto":
            method = "segmentation" if self.topology == "bakis" else "kmeans"
        if method == "segmentation":
            labels = np.concatenate([(np.arange(n) * K) // n for n in lengths])
        else:
            labels = _kmeans_labels(X, K, rng)
        # Re-segment with one Gaussian per state: with M components a state can
        # straddle two true states, and Viterbi would keep that split.
        for _ in range(self.init_refine):
            self._params_from_labels(X, lengths, labels, rng)
            new_labels = self.predict(X, lengths)
            if np.array_equal(new_labels, labels):
                break
            labels = new_labels
        if self.n_mix == 1:
            self._params_from_labels(X, lengths, labels, rng)
            return
        # Mixtures grow from a trained single Gaussian per state by splitting it
        # along its principal axis (HTK's mixture splitting). Clustering a state's
        # data directly tends to spend a component on stray points of a
        # neighbouring state, and that component then dies in EM.
        self._params_from_labels(X, lengths, labels, rng)
        self._run_em(X, lengths, 10 * max(self.init_refine, 1), self.tol, [], None)
        self._split_components(self.n_mix)

    def _split_components(self, n_mix: int) -> None:
        # principal std-dev direction in the floor's metric (units of each feature's floor,
        # so that rescaling a feature rescales the split with it)
        s = np.sqrt(self.covar_floor_)
        eigval, eigvec = np.linalg.eigh(self.covars_[:, 0] / (s[:, None] * s))  # (K, D), (K, D, D)
        axis = s * eigvec[:, :, -1] * np.sqrt(eigval[:, -1:])
        offsets = np.linspace(-0.5, 0.5, n_mix)
        self.means_ = self.means_[:, :1] + offsets[None, :, None] * axis[:, None, :]
        self.covars_ = np.repeat(self.covars_[:, :1], n_mix, axis=1)
        self.weights_ = np.full((self.n_components, n_mix), 1.0 / n_mix)

    def _params_from_labels(
        self, X: np.ndarray, lengths: np.ndarray, labels: np.ndarray, rng
    ) -> None:
        """One Gaussian per state and transition counts from a hard state labelling."""
        K = self.n_components
        mask = self.transition_mask()
        counts = mask.astype(float)  # one pseudo-count per allowed transition
        for seq_labels in split(labels, lengths):
            np.add.at(counts, (seq_labels[:-1], seq_labels[1:]), 1.0)
        counts *= mask
        self.transmat_ = counts / counts.sum(axis=1, keepdims=True)
        smask = start_mask(K, self.topology).astype(float)
        if self.topology != "bakis":
            smask += np.bincount(labels[np.cumsum(lengths) - lengths], minlength=K)
        self.startprob_ = smask / smask.sum()
        D = X.shape[1]
        global_cov = floor_covariances(
            np.atleast_2d(np.cov(X.T)) if X.shape[0] > 1 else np.eye(D),
            self.covar_floor_,
        )
        self.means_ = np.empty((K, 1, D))
        self.covars_ = np.empty((K, 1, D, D))
        self.weights_ = np.ones((K, 1))
        for k in range(K):
            Xk = X[labels == k]
            if len(Xk) == 0:  # empty state: borrow a random sample and the global spread
                Xk = X[rng.integers(len(X), size=1)]
            self.means_[k, 0] = Xk.mean(axis=0)
            self.covars_[k, 0] = (
                floor_covariances(np.atleast_2d(np.cov(Xk.T)), self.covar_floor_)
                if len(Xk) > D
                else global_cov
            )

    # --------------------------------------------------------------- checks
    def _check_fitted(self) -> None:
        for name in ("startprob_", "transmat_", "weights_", "means_", "covars_"):
            if not hasattr(self, name):
                raise AttributeError(
                    f"GMMHMM is not fitted: {name} missing (call fit or set the parameters)"
                )

    def start_occupancy(self, horizon: int = 100) -> np.ndarray:
        """State distribution at a random instant of a sequence (K,).

        ``occupancy_`` (average posterior occupancy over the training data) when
        the model was fitted here; otherwise the average of π Aᵗ over ``horizon`` steps.
        """
        occ = getattr(self, "occupancy_", None)
        if occ is None:
            occ = mean_occupancy(self.startprob_, self.transmat_, horizon)
        return np.asarray(occ, dtype=float)

    # ------------------------------------------------------------------ BIC
    def n_free_parameters(self) -> int:
        """Free parameters: structural zeros of a Bakis matrix do not count."""
        K, M, D = self.n_components, self.n_mix, self.means_.shape[-1]
        n_start = int(start_mask(K, self.topology).sum()) - 1
        n_trans = count_free_transition_parameters(self.transition_mask())
        n_weights = K * (M - 1)
        n_gauss = K * M * (D + D * (D + 1) // 2)
        return n_start + n_trans + n_weights + n_gauss

    def bic(self, X, lengths=None) -> float:
        """BIC = −2 log L + p log N, N = number of samples."""
        X, lengths = concatenate(X, lengths)
        return -2.0 * self.score(X, lengths) + self.n_free_parameters() * np.log(X.shape[0])


def _kmeans_labels(X: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """k-means labels (scipy, k-means++ seeding). Falls back to an even split of a degenerate cloud."""
    if len(X) < k or k == 1:
        return np.arange(len(X)) % k
    scale = X.std(axis=0)
    scale[scale == 0] = 1.0
    from scipy.cluster.vq import kmeans2  # here, not at import: the run-time services never fit
    _, labels = kmeans2(X / scale, k, minit="++", seed=rng)
    return labels
