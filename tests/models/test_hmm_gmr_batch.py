"""HMMGMR.step_many (many streams in one vectorised step) against stepping each stream
alone and against an independent exact log-space forward filter and GMR, for every
weighting, on expert, novice, far-out and 1000-sigma drives."""

import functools
import zlib

import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from lbg_net.models.hmm import GMMHMM
from lbg_net.models.hmm_gmr import BACKENDS, WEIGHTS, HMMGMR
from lbg_net.models.synthetic import steering_demos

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


def exact_filter(g: HMMGMR, xs: np.ndarray):
    """The HMM-GMR of ``g``'s model, weighting and prior, written plainly: per-state
    densities by scipy, the forward variable in log space throughout (a dense
    log-sum-exp over predecessors), restarting from the prior when a sample is
    impossible from the current belief (the documented behaviour), and eq. 21-22
    per state. xs (T, F) -> log weights (T, rows, K), θ̂ (T, dθ), θ̂̇ (T, dθ̇), and
    the scale Σ_k h_k |term_k| of each output, for relative tolerances."""
    m, p, v = g.model, np.array(g.theta_dims), np.array(g.theta_dot_dims)
    mu, cov = m.means_[:, 0], m.covars_[:, 0]
    inputs = {"thesis": [p], "joint": [np.r_[p, v]], "input": [v, p]}[g.weights]
    K = m.n_components
    with np.errstate(divide="ignore"):
        log_A = np.log(m.transmat_)
        log_prior = np.log(m.start_occupancy() if g.start_prior == "occupancy" else m.startprob_)
    la = [None] * len(inputs)
    dists = [[multivariate_normal(mu[k, dims], cov[k][np.ix_(dims, dims)]) for k in range(K)] for dims in inputs]
    out_w, out_pos, out_vel, scale_pos, scale_vel = [], [], [], [], []
    for x in xs:
        for r, dims in enumerate(inputs):
            lb = np.array([dist.logpdf(x[dims]) for dist in dists[r]])
            with np.errstate(divide="ignore"):
                pred = log_prior if la[r] is None else logsumexp(la[r][:, None] + log_A, axis=0)
            a = pred + lb
            if not np.isfinite(a.max()):
                a = log_prior + lb
            la[r] = a - logsumexp(a)
        pos = np.array([mu[k, p] + cov[k][np.ix_(p, v)] @ np.linalg.solve(cov[k][np.ix_(v, v)], x[v] - mu[k, v])
                        for k in range(K)])
        vel = np.array([mu[k, v] + cov[k][np.ix_(v, p)] @ np.linalg.solve(cov[k][np.ix_(p, p)], x[p] - mu[k, p])
                        for k in range(K)])
        h_pos, h_vel = np.exp(la[0]), np.exp(la[-1])
        out_w.append(np.array(la))
        out_pos.append(h_pos @ pos)
        out_vel.append(h_vel @ vel)
        scale_pos.append(h_pos @ np.abs(pos))
        scale_vel.append(h_vel @ np.abs(vel))
    return np.array(out_w), np.array(out_pos), np.array(out_vel), np.array(scale_pos), np.array(scale_vel)


def exact_weights(g: HMMGMR, xs: np.ndarray) -> np.ndarray:
    """Normalised exact forward variable of row 0 after each sample, (T, K)."""
    return np.exp(exact_filter(g, xs)[0][:, 0])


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


@pytest.mark.parametrize("weights", WEIGHTS)
@pytest.mark.parametrize("start_prior", ["occupancy", "model"])
@pytest.mark.parametrize("far_scale", [1.0, 30.0, 1e3])
def test_batched_equals_per_stream(weights, start_prior, far_scale):
    rng = np.random.default_rng(int(far_scale) + len(weights))
    model = bakis_skill(rng)
    xs = drives(rng, model, 8, 25, far_scale)
    run_both(model, xs, weights, start_prior)


def batched_weights(g: HMMGMR, xs: np.ndarray) -> np.ndarray:
    """Row-0 weights of every stream after each step_many, (B, T, K)."""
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
    g = HMMGMR(model, [0, 1], [2, 3], weights="joint")
    weights = batched_weights(g, xs)
    for b in range(len(xs)):
        np.testing.assert_allclose(weights[b], exact_weights(g, xs[b]), atol=1e-9)


def test_every_density_underflowing_costs_no_log_space_and_stays_exact():
    """Windows 200 σ off in a feature every state shares: every density is below 1e-300
    (exp(-20000)), the ratios between states are those of the window without the offset:
    the filter gives the exact forward variable, the same as without the offset."""
    rng = np.random.default_rng(9)
    model = bakis_skill(rng, shared_cov=True)
    near = drives(rng, model, 6, 25, 1.0)
    far = near.copy()
    far[:, :, 3] += 200 * np.sqrt(0.04)
    m = model
    worst = max(multivariate_normal(m.means_[k, 0], m.covars_[k, 0]).logpdf(x)
                for k in range(N_STATES) for x in far.reshape(-1, 2 * D))
    assert worst < np.log(1e-300)
    g = HMMGMR(model, [0, 1], [2, 3], weights="joint")
    weights = batched_weights(g, far)
    for b in range(len(far)):
        np.testing.assert_allclose(weights[b], exact_weights(g, near[b]), atol=1e-9)
        np.testing.assert_allclose(weights[b], exact_weights(g, far[b]), atol=1e-9)
    g2 = HMMGMR(model, [0, 1], [2, 3], weights="joint")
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
    np.testing.assert_allclose(batched.weights_of(ids[0])[0], exact_weights(batched, xs[0])[-1], atol=1e-9)
    assert np.all(np.isfinite(batched.step_many(ids, xs[:, -1, :2], xs[:, -1, 2:])[0]))


def _batched_equals_alone(xs, model, ids_at, reset_at: int, steps: int) -> None:
    """step_many over ``ids_at(t)`` equals stepping each stream alone, stream 1 reset at
    ``reset_at`` in both."""
    alone = HMMGMR(model, [0, 1], [2, 3], weights="input")
    batched = HMMGMR(model, [0, 1], [2, 3], weights="input")
    for t in range(steps):
        ids = ids_at(t)
        if t == reset_at:
            alone.reset(1)
            batched.reset(1)
        th = np.array([xs[i, t, :2] for i in ids])
        thd = np.array([xs[i, t, 2:] for i in ids])
        got = batched.step_many(ids, th, thd)
        for b, i in enumerate(ids):
            want = alone.step(i, th[b], thd[b])
            np.testing.assert_allclose(got[0][b], want[0], rtol=1e-10, atol=1e-10)
            np.testing.assert_allclose(got[1][b], want[1], rtol=1e-10, atol=1e-10)


def test_streams_join_leave_and_reorder():
    """New streams start from the prior next to running ones; a reset stream restarts;
    the order of streams in a call does not matter."""
    rng = np.random.default_rng(3)
    model = bakis_skill(rng)
    xs = drives(rng, model, 4, 12, 5.0)
    _batched_equals_alone(xs, model, lambda t: [i for i in (3, 1, 0, 2) if i != 2 or t >= 5][:: 1 if t % 2 else -1],
                          reset_at=7, steps=12)


def test_a_repeated_batch_keeps_its_streams_through_resets_and_in_place_edits():
    """The same id list every cycle (the cached path): a reset stream still restarts from
    the prior, and a list the caller edits in place is looked up anew."""
    rng = np.random.default_rng(4)
    model = bakis_skill(rng)
    xs = drives(rng, model, 3, 14, 5.0)
    ids = [0, 1, 2]

    def same_list(t: int) -> list[int]:
        if t == 10:
            ids.reverse()   # the same object, other order
        return ids

    _batched_equals_alone(xs, model, same_list, reset_at=7, steps=14)


def test_step_many_rejects_repeated_streams():
    model = bakis_skill(np.random.default_rng(0))
    g = HMMGMR(model, [0, 1], [2, 3])
    with pytest.raises(ValueError, match="distinct"):
        g.step_many(["a", "a"], np.zeros((2, 2)), np.zeros((2, 2)))


@functools.cache
def steering_skill() -> GMMHMM:
    """A trained 20-state Bakis HMM over (θ, θ̇) of synthetic steering demonstrations."""
    return GMMHMM(20, 1, topology="bakis", n_iter=30, random_state=0).fit(steering_demos(8, seed=0))


def skill_drives(kind: str, n_streams: int, n_steps: int, rng, demo_model: GMMHMM, chain: bool):
    """(n_streams, n_steps, F) drives of an ``expert`` (held-out demonstrations or a walk
    along the chain), a ``novice`` (5x the noise, phase jumping back and forth), ``far``
    (30 sd off) and ``1000sd`` (every density underflows, e^-500000 and below)."""
    if chain:
        base = drives(rng, demo_model, n_streams, n_steps, 1.0)
    else:
        demos = steering_demos(n_streams, seed=int(rng.integers(1, 1000)))
        base = np.stack([d[:n_steps] for d in demos])
    sd = np.sqrt(np.diagonal(demo_model.covars_[:, 0], axis1=1, axis2=2).mean(axis=0))
    if kind == "expert":
        return base
    if kind == "novice":
        back = base[:, rng.permutation(n_steps)] if not chain else base[:, ::-1]
        mix = np.where(rng.random((n_streams, n_steps, 1)) < 0.3, back, base)
        return mix + 5 * sd * rng.standard_normal(base.shape)
    factor = {"far": 30.0, "1000sd": 1000.0}[kind]
    return base + factor * sd * rng.standard_normal(base.shape)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("weights", WEIGHTS)
@pytest.mark.parametrize("drive", ["expert", "novice", "far", "1000sd"])
@pytest.mark.parametrize("skill", ["chain", "steering"])
def test_setpoints_equal_the_exact_log_space_filter(weights, drive, skill, backend):
    """θ̂ and θ̂̇ of step_many (and so of step, its wrapper) equal the plain exact filter to
    1e-9 relative (of Σ_k h_k |term_k|), and so do the log weights of every state that
    holds more than e^-700 of the belief (far below what a double belief can hold)."""
    rng = np.random.default_rng(zlib.crc32(f"{weights} {drive} {skill}".encode()))
    if skill == "chain":
        model, pd, vd = bakis_skill(rng), [0, 1], [2, 3]
    else:
        model, pd, vd = steering_skill(), [0], [1]
    xs = skill_drives(drive, 4, 30, rng, model, skill == "chain")
    g = HMMGMR(model, pd, vd, weights=weights, backend=backend)
    ids = [f"rig{i}" for i in range(len(xs))]
    got_pos, got_vel, got_w = [], [], []
    for t in range(xs.shape[1]):
        a, b = g.step_many(ids, xs[:, t][:, pd], xs[:, t][:, vd])
        got_pos.append(a)
        got_vel.append(b)
        got_w.append([g.log_weights_of(s) for s in ids])
    got_pos, got_vel, got_w = (np.array(v).swapaxes(0, 1) for v in (got_pos, got_vel, got_w))
    tiny = 0
    for s in range(len(xs)):
        log_w, pos, vel, scale_pos, scale_vel = exact_filter(g, xs[s])
        assert np.all(np.abs(got_pos[s] - pos) <= 1e-9 * scale_pos + 1e-300)
        assert np.all(np.abs(got_vel[s] - vel) <= 1e-9 * scale_vel + 1e-300)
        held = log_w > -700
        np.testing.assert_allclose(got_w[s][held], log_w[held], rtol=1e-9, atol=1e-9)
        assert np.array_equal(np.isneginf(got_w[s]), np.isneginf(log_w))
        tiny += int(np.sum(log_w < np.log(1e-308)))
    if drive in ("far", "1000sd"):
        assert tiny > 0  # the drive does put belief mass below the double range


def test_belief_mass_below_double_range_decides_a_later_step():
    """A Bakis chain of states 10 sd apart. After 300 samples at the first state, state k
    holds ~e^(-50 k²) of the belief (the last ones e^-6000, far below the double range).
    A sample 60 spacings beyond the last state is then explained e^+1000s better by the
    last state than by any earlier one: the exact filter moves there. A belief held in
    doubles (the filter before this change) had zeroed every state beyond the fourth
    and put the weight on the fourth."""
    model = GMMHMM(N_STATES, 1, topology="bakis")
    model.startprob_ = np.eye(N_STATES)[0]
    model.transmat_ = np.diag(np.full(N_STATES, 0.9)) + np.diag(np.full(N_STATES - 1, 0.1), 1)
    model.transmat_[-1, -1] = 1.0
    model.weights_ = np.ones((N_STATES, 1))
    model.means_ = np.zeros((N_STATES, 1, 2 * D))
    model.means_[:, 0, 0] = np.arange(N_STATES)
    model.covars_ = np.tile(0.01 * np.eye(2 * D), (N_STATES, 1, 1, 1))
    mu = model.means_[:, 0]
    xs = np.vstack([np.repeat(mu[:1], 300, axis=0), mu[-1] + 60 * (mu[1] - mu[0])])
    g = HMMGMR(model, [0, 1], [2, 3], weights="joint", start_prior="model")
    for x in xs[:-1]:
        g.step("s", x[:2], x[2:])
    held = g.log_weights_of("s")[0]
    assert np.all(np.isfinite(held)) and held[-1] < -5000  # held, far below the double range
    theta_hat, _ = g.step("s", xs[-1, :2], xs[-1, 2:])
    log_w, pos, _, scale, _ = exact_filter(g, xs)
    assert np.exp(log_w[-1, 0, -1]) > 0.999 and np.exp(g.log_weights_of("s")[0, -1]) > 0.999
    assert np.all(np.abs(theta_hat - pos[-1]) <= 1e-9 * scale[-1])
    assert np.all(np.exp(held[4:]) == 0)  # what a double belief can no longer hold
