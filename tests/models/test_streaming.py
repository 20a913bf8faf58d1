"""StreamingScorer == a full forward pass over the same window, at every step."""

import numpy as np
import pytest

from lbg_net.models import forward_backward as fb
from lbg_net.models.streaming import START_PRIORS, StreamingScorer


def window_reference(model, window, prior):
    """Independent reference: batched scaled forward pass from the given prior."""
    log_b = model._emission_log_prob(window)
    return fb.log_likelihoods(prior, model.transmat_, log_b[None])[0]


def hmmlearn_window_reference(model, window, prior):
    hmm = pytest.importorskip("hmmlearn.hmm")
    ref = hmm.GMMHMM(
        model.n_components,
        model.weights_.shape[1],
        covariance_type="full",
        init_params="",
        params="",
    )
    ref.startprob_, ref.transmat_ = prior, model.transmat_
    ref.weights_, ref.means_, ref.covars_ = model.weights_, model.means_, model.covars_
    ref.n_features = model.n_features
    return ref.score(window)


@pytest.fixture
def two_models(random_model):
    rng = np.random.default_rng(1)
    big = random_model(rng, 25, 2, 8, topology="bakis", max_jump=2)
    small = random_model(rng, 7, 3, 8, topology="ergodic")
    return big, small


@pytest.mark.parametrize("start_prior", ["occupancy", "model"])
def test_fixed_prior_matches_full_forward_on_every_step(two_models, start_prior):
    big, small = two_models
    n = 5
    scorer = StreamingScorer([big, small], window=n, start_prior=start_prior)
    stream, _ = big.sample(400, random_state=2)
    stream[200:260] = small.sample(60, random_state=3)[
        0
    ]  # part of the stream only the small model explains
    for t, x in enumerate(stream):
        got = scorer.push("rig1", x)
        window = stream[max(0, t - n + 1) : t + 1]
        for j, model in enumerate((big, small)):
            prior = model.start_occupancy() if start_prior == "occupancy" else model.startprob_
            want = window_reference(model, window, prior)
            assert got[j] == pytest.approx(want, rel=1e-9, abs=1e-9), (t, j)


def test_matches_hmmlearn_on_the_window(two_models):
    big, _ = two_models
    scorer = StreamingScorer([big], window=5)
    stream, _ = big.sample(40, random_state=5)
    for t, x in enumerate(stream):
        got = scorer.push(0, x)[0]
        window = stream[max(0, t - 4) : t + 1]
        assert got == pytest.approx(
            hmmlearn_window_reference(big, window, big.start_occupancy()), rel=1e-8
        )


def test_forward_prior_is_the_conditional_likelihood_of_the_window(two_models):
    big, small = two_models
    n = 5
    scorer = StreamingScorer([big, small], window=n, start_prior="forward")
    stream, _ = big.sample(120, random_state=7)
    for t, x in enumerate(stream):
        got = scorer.push("rig", x)
        for j, model in enumerate((big, small)):
            full = window_reference(model, stream[: t + 1], model.startprob_)
            past = (
                window_reference(model, stream[: t + 1 - n], model.startprob_) if t + 1 > n else 0.0
            )
            assert got[j] == pytest.approx(full - past, rel=1e-8, abs=1e-8), (t, j)
            # and it equals a plain forward pass over the window from the reported prior
            prior = scorer.window_prior("rig")[j, : model.n_components]
            window = stream[max(0, t - n + 1) : t + 1]
            assert got[j] == pytest.approx(
                window_reference(model, window, prior), rel=1e-8, abs=1e-8
            )


def test_streams_are_independent_and_reset_restarts(two_models):
    big, small = two_models
    scorer = StreamingScorer([big, small], window=5)
    a, _ = big.sample(30, random_state=8)
    b, _ = small.sample(30, random_state=9)
    solo = StreamingScorer([big, small], window=5)
    solo_scores = [solo.push("b", x) for x in b]
    for xa, xb, want in zip(a, b, solo_scores):
        scorer.push("a", xa)
        np.testing.assert_allclose(scorer.push("b", xb), want, rtol=1e-12)
    scorer.reset("b")
    np.testing.assert_allclose(scorer.push("b", b[0]), solo_scores[0], rtol=1e-12)
    assert sorted(scorer.streams) == ["a", "b"]


def test_underflowing_window_falls_back_to_exact_renormalised_pass(random_model):
    rng = np.random.default_rng(4)
    model = random_model(rng, 4, 1, 2, topology="ergodic", spread=30.0)
    model.transmat_ = np.full((4, 4), 1e-120) + np.eye(4)
    model.transmat_ /= model.transmat_.sum(axis=1, keepdims=True)
    # every step jumps state: each transition costs ~1e-120, a 5-window ~1e-480
    stream = np.array([model.means_[k % 4, 0] for k in range(12)])
    scorer = StreamingScorer([model], window=5)
    for t, x in enumerate(stream):
        got = scorer.push(0, x)[0]
        want = window_reference(model, stream[max(0, t - 4) : t + 1], model.start_occupancy())
        assert np.isfinite(got)
        assert got == pytest.approx(want, rel=1e-9)
    assert got < -1000


def test_rejects_wrong_sample_shape(two_models):
    scorer = StreamingScorer(list(two_models), window=5)
    with pytest.raises(ValueError, match="shape"):
        scorer.push(0, np.zeros(3))


@pytest.mark.parametrize("start_prior", ["occupancy", "forward"])
def test_far_outlier_sample_is_scored_exactly(two_models, start_prior):
    """A sample whose every density underflows (≈1e4 σ away) still gets the exact, finite score."""
    big, small = two_models
    scorer = StreamingScorer([big, small], window=5, start_prior=start_prior)
    stream, _ = big.sample(20, random_state=11)
    stream[7] = stream[7] + 500.0
    for t, x in enumerate(stream):
        got = scorer.push("rig", x)
        window = stream[max(0, t - 4) : t + 1]
        for j, model in enumerate((big, small)):
            if start_prior == "forward":
                full = window_reference(model, stream[: t + 1], model.startprob_)
                past = window_reference(model, stream[: t - 4], model.startprob_) if t > 4 else 0.0
                want = full - past
            else:
                want = window_reference(model, window, model.start_occupancy())
            assert np.isfinite(got[j])
            assert got[j] == pytest.approx(want, rel=1e-8), (t, j)


def dense_log_space_reference(model, window, prior):
    """Independent exact reference: the textbook log-space forward pass (dense log-sum-exp)."""
    with np.errstate(divide="ignore"):
        return fb.forward_log(np.log(prior), np.log(model.transmat_), model._emission_log_prob(window))


def test_far_out_of_distribution_windows_stay_on_the_scaled_path_and_are_exact(two_models):
    """Windows ~40 σ from every state: P(window) is far below the smallest double, yet the
    rescaled rows never underflow, so no window needs the log-space recomputation, and every
    score equals the exact log-space pass (ours, the dense textbook one, and hmmlearn's)."""
    big, _ = two_models
    scorer = StreamingScorer([big], window=5)
    stream, _ = big.sample(30, random_state=12)
    stream = stream + 40.0
    for t, x in enumerate(stream):
        got = scorer.push("rig", x)[0]
        window = stream[max(0, t - 4) : t + 1]
        want = dense_log_space_reference(big, window, big.start_occupancy())
        assert got == pytest.approx(want, rel=1e-10)
        assert got == pytest.approx(scorer.exact_window_scores("rig")[0], rel=1e-10)
        assert got == pytest.approx(
            hmmlearn_window_reference(big, window, big.start_occupancy()), rel=1e-8
        )
    assert got < -745.0 * 5  # exp(score) underflows: a plain probability product cannot hold it
    assert scorer.log_space_steps == 0


def test_mass_below_double_range_is_recovered_exactly():
    """Left-to-right chain 0 -> 1 -> 2 (1-D, unit variances at 0, 100, 200). The first sample
    (60) makes state 0 e^-1000 less likely than state 1, i.e. it vanishes from a normalised
    row; the second (0) can only be explained by staying in state 0. The exact answer goes
    through state 0 (≈ -1800 nats); a pass that dropped it would report ≈ -5800."""
    from lbg_net.models.hmm import GMMHMM

    model = GMMHMM(3, 1, topology="bakis")
    model.startprob_ = np.array([1.0, 0.0, 0.0])
    model.transmat_ = np.array([[0.5, 0.5, 0.0], [0.0, 0.5, 0.5], [0.0, 0.0, 1.0]])
    model.weights_ = np.ones((3, 1))
    model.means_ = np.array([[[0.0]], [[100.0]], [[200.0]]])
    model.covars_ = np.ones((3, 1, 1, 1))
    prior = np.array([0.4, 0.4, 0.2])
    model.occupancy_ = prior
    scorer = StreamingScorer([model], window=5)
    stream = np.array([[60.0], [0.0], [0.0]])
    for t, x in enumerate(stream):
        got = scorer.push(0, x)[0]
        want = dense_log_space_reference(model, stream[: t + 1], prior)
        assert got == pytest.approx(want, rel=1e-12)
    assert -2000 < got < -1700
    assert scorer.log_space_steps > 0  # the rescue ran


@pytest.mark.parametrize("start_prior", START_PRIORS)
def test_push_many_equals_pushing_each_stream(two_models, start_prior):
    big, small = two_models
    one = StreamingScorer([big, small], window=5, start_prior=start_prior)
    many = StreamingScorer([big, small], window=5, start_prior=start_prior)
    a, _ = big.sample(40, random_state=13)
    b, _ = small.sample(40, random_state=14)
    c = a[::-1] + 30.0  # far out: exercises the rescue inside a batch
    for t in range(40):
        ids = ["a", "b"] if t < 10 else (["c", "a", "b"] if t % 2 else ["b", "c", "a"])
        if t == 25:
            one.reset("b")
            many.reset("b")
        X = np.array([{"a": a, "b": b, "c": c}[s][t] for s in ids])
        got = many.push_many(ids, X)
        for row, (s, x) in enumerate(zip(ids, X)):
            np.testing.assert_allclose(got[row], one.push(s, x), rtol=1e-12)
    with pytest.raises(ValueError, match="distinct"):
        many.push_many(["a", "a"], np.zeros((2, 8)))


def test_random_far_jumps_match_the_dense_log_space_pass(two_models):
    """Samples thrown ~20 σ in random directions: the best state jumps around the Bakis
    chain, rows are renormalised and rescued over and over. Every window of every stream,
    pushed alone or in a batch, still equals the dense log-space pass."""
    big, _ = two_models
    rng = np.random.default_rng(15)
    X, _ = big.sample(120, random_state=16)
    X[:100] += 20.0 * rng.normal(size=(100, 8))
    one, many = StreamingScorer([big], window=5), StreamingScorer([big], window=5)
    ids = list(range(20))
    for t in range(12):
        batch = np.array([X[(t + 7 * i) % 120] for i in ids])
        got_many = many.push_many(ids, batch)[:, 0]
        for i, x in zip(ids, batch):
            got = one.push(i, x)[0]
            window = np.array([X[(u + 7 * i) % 120] for u in range(max(0, t - 4), t + 1)])
            want = dense_log_space_reference(big, window, big.start_occupancy())
            assert got == pytest.approx(want, rel=1e-10), (t, i)
            assert got_many[i] == pytest.approx(want, rel=1e-10), (t, i)
    assert one.log_space_steps > 0 and many.log_space_steps > 0
