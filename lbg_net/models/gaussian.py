"""Full-covariance Gaussian mixture emissions, evaluated with precomputed factors.

Every mixture component g = (state k, component m) is stored as a precision
Cholesky factor ``U_g`` with ``Σ_g⁻¹ = U_g U_gᵀ``; the squared Mahalanobis
distance of a row ``x`` is then ``‖x U_g − μ_g U_g‖²``. Stacking all ``U_g``
side by side turns the evaluation of every component on every sample into a
single BLAS matrix product, which is what makes both training and the
streaming scorer fast.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LOG_2PI = float(np.log(2.0 * np.pi))


def floor_covariances(covars: np.ndarray, floor) -> np.ndarray:
    """The nearest covariances ⪰ F = diag(floor): eigenvalue clipping in F's metric.

    covars: (..., D, D) symmetric; floor: a scalar or per-feature (D,) array of
    variances (feature units²). Returns an array of the same shape: with
    S = F^-½ Σ F^-½, the eigenvalues of S clipped at 1, mapped back (for a scalar
    floor: Σ's eigenvalues clipped at ``floor``). Covariances already ⪰ F are
    returned unchanged.

    Why clipping rather than adding ``F``: for a Gaussian with scatter matrix Σ,
    the maximiser of the likelihood over {Σ' : Σ' ⪰ F} is F^½ clip(S) F^½ (in
    the coordinates x F^-½ the constraint is Σ' ⪰ I, where the maximiser keeps
    the eigenvectors and clips the eigenvalues at 1). So the floored M-step is
    still an exact (constrained) maximisation and EM stays monotone, which an
    additive regulariser would not guarantee; and a floor proportional to each
    feature's variance makes the fit equivariant under rescaling the features.
    """
    covars = 0.5 * (covars + np.swapaxes(covars, -1, -2))
    s = np.sqrt(np.broadcast_to(np.asarray(floor, dtype=float), covars.shape[-1:]))
    metric = s[:, None] * s  # F^½ (·) F^½ elementwise, F diagonal
    eigval, eigvec = np.linalg.eigh(covars / metric)
    if np.all(eigval >= 1.0):
        return covars
    eigval = np.maximum(eigval, 1.0)
    out = (eigvec * eigval[..., None, :]) @ np.swapaxes(eigvec, -1, -2) * metric
    return 0.5 * (out + np.swapaxes(out, -1, -2))


def precision_cholesky(covars: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Precision Cholesky factors and log-determinants.

    covars: (G, D, D) positive definite. Returns ``prec_chol`` (G, D, D) with
    ``Σ⁻¹ = U Uᵀ`` (U upper triangular) and ``log_det`` (G,) = log |Σ|.
    Raises ``np.linalg.LinAlgError`` if a covariance is not positive definite.
    """
    chol = np.linalg.cholesky(covars)
    eye = np.broadcast_to(np.eye(covars.shape[-1]), covars.shape)
    inv_chol = np.linalg.solve(chol, eye)  # L⁻¹, lower triangular
    prec_chol = np.swapaxes(inv_chol, -1, -2)
    log_det = 2.0 * np.log(np.diagonal(chol, axis1=-2, axis2=-1)).sum(-1)
    return prec_chol, log_det


@dataclass(frozen=True)
class StackedGaussians:
    """G Gaussians in the stacked form used for batched evaluation.

    ``proj``: (D, G·D) the precision Cholesky factors side by side;
    ``offset``: (G·D,) the projected means; ``log_const``: (G,) log weight plus
    log normaliser (−inf for padding components that must never fire).
    """

    proj: np.ndarray
    offset: np.ndarray
    log_const: np.ndarray
    n_dims: int

    @classmethod
    def build(
        cls, means: np.ndarray, covars: np.ndarray, log_weights: np.ndarray
    ) -> StackedGaussians:
        """means (G, D), covars (G, D, D), log_weights (G,)."""
        n_comp, n_dims = means.shape
        prec_chol, log_det = precision_cholesky(covars)
        proj = np.ascontiguousarray(
            np.transpose(prec_chol, (1, 0, 2)).reshape(n_dims, n_comp * n_dims)
        )
        offset = np.einsum("gd,gde->ge", means, prec_chol).reshape(-1)
        log_const = log_weights - 0.5 * (n_dims * LOG_2PI + log_det)
        return cls(proj, offset, log_const, n_dims)

    def log_prob(self, X: np.ndarray) -> np.ndarray:
        """Weighted component log-densities. X (T, D) -> (T, G)."""
        y = X @ self.proj
        y -= self.offset
        y *= y
        maha = y.reshape(X.shape[0], -1, self.n_dims).sum(-1)
        return self.log_const - 0.5 * maha


def logsumexp(a: np.ndarray, axis: int) -> np.ndarray:
    """log Σ exp along ``axis``; −inf where every term is −inf."""
    amax = np.max(a, axis=axis, keepdims=True)
    amax = np.where(np.isfinite(amax), amax, 0.0)
    with np.errstate(divide="ignore"):
        out = np.log(np.sum(np.exp(a - amax), axis=axis, keepdims=True)) + amax
    return np.squeeze(out, axis=axis)


def quadratic_form_weights(means: np.ndarray, covars: np.ndarray, log_w: np.ndarray) -> np.ndarray:
    """Rows w_g with log(w_g N_g(x)) = w_g · vec(z zᵀ), z = [x, 1]; shape (G, (D + 1)²).

    means (G, D), covars (G, D, D), log_w (G,) (−inf marks padding components).
    log N = −½ (D log 2π + log|Σ| + xᵀPx − 2 μᵀPx + μᵀPμ), P = Σ⁻¹ = U Uᵀ: the
    quadratic terms sit in the (D, D) block of z zᵀ, the linear ones in its last
    column, the constant in its corner. One matrix-vector product with
    :func:`outer_features` then evaluates every component on a sample, which is
    what the per-sample hot paths use. Expand around a centre close to the data
    (pass means − centre, evaluate x − centre) to keep the terms small.
    """
    n_comp, D = means.shape
    prec_chol, log_det = precision_cholesky(covars)
    prec = prec_chol @ np.swapaxes(prec_chol, -1, -2)
    p_mu = np.einsum("gij,gj->gi", prec, means)
    with np.errstate(invalid="ignore"):
        const = log_w - 0.5 * (D * LOG_2PI + log_det + np.einsum("gi,gi->g", means, p_mu))
    quad = np.zeros((n_comp, D + 1, D + 1))
    quad[:, :D, :D] = -0.5 * prec
    quad[:, :D, D] = p_mu
    quad[:, D, D] = const
    quad = quad.reshape(n_comp, -1)
    # Padding components: a finite, very negative constant keeps the matvec NaN-free.
    pad = ~np.isfinite(const)
    quad[pad] = 0.0
    quad[pad, -1] = -1e300
    return quad


def outer_features(z: np.ndarray) -> np.ndarray:
    """vec(z zᵀ) of each row of z (T, D + 1) whose last column is 1 -> (T, (D + 1)²)."""
    return (z[:, :, None] * z[:, None, :]).reshape(len(z), -1)
