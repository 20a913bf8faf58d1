"""The compiled training passes (lbg_net.models.fb_kernels) against the NumPy reference
of lbg_net.models.forward_backward, on padded batches, a Bakis model, and sequences
that underflow (scale 0) or overflow (β̂ = ∞): the same numbers up to the rounding of
sums taken in another order, the same non-finite places."""

from __future__ import annotations

import numpy as np
import pytest

from lbg_net.models import forward_backward as fb
from lbg_net.models.hmm import GMMHMM


def _model(rng, k, bakis=False):
    a = rng.random((k, k)) + 0.1
    if bakis:
        a = np.triu(a) - np.triu(a, 3)
    a /= a.sum(axis=1, keepdims=True)
    pi = rng.random(k) + 0.1
    if bakis:
        pi = np.eye(k)[0]
    return pi / pi.sum(), a


@pytest.mark.parametrize("k, bakis", [(1, False), (3, False), (9, True), (30, False)])
def test_numba_passes_equal_numpy(k, bakis):
    rng = np.random.default_rng(k)
    pi, a = _model(rng, k, bakis)
    batch = fb.PaddedBatch.from_lengths(np.array([50, 17, 3]))
    log_b = batch.pad(rng.normal(0, 4, (70, k)), 0.0)
    emis, _ = fb.scaled_emissions(log_b)
    alpha, log_c = fb.forward_scaled(pi, a, emis)
    alpha_ref, log_c_ref = fb.forward_scaled(pi, a, emis, backend="numpy")
    np.testing.assert_allclose(alpha, alpha_ref, rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(log_c, log_c_ref, rtol=1e-12, atol=1e-12)
    beta = fb.backward_scaled(a, emis, log_c)
    beta_ref = fb.backward_scaled(a, emis, log_c_ref, backend="numpy")
    np.testing.assert_allclose(beta, beta_ref, rtol=1e-11, atol=1e-300)
    # the padding holds in both: β̂ is ones (up to A's row-sum rounding) at each true last step
    for n, length in enumerate(batch.lengths):
        np.testing.assert_allclose(beta[n, length - 1], 1.0, rtol=1e-12)


def test_impossible_observations_stay_non_finite_in_the_same_places():
    rng = np.random.default_rng(5)
    pi, a = _model(rng, 4)
    a[:, 3] = 0.0
    a /= a.sum(axis=1, keepdims=True)
    emis = rng.random((2, 20, 4))
    emis[1, 10] = [0.0, 0.0, 0.0, 1.0]      # only a state A never enters explains step 10
    with np.errstate(all="ignore"):
        alpha, log_c = fb.forward_scaled(pi, a, emis)
        alpha_ref, log_c_ref = fb.forward_scaled(pi, a, emis, backend="numpy")
        beta = fb.backward_scaled(a, emis, log_c)
        beta_ref = fb.backward_scaled(a, emis, log_c_ref, backend="numpy")
    assert log_c[1, 10] == -np.inf and np.isfinite(log_c[0]).all()
    for got, ref in ((alpha, alpha_ref), (log_c, log_c_ref), (beta, beta_ref)):
        assert np.array_equal(np.isfinite(got), np.isfinite(ref))
        np.testing.assert_allclose(got[np.isfinite(ref)], ref[np.isfinite(ref)], rtol=1e-11, atol=1e-300)


def test_a_fitted_hmm_is_the_same_with_either_pass(monkeypatch):
    """Baum-Welch through the compiled passes ends where the NumPy passes end."""
    rng = np.random.default_rng(2)
    X = np.concatenate([rng.normal(m, 0.3, (40, 2)) for m in (0.0, 2.0, -1.5, 0.5)])
    fits = {}
    for backend in fb.FB_BACKENDS:
        monkeypatch.setattr(fb.forward_scaled, "__defaults__", (backend,))
        monkeypatch.setattr(fb.backward_scaled, "__defaults__", (backend,))
        fits[backend] = GMMHMM(n_components=3, n_mix=1, n_iter=40, random_state=0).fit(X, [80, 80])
    np.testing.assert_allclose(fits["numba"].history_, fits["numpy"].history_, rtol=1e-10)
    np.testing.assert_allclose(fits["numba"].means_, fits["numpy"].means_, rtol=1e-8, atol=1e-10)


def test_an_unknown_backend_is_named():
    with pytest.raises(ValueError, match="backend"):
        fb.forward_scaled(np.ones(1), np.ones((1, 1)), np.ones((1, 2, 1)), backend="cuda")
