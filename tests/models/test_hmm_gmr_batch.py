"""HMMGMR.step_many (many streams in one vectorised step) against stepping each stream
alone and against an independent exact log-space forward filter, on ordinary windows
and on windows so far out that every emission density underflows."""

import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from lbg_net.models.hmm import GMMHMM
from lbg_net.models.hmm_gmr import HMMGMR

N_STATES, D = 12, 2  # θ and θ̇ of 2 dims each


def bakis_skill(rng, shared_cov=False) -> GMMHMM:
    """A left-to-right chain whose state means walk along a curve (a skill's phases);
    the last feature's mean is the same in every state."""
    model = GMMHMM(N_STATES, 1, topology="bakis", max_jump=1)
    model.startprob_ = np.r_[1.0, np.zeros(N_STATES - 1)]
    stay = rng.uniform(0.8, 0.97, size=N_STATES)
    A = np.diag(stay) + np.diag(1 - stay[:-1], 1)
    A[-1, -1] = 1.0
    model.transmat_ = A
    model.weights_ = np.ones((N_STATES, 1))
    s = np.linspace(0, 1, N_STATES)[:, None]
    model.means_ = np.hstack([np.sin(3 * s), s, 3 * np.cos(3 * s), np.ones_like(s)])[:, None]
    a = rng.normal(size=(N_STATES, 2 * D, 2 * D)) * 0.1
    model.covars_ = (a @ np.swapaxes(a, 1, 2) + 0.02 * np.eye(2 * D))[:, None]
    if shared_cov:  # one diagonal Σ: moving the last feature changes every density alike
        model.covars_ = np.tile(np.diag([0.03, 0.02, 0.05, 0.04]), (N_STATES, 1, 1, 1))
    return model


def exact_weights(g: HMMGMR, xs: np.ndarray) -> np.ndarray:
    """Normalised forward variable of the joint density after each sample, in log space
    throughout (scipy densities), restarting from the prior when a sample is impossible
    from the current belief — the documented behaviour. xs (T, 2D) -> (T, K)."""
    m = g.model
    with np.errstate(divide="ignore"):
        log_A, log_prior = np.log(m.transmat_), np.log(g._prior)
        la, out = None, []
        for x in xs:
            lb = np.array([multivariate_normal(m.means_[k, 0], m.covars_[k, 0]).logpdf(x) for k in range(N_STATES)])
            pred = log_prior if la is None else logsumexp(la[:, None] + log_A, axis=0)
            la = pred + lb
            if not np.isfinite(la.max()):
                la = log_prior + lb
            la = la - logsumexp(la)
            out.append(np.exp(la))
    return np.array(out)


def drives(rng, model, n_streams, n_steps, far_scale):
    """Per stream a walk along the model's means with noise; ``far_scale`` multiplies the
    offset from the demonstrations (1: ordinary, 1e3: every density underflows)."""
    mu = model.means_[:, 0]
    phase = np.cumsum(rng.integers(0, 2, size=(n_streams, n_steps)), axis=1) * 0.4
    k = np.minimum(phase.astype(int), N_STATES - 1)
    noise = rng.normal(scale=0.1, size=(n_streams, n_steps, 2 * D))
    return mu[k] + far_scale * noise


def run_both(model, xs, weights, start_prior):
    """Step the same streams one by one and batched; return both objects and outputs."""
    alone = HMMGMR(model, [0, 1], [2, 3], weights=weights, start_prior=start_prior)
    batched = HMMGMR(model, [0, 1], [2, 3], weights=weights, start_prior=start_prior)
    B, T, _ = xs.shape
    ids = [f"rig{i}" for i in range(B)]
    got, want = [], []
    for t in range(T):
        th, thd = xs[:, t, :2], xs[:, t, 2:]
        got.append(batched.step_many(ids, th, thd))
        want.append([alone.step(s, th[b], thd[b]) for b, s in enumerate(ids)])
        for b, s in enumerate(ids):
            np.testing.assert_allclose(batched.weights_of(s), alone.weights_of(s), rtol=1e-10, atol=1e-12)
            np.testing.assert_allclose(got[-1][0][b], want[-1][b][0], rtol=1e-10, atol=1e-10)
            np.testing.assert_allclose(got[-1][1][b], want[-1][b][1], rtol=1e-10, atol=1e-10)
    return alone, batched, ids


@pytest.mark.parametrize("weights", ["joint", "input"])
@pytest.mark.parametrize("start_prior", ["occupancy", "model"])
@pytest.mark.parametrize("far_scale", [1.0, 30.0, 1e3])
def test_batched_equals_per_stream(weights, start_prior, far_scale):
    rng = np.random.default_rng(int(far_scale) + len(weights))
    model = bakis_skill(rng)
    xs = drives(rng, model, 8, 25, far_scale)
    _, batched, _ = run_both(model, xs, weights, start_prior)
    if far_scale == 1e3:  # every density underflows: the shifted filter copes without log space
        assert batched.log_space_rows < xs.shape[0] * xs.shape[1] * (1 + (weights == "input"))


def batched_weights(g: HMMGMR, xs: np.ndarray) -> np.ndarray:
    """Joint weights of every stream after each step_many, (B, T, K)."""
    ids = [f"rig{i}" for i in range(len(xs))]
    weights = []
    for t in range(xs.shape[1]):
        g.step_many(ids, xs[:, t, :2], xs[:, t, 2:])
        weights.append([g.weights_of(s)[0] for s in ids])
    return np.array(weights).transpose(1, 0, 2)


@pytest.mark.parametrize("far_scale", [1.0, 10.0])
def test_batched_matches_exact_log_space_forward(far_scale):
    """Joint weights of every stream equal the exact forward variable (10x the noise:
    densities down to ~1e-150, beliefs with tails far below 1e-100)."""
    rng = np.random.default_rng(5 + int(far_scale))
    model = bakis_skill(rng)
    xs = drives(rng, model, 6, 25, far_scale)
    g = HMMGMR(model, [0, 1], [2, 3])
    weights = batched_weights(g, xs)
    for b in range(len(xs)):
        np.testing.assert_allclose(weights[b], exact_weights(g, xs[b]), atol=1e-9)


def test_every_density_underflowing_costs_no_log_space_and_stays_exact():
    """Windows 200 σ off in a feature every state shares: every density is below 1e-300
    (exp(-20000)), the ratios between states are those of the window without the offset.
    The shifted filter needs no log-space redo and gives the exact forward variable."""
    rng = np.random.default_rng(9)
    model = bakis_skill(rng, shared_cov=True)
    near = drives(rng, model, 6, 25, 1.0)
    far = near.copy()
    far[:, :, 3] += 200 * np.sqrt(0.04)
    m = model
    worst = max(multivariate_normal(m.means_[k, 0], m.covars_[k, 0]).logpdf(x)
                for k in range(N_STATES) for x in far.reshape(-1, 2 * D))
    assert worst < np.log(1e-300)
    g = HMMGMR(model, [0, 1], [2, 3])
    weights = batched_weights(g, far)
    assert g.log_space_rows == 0
    for b in range(len(far)):
        np.testing.assert_allclose(weights[b], exact_weights(g, near[b]), atol=1e-9)
        np.testing.assert_allclose(weights[b], exact_weights(g, far[b]), atol=1e-9)
    g2 = HMMGMR(model, [0, 1], [2, 3])
    np.testing.assert_allclose(batched_weights(g2, near), weights, atol=1e-9)


def test_far_jump_on_the_chain_restarts_from_the_prior_in_both_paths():
    """A sample at the last state while the belief sits at the first: impossible under a
    Bakis chain started from π (no mass beyond the first states), so the filter restarts
    from the prior instead of returning NaN — in both paths, as the exact filter does."""
    rng = np.random.default_rng(11)
    model = bakis_skill(rng)
    mu = model.means_[:, 0]
    beyond = mu[-1] + 3 * (mu[-1] - mu[0])  # past the last state, away from the first ones
    xs = np.stack([np.vstack([mu[0], mu[0], beyond, mu[-1]]), np.vstack([mu[0]] * 4)])
    alone, batched, ids = run_both(model, xs, "joint", "model")
    assert batched.log_space_rows >= 1
    np.testing.assert_allclose(batched.weights_of(ids[0])[0], exact_weights(batched, xs[0])[-1], atol=1e-9)
    assert np.all(np.isfinite(batched.step_many(ids, xs[:, -1, :2], xs[:, -1, 2:])[0]))


def test_streams_join_leave_and_reorder():
    """New streams start from the prior next to running ones; a reset stream restarts;
    the order of streams in a call does not matter."""
    rng = np.random.default_rng(3)
    model = bakis_skill(rng)
    xs = drives(rng, model, 4, 12, 5.0)
    alone = HMMGMR(model, [0, 1], [2, 3])
    batched = HMMGMR(model, [0, 1], [2, 3])
    for t in range(12):
        ids = [i for i in (3, 1, 0, 2) if i != 2 or t >= 5][:: 1 if t % 2 else -1]
        if t == 7:
            alone.reset(1)
            batched.reset(1)
        th = np.array([xs[i, t, :2] for i in ids])
        thd = np.array([xs[i, t, 2:] for i in ids])
        got = batched.step_many(ids, th, thd)
        for b, i in enumerate(ids):
            want = alone.step(i, th[b], thd[b])
            np.testing.assert_allclose(got[0][b], want[0], rtol=1e-10, atol=1e-10)
            np.testing.assert_allclose(got[1][b], want[1], rtol=1e-10, atol=1e-10)


def test_step_many_rejects_repeated_streams():
    model = bakis_skill(np.random.default_rng(0))
    g = HMMGMR(model, [0, 1], [2, 3])
    with pytest.raises(ValueError, match="distinct"):
        g.step_many(["a", "a"], np.zeros((2, 2)), np.zeros((2, 2)))
