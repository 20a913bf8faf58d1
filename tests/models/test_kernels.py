"""The compiled steps (backend="numba", lbg_net.models.kernels) against the NumPy
reference steps (backend="numpy"), sample by sample: StreamingScorer.push/push_many
and HMMGMR.step/step_many on in-model, novice-like, far-out (renormalised, rescued in
log space) and 1000-sd inputs, joining/leaving/reordered streams, NaN samples.

Bound: |compiled − numpy| <= 1e-12 · max(|numpy|, 1) for scores and log weights (nats),
and <= 1e-12 · Σ_k h_k |term_k| for HMM-GMR set-points (the scale the exact-filter
tests use). The exactness against independent references (dense log-space pass,
hmmlearn, the plain exact filter) is tested in test_streaming.py and test_hmm_gmr*.py,
which run the default, compiled backend."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from lbg_net.models.hmm import GMMHMM
from lbg_net.models.hmm_gmr import WEIGHTS, HMMGMR
from lbg_net.models.streaming import START_PRIORS, StreamingScorer

BOUND = 1e-12


def assert_close_nats(got, want, where):
    got, want = np.asarray(got), np.asarray(want)
    assert np.array_equal(np.isnan(got), np.isnan(want)), where
    assert np.array_equal(np.isneginf(got), np.isneginf(want)), where
    ok = np.isfinite(want)
    err = np.abs(got[ok] - want[ok])
    assert np.all(err <= BOUND * np.maximum(np.abs(want[ok]), 1.0)), (where, err.max(initial=0.0))


@pytest.fixture
def scorer_models(random_model):
    """A 25-state x 2-component 8-D Bakis model and a 7 x 3 ergodic one (padding in K and M)."""
    rng = np.random.default_rng(21)
    return random_model(rng, 25, 2, 8, topology="bakis", max_jump=2), random_model(rng, 7, 3, 8)


def scorer_stream(big, small, seed):
    """In-model, the other model's, 20-sd random jumps (renormalised and rescued rows), 40 sd off."""
    rng = np.random.default_rng(seed)
    x = big.sample(160, random_state=seed)[0]
    x[40:70] = small.sample(30, random_state=seed + 1)[0]
    x[70:110] += 20.0 * rng.normal(size=(40, 8))
    x[110:130] += 40.0
    return x


@pytest.mark.parametrize("window", [1, 2, 5])
@pytest.mark.parametrize("start_prior", START_PRIORS)
def test_scorer_push_equals_the_numpy_step(scorer_models, start_prior, window):
    big, small = scorer_models
    ours = StreamingScorer([big, small], window=window, start_prior=start_prior)
    ref = StreamingScorer([big, small], window=window, start_prior=start_prior, backend="numpy")
    assert ours.backend == "numba"
    for t, x in enumerate(scorer_stream(big, small, 3)):
        assert_close_nats(ours.push("rig", x), ref.push("rig", x), t)
        np.testing.assert_allclose(ours.window_prior("rig"), ref.window_prior("rig"), rtol=BOUND, atol=1e-300)
    # one stream: the same pushes were renormalised and the same rows recomputed in log space
    assert ours.shifted_steps == ref.shifted_steps > 0
    assert ours.log_space_steps == ref.log_space_steps
    if window > 1:  # (one sample from the occupancy always holds its best state)
        assert ours.log_space_steps > 0


@pytest.mark.parametrize("start_prior", START_PRIORS)
def test_scorer_push_many_equals_the_numpy_step(scorer_models, start_prior):
    """Streams join, leave (reset) and come in another order every call; a batch holds
    in-model, far and rescued streams at once."""
    big, small = scorer_models
    ours = StreamingScorer([big, small], window=5, start_prior=start_prior)
    ref = StreamingScorer([big, small], window=5, start_prior=start_prior, backend="numpy")
    alone = StreamingScorer([big, small], window=5, start_prior=start_prior)
    streams = {s: scorer_stream(big, small, 10 + i) for i, s in enumerate("abcd")}
    for t in range(60):
        ids = ["a", "b"] if t < 8 else ["c", "a", "d", "b"] if t % 2 else ["b", "d", "a", "c"]
        if t == 30:
            for scorer in (ours, ref, alone):
                scorer.reset("d")
        X = np.array([streams[s][t + 60 * (s == "c")] for s in ids])
        got = ours.push_many(ids, X)
        assert_close_nats(got, ref.push_many(ids, X), t)
        for row, (s, x) in enumerate(zip(ids, X)):  # compiled: push_many is push, stream by stream
            np.testing.assert_array_equal(got[row], alone.push(s, x))
    assert ours.log_space_steps > 0


def test_scorer_nan_sample_spoils_its_windows_only_as_numpy(scorer_models):
    """A NaN sample gives NaN scores while it is in the window, in both backends, and the
    stream recovers the same scores once it has left."""
    big, small = scorer_models
    ours, ref = StreamingScorer([big, small]), StreamingScorer([big, small], backend="numpy")
    x = big.sample(20, random_state=5)[0]
    x[8, 3] = np.nan
    for t, xt in enumerate(x):
        got, want = ours.push(0, xt), ref.push(0, xt)
        assert_close_nats(got, want, t)
        assert np.all(np.isnan(got)) == (8 <= t < 13)


def test_unknown_backend_is_refused(scorer_models):
    with pytest.raises(ValueError, match="backend must be one of"):
        StreamingScorer(list(scorer_models), backend="cuda")
    with pytest.raises(ValueError, match="backend must be one of"):
        HMMGMR(skill_model(np.random.default_rng(0)), [0, 1], [2, 3], backend="cuda")


def skill_model(rng, n_states=12) -> GMMHMM:
    """A Bakis skill chain over (θ, θ̇), 2-D each (as test_hmm_gmr_batch's)."""
    model = GMMHMM(n_states, 1, topology="bakis", max_jump=1)
    model.startprob_ = np.eye(n_states)[0]
    stay = rng.uniform(0.8, 0.97, size=n_states)
    model.transmat_ = np.diag(stay) + np.diag(1 - stay[:-1], 1)
    model.transmat_[-1, -1] = 1.0
    model.weights_ = np.ones((n_states, 1))
    s = np.linspace(0, 1, n_states)[:, None]
    model.means_ = np.hstack([np.sin(3 * s), s, 3 * np.cos(3 * s), np.ones_like(s)])[:, None]
    a = rng.normal(size=(n_states, 4, 4)) * 0.1
    model.covars_ = (a @ np.swapaxes(a, 1, 2) + 0.02 * np.eye(4))[:, None]
    return model


def skill_drives(rng, model, n_streams, n_steps, scale):
    """Walks along the chain, with ``scale`` x the noise (1e3: every density underflows),
    and every fifth stream jumping back and forth along the chain (novice-like)."""
    mu = model.means_[:, 0]
    phase = np.cumsum(rng.integers(0, 2, size=(n_streams, n_steps)), axis=1) * 0.4
    k = np.minimum(phase.astype(int), len(mu) - 1)
    k[::5] = rng.integers(0, len(mu), size=k[::5].shape)
    return mu[k] + scale * rng.normal(scale=0.1, size=(n_streams, n_steps, mu.shape[1]))


def output_scale(g: HMMGMR, stream, theta, theta_dot):
    """Σ_k h_k |term_k| of θ̂ and θ̂̇ after a step (from g's weights and regressions)."""
    u = np.r_[theta_dot, theta, 1.0]
    terms = np.abs(g._gain @ u).reshape(g._K, g._dp + g._dv)
    h = g.weights_of(stream)
    return h[0] @ terms[:, : g._dp], h[-1] @ terms[:, g._dp :]


@pytest.mark.parametrize("weights", WEIGHTS)
@pytest.mark.parametrize("start_prior", ["occupancy", "model"])
@pytest.mark.parametrize("scale", [1.0, 30.0, 1e3])
def test_gmr_step_many_equals_the_numpy_step(weights, start_prior, scale):
    rng = np.random.default_rng(int(scale) + len(weights) + len(start_prior))
    model = skill_model(rng)
    ours = HMMGMR(model, [0, 1], [2, 3], weights=weights, start_prior=start_prior)
    ref = HMMGMR(model, [0, 1], [2, 3], weights=weights, start_prior=start_prior, backend="numpy")
    alone = HMMGMR(model, [0, 1], [2, 3], weights=weights, start_prior=start_prior)
    xs = skill_drives(rng, model, 6, 30, scale)
    for t in range(xs.shape[1]):
        ids = [i for i in (4, 1, 0, 5, 2, 3) if i != 2 or t >= 5][:: 1 if t % 2 else -1]
        if t == 17:
            for g in (ours, ref, alone):
                g.reset(1)
        th, thd = xs[ids, t, :2], xs[ids, t, 2:]
        got, want = ours.step_many(ids, th, thd), ref.step_many(ids, th, thd)
        for b, s in enumerate(ids):
            assert_close_nats(ours.log_weights_of(s), ref.log_weights_of(s), (t, s))
            scale_pos, scale_vel = output_scale(ref, s, th[b], thd[b])
            assert np.all(np.abs(got[0][b] - want[0][b]) <= BOUND * scale_pos + 1e-300), (t, s)
            assert np.all(np.abs(got[1][b] - want[1][b]) <= BOUND * scale_vel + 1e-300), (t, s)
            one = alone.step(s, th[b], thd[b])  # compiled step = step_many, stream by stream
            np.testing.assert_array_equal(one[0], got[0][b])
            np.testing.assert_array_equal(one[1], got[1][b])


def test_gmr_scalar_inputs_and_a_jump_along_the_chain_as_numpy():
    """1-D θ, θ̇ given as scalars; a sample beyond the last state while the belief sits
    at the first (the exact filter's tail moves it there) in both backends."""
    rng = np.random.default_rng(4)
    model = skill_model(rng)
    model.means_ = model.means_[:, :, [0, 2]]
    model.covars_ = model.covars_[:, :, [0, 2]][:, :, :, [0, 2]]
    mu = model.means_[:, 0]
    xs = np.vstack([mu[0], mu[0], mu[-1] + 3 * (mu[-1] - mu[0]), mu[-1]])
    ours = HMMGMR(model, [0], [1], weights="joint", start_prior="model")
    ref = HMMGMR(model, [0], [1], weights="joint", start_prior="model", backend="numpy")
    for t, x in enumerate(xs):
        got, want = ours.step("s", float(x[0]), float(x[1])), ref.step("s", float(x[0]), float(x[1]))
        assert got[0].shape == want[0].shape == (1,)
        scale_pos, scale_vel = output_scale(ref, "s", x[:1], x[1:])
        assert np.all(np.abs(got[0] - want[0]) <= BOUND * scale_pos), t
        assert np.all(np.abs(got[1] - want[1]) <= BOUND * scale_vel), t
        assert_close_nats(ours.log_weights_of("s"), ref.log_weights_of("s"), t)
    assert np.all(np.isfinite(got[0]))


PROBE = """
import json, numpy as np
from lbg_net.models import kernels
from lbg_net.models.streaming import StreamingScorer
from lbg_net.models.hmm import GMMHMM
m = GMMHMM(3, 1, topology="bakis")
m.startprob_, m.transmat_ = np.eye(3)[0], np.array([[.5, .5, 0], [0, .5, .5], [0, 0, 1.]])
m.weights_, m.means_, m.covars_ = np.ones((3, 1)), np.arange(3.)[:, None, None], np.ones((3, 1, 1, 1))
StreamingScorer([m]).push(0, np.zeros(1))
print(json.dumps({k.__name__: [sum(k.stats.cache_hits.values()), sum(k.stats.cache_misses.values())]
                  for k in (kernels.scorer_push, kernels.gmr_step)}))
"""


@pytest.mark.slow
def test_kernels_compile_once_then_load_from_the_cache(tmp_path):
    """A fresh process with an empty NUMBA_CACHE_DIR compiles both kernels and caches
    them there; the next process loads both from that cache and compiles nothing."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}

    def probe():
        out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=600)
        assert out.returncode == 0, out.stderr[-2000:]
        return json.loads(out.stdout.strip().splitlines()[-1])

    cold = probe()
    assert all(hits == 0 and misses > 0 for hits, misses in cold.values()), cold
    assert len(list(tmp_path.rglob("*.nbi"))) == 2
    warm = probe()
    assert all(hits > 0 and misses == 0 for hits, misses in warm.values()), warm


def test_switching_backend_between_steps_keeps_every_stream(scorer_models):
    """Both backends run on the same per-stream state: a scorer and an HMM-GMR switched
    mid-drive (far-out and rescued samples included) go on as the NumPy reference."""
    big, small = scorer_models
    switched, ref = StreamingScorer([big, small]), StreamingScorer([big, small], backend="numpy")
    for t, x in enumerate(scorer_stream(big, small, 30)):
        if t % 25 == 0:
            switched.backend = "numpy" if switched.backend == "numba" else "numba"
        assert_close_nats(switched.push("rig", x), ref.push("rig", x), t)
    rng = np.random.default_rng(31)
    model = skill_model(rng)
    g, g_ref = HMMGMR(model, [0, 1], [2, 3]), HMMGMR(model, [0, 1], [2, 3], backend="numpy")
    xs = skill_drives(rng, model, 3, 40, 30.0)
    for t in range(xs.shape[1]):
        if t % 10 == 0:
            g.backend = "numpy" if g.backend == "numba" else "numba"
        g.step_many([0, 1, 2], xs[:, t, :2], xs[:, t, 2:])
        g_ref.step_many([0, 1, 2], xs[:, t, :2], xs[:, t, 2:])
        for s in range(3):
            assert_close_nats(g.log_weights_of(s), g_ref.log_weights_of(s), (t, s))
