"""HCRF: exact marginalisation, analytic gradient, gesture separation, windowed similarity."""

import itertools

import numpy as np
import pytest

from lbg_net.models.hcrf import HCRF, HCRFWindowScorer
from lbg_net.models.synthetic import gestures


def small_problem(seed=0, n_hidden=3, n_labels=3, n_dims=2):
    rng = np.random.default_rng(seed)
    seqs = [rng.normal(size=(int(rng.integers(1, 6)), n_dims)) for _ in range(12)]
    y = rng.integers(0, n_labels, size=12)
    y[:n_labels] = np.arange(n_labels)
    model = HCRF(n_hidden=n_hidden, sigma2=2.0)
    model.classes_, labels = np.unique(y, return_inverse=True)
    model.feature_mean_, model.feature_scale_ = np.zeros(n_dims), np.ones(n_dims)
    batches, _ = model._batches(seqs, labels)
    theta = rng.normal(size=sum(int(np.prod(s)) for s in model._shapes()))
    return model, seqs, labels, batches, theta


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gradient_matches_finite_differences(seed):
    model, _, _, batches, theta = small_problem(seed)
    _value, grad = model._objective(theta, batches)
    eps = 1e-6
    numeric = np.empty_like(theta)
    for i in range(len(theta)):
        step = np.zeros_like(theta)
        step[i] = eps
        numeric[i] = (
            model._objective(theta + step, batches)[0] - model._objective(theta - step, batches)[0]
        ) / (2 * eps)
    assert np.linalg.norm(grad - numeric) / np.linalg.norm(numeric) < 1e-5


def test_marginalisation_equals_brute_force_enumeration():
    model, seqs, _, _, theta = small_problem(3)
    W, lam, tau = model._unpack(theta)
    model.obs_weights_, model.label_weights_, model.trans_weights_ = W, lam, tau
    got = model.predict_log_proba(seqs)
    for seq, row in zip(seqs, got):
        phi = model._phi(seq)
        scores = []
        for y in range(lam.shape[0]):
            paths = itertools.product(range(lam.shape[1]), repeat=len(seq))
            psi = [
                sum(phi[t] @ W[s[t]] + lam[y, s[t]] for t in range(len(seq)))
                + sum(tau[y, s[t - 1], s[t]] for t in range(1, len(seq)))
                for s in paths
            ]
            scores.append(np.logaddexp.reduce(psi))
        scores = np.array(scores)
        np.testing.assert_allclose(
            row, scores - np.logaddexp.reduce(scores), rtol=1e-10, atol=1e-10
        )


def test_extreme_weights_fall_back_to_log_space_exactly():
    model, _seqs, _, batches, theta = small_problem(4)
    big = theta * 300.0  # potentials of ~1e3: the scaled pass underflows
    value, grad = model._objective(big, batches)
    assert np.isfinite(value) and np.all(np.isfinite(grad))
    W, lam, tau = model._unpack(big)
    for batch in batches:
        fast = model._log_partition(batch, W / 300, lam / 300, tau / 300, need_grad=False)[0]
        u = (batch.phi @ (W / 300).T)[None] + (lam / 300)[:, None, None, :]
        slow = model._log_partition_log_space(u, tau / 300, batch.mask, need_grad=False)[0]
        np.testing.assert_allclose(fast, slow, rtol=1e-10)
    eps = 1e-5  # gradient still right on the log-space path
    i = len(theta) - 1
    step = np.zeros_like(theta)
    step[i] = eps
    numeric = (
        model._objective(big + step, batches)[0] - model._objective(big - step, batches)[0]
    ) / (2 * eps)
    assert grad[i] == pytest.approx(numeric, rel=1e-4, abs=1e-6)


@pytest.fixture(scope="module")
def gesture_model():
    train, y_train = gestures(6, seed=0)
    model = HCRF(n_hidden=5, sigma2=10.0, max_iter=60, random_state=0).fit(train, y_train)
    return model


def test_separates_synthetic_gestures(gesture_model):
    test, y_test = gestures(10, seed=1)
    accuracy = np.mean(gesture_model.predict(test) == np.array(y_test))
    print(f"HCRF gesture accuracy: {accuracy:.3f}")
    assert accuracy >= 0.90
    assert np.all(np.diff(gesture_model.history_) >= -1e-6 * np.abs(gesture_model.history_[1:]))
    proba = gesture_model.predict_proba(test)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)


def test_window_scorer_equals_batch_scoring_and_similarity_is_max(gesture_model):
    stream, _ = gestures(1, seed=5)
    x = np.concatenate(stream[:2])
    scorer = HCRFWindowScorer(gesture_model, window=5)
    for t in range(len(x)):
        got = scorer.push("rig", x[t])
        window = x[max(0, t - 4) : t + 1]
        np.testing.assert_allclose(got, gesture_model.predict_log_proba([window])[0], rtol=1e-12)
        assert gesture_model.similarity(window) == pytest.approx(got.max())


def test_window_scorer_falls_back_exactly_when_a_label_underflows():
    model, seqs, _, _, theta = small_problem(6)
    W, lam, tau = model._unpack(theta * 200.0)  # labels differ by ~1e3 in log-potential
    model.obs_weights_, model.label_weights_, model.trans_weights_ = W, lam, tau
    scorer = HCRFWindowScorer(model, window=4)
    x = np.concatenate(seqs)
    for t in range(len(x)):
        got = scorer.push(0, x[t])
        want = model.predict_log_proba([x[max(0, t - 3) : t + 1]])[0]
        assert np.all(np.isfinite(got))
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


def test_padding_is_exact():
    """A sequence scored alone equals the same sequence padded inside a batch of longer ones."""
    model, _, _, _, theta = small_problem(7)
    model.obs_weights_, model.label_weights_, model.trans_weights_ = model._unpack(theta)
    rng = np.random.default_rng(8)
    short = rng.normal(size=(4, 2))
    longer = [rng.normal(size=(5, 2)), rng.normal(size=(6, 2))]  # same bucket as 4 (ratio <= 1.5)
    alone = model.predict_log_proba([short])[0]
    batched = model.predict_log_proba([longer[0], short, longer[1]])[1]
    np.testing.assert_allclose(batched, alone, rtol=1e-12)
    value_alone, grad_alone = model._objective(theta, model._batches([short], np.array([1]))[0])
    both = model._batches([short] + longer, np.array([1, 0, 2]))[0]
    assert len(both) == 1 and both[0].mask.sum() == 15
    rest = model._batches(longer, np.array([0, 2]))[0]
    value_both, grad_both = model._objective(theta, both)
    value_rest, grad_rest = model._objective(theta, rest)
    penalty = 0.5 * theta @ theta / model.sigma2  # counted once per call
    assert value_both == pytest.approx(value_alone + value_rest - penalty, rel=1e-10)
    np.testing.assert_allclose(
        grad_both, grad_alone + grad_rest - theta / model.sigma2, rtol=1e-8, atol=1e-10
    )
