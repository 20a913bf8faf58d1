"""GMMHMM: equality with hmmlearn, Baum-Welch recovery, Bakis zeros, floor, BIC."""

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from lbg_net.models.bic import select_n_states
from lbg_net.models.hmm import GMMHMM

hmmlearn_hmm = pytest.importorskip("hmmlearn.hmm")

PARAMS = ("startprob_", "transmat_", "weights_", "means_", "covars_")


def to_hmmlearn(model):
    ref = hmmlearn_hmm.GMMHMM(
        model.n_components, model.n_mix, covariance_type="full", init_params="", params=""
    )
    for name in PARAMS:
        setattr(ref, name, getattr(model, name).copy())
    ref.n_features = model.n_features
    return ref


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("topology", ["ergodic", "bakis"])
def test_score_and_viterbi_equal_hmmlearn(random_model, seed, topology):
    rng = np.random.default_rng(seed)
    n_states, n_mix, n_dims = rng.integers(2, 7), rng.integers(1, 4), rng.integers(1, 5)
    model = random_model(rng, n_states, n_mix, n_dims, topology=topology, max_jump=2)
    ref = to_hmmlearn(model)
    if topology == "bakis":  # sequences the model can produce (random ones may be impossible)
        parts = [model.sample(int(n), random_state=rng)[0] for n in rng.integers(5, 60, size=3)]
        X, lengths = np.concatenate(parts), [len(p) for p in parts]
    else:
        lengths = list(rng.integers(1, 60, size=4))
        X = rng.normal(size=(sum(lengths), n_dims)) * 2.0
    ours, theirs = model.score(X, lengths), ref.score(X, lengths)
    assert ours == pytest.approx(theirs, rel=1e-8)
    per_seq = model.score_sequences(X, lengths)
    starts = np.cumsum([0] + lengths[:-1])
    for s, n, value in zip(starts, lengths, per_seq):
        assert value == pytest.approx(ref.score(X[s : s + n]), rel=1e-8)
    logp, path = model.decode(X, lengths)
    ref_logp, ref_path = ref.decode(X, lengths, algorithm="viterbi")
    assert logp == pytest.approx(ref_logp, rel=1e-8)
    np.testing.assert_array_equal(path, ref_path)


def test_fitted_parameters_load_into_hmmlearn(random_model):
    rng = np.random.default_rng(3)
    truth = random_model(rng, 3, 2, 2, topology="ergodic")
    X, _ = truth.sample(600, random_state=4)
    model = GMMHMM(3, 2, topology="ergodic", n_iter=10, random_state=0).fit(X)
    ref = to_hmmlearn(model)
    ref._check()  # hmmlearn's own validation of names, shapes and stochasticity
    assert model.score(X) == pytest.approx(ref.score(X), rel=1e-8)


def _bakis_truth():
    truth = GMMHMM(3, 2, topology="bakis", max_jump=1)
    truth.startprob_ = np.array([1.0, 0.0, 0.0])
    truth.transmat_ = np.array([[0.9, 0.1, 0.0], [0.0, 0.88, 0.12], [0.0, 0.0, 1.0]])
    truth.weights_ = np.array([[0.5, 0.5], [0.3, 0.7], [0.6, 0.4]])
    truth.means_ = np.array([[[0, 0], [2, 0]], [[5, 5], [5, 8]], [[-5, 5], [-8, 5]]], dtype=float)
    truth.covars_ = np.tile(np.array([[0.3, 0.1], [0.1, 0.2]]), (3, 2, 1, 1))
    return truth


@pytest.mark.smoke
def test_baum_welch_recovers_bakis_model_and_keeps_zeros():
    truth = _bakis_truth()
    rng = np.random.default_rng(11)
    # lengths near 3x the mean state duration, so uniform segmentation starts close
    seqs = [truth.sample(int(n), random_state=rng)[0] for n in rng.integers(25, 36, size=80)]
    model = GMMHMM(3, 2, topology="bakis", max_jump=1, n_iter=200, tol=1e-6, random_state=0).fit(
        seqs
    )
    mask = model.transition_mask()
    assert np.all(model.transmat_[~mask] == 0.0)
    assert np.all(model.startprob_[1:] == 0.0)
    np.testing.assert_allclose(model.transmat_, truth.transmat_, atol=0.03)
    for k in range(3):  # components within a state may come out in either order
        cost = np.linalg.norm(model.means_[k][:, None] - truth.means_[k][None], axis=-1)
        rows, cols = linear_sum_assignment(cost)
        np.testing.assert_allclose(model.means_[k][rows], truth.means_[k][cols], atol=0.15)
        np.testing.assert_allclose(model.weights_[k][rows], truth.weights_[k][cols], atol=0.08)
        np.testing.assert_allclose(model.covars_[k][rows], truth.covars_[k][cols], atol=0.08)


@pytest.mark.parametrize("topology", ["ergodic", "bakis"])
def test_em_log_likelihood_is_monotone(random_model, topology):
    rng = np.random.default_rng(5)
    truth = random_model(rng, 4, 2, 3, topology=topology, max_jump=2)
    seqs = [truth.sample(int(n), random_state=rng)[0] for n in rng.integers(40, 120, size=8)]
    model = GMMHMM(5, 2, topology=topology, max_jump=2, n_iter=40, tol=-np.inf, random_state=1).fit(
        seqs
    )
    hist = np.array(model.history_)
    assert len(hist) == 40
    assert np.all(np.diff(hist) >= -1e-9 * np.abs(hist[1:]))
    assert hist[-1] > hist[0]


@pytest.mark.parametrize("covar_floor", ["relative", "absolute"])
def test_covariance_floor_holds_after_every_m_step(covar_floor):
    """Every covariance stays ⪰ F = diag(covar_floor_): the eigenvalues of F^-½ Σ F^-½ >= 1.
    Relative: F = min_covar x each feature's training variance (1 for a constant one)."""
    rng = np.random.default_rng(2)
    X = np.column_stack([rng.normal(scale=30.0, size=300), np.full(300, 0.5), rng.normal(scale=1e-3, size=300)])
    floor = 1e-2
    want = floor * (X.var(axis=0) if covar_floor == "relative" else np.ones(3))
    want[1] = floor  # constant feature: reference variance 1 in either mode
    for n_iter in (1, 4, 15):
        model = GMMHMM(
            3, 2, topology="bakis", n_iter=n_iter, tol=-np.inf, min_covar=floor,
            covar_floor=covar_floor, random_state=0,
        ).fit(X)
        np.testing.assert_allclose(model.covar_floor_, want, rtol=1e-12)
        s = np.sqrt(model.covar_floor_)
        assert np.linalg.eigvalsh(model.covars_ / (s[:, None] * s)).min() >= 1 - 1e-9
        assert np.all(np.isfinite(model.history_))


def test_relative_floor_makes_the_fit_equivariant_under_feature_scaling():
    """Features rescaled to variances 1e-4, 1e2 and 1e-4 train the same model, rescaled
    (means, covariances, floor; log-likelihood shifted by the Jacobian), mixtures
    included, with the floor binding (the third feature is nearly constant within each
    state). The absolute floor of before (1e-3 feature units²) swamps the small features."""
    rng = np.random.default_rng(5)
    truth = _bakis_truth()
    seqs = []
    for i in range(6):
        x, states = truth.sample(120, random_state=i)
        seqs.append(np.column_stack([x, states + 1e-4 * rng.normal(size=len(x))]))
    X = np.vstack(seqs)
    z = [(x - X.mean(axis=0)) / X.std(axis=0) for x in seqs]  # standardised
    scale = np.sqrt([1e-4, 1e2, 1e-4])
    scaled = [x * scale for x in z]
    kw = dict(n_components=3, n_mix=2, topology="bakis", n_iter=25, tol=-np.inf, random_state=0)
    a = GMMHMM(**kw).fit(z)
    b = GMMHMM(**kw).fit(scaled)
    s = np.sqrt(a.covar_floor_)
    assert np.isclose(np.linalg.eigvalsh(a.covars_ / (s[:, None] * s)).min(), 1.0)  # binding
    np.testing.assert_allclose(b.covar_floor_, a.covar_floor_ * scale**2, rtol=1e-9)
    np.testing.assert_allclose(b.means_ / scale, a.means_, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(b.covars_ / np.outer(scale, scale), a.covars_, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(b.transmat_, a.transmat_, rtol=1e-6, atol=1e-12)
    n = sum(len(x) for x in z)
    assert b.score(scaled) == pytest.approx(a.score(z) - n * np.log(scale).sum(), rel=1e-9)
    c = GMMHMM(**kw, covar_floor="absolute").fit(scaled)
    assert c.covars_[..., 0, 0].min() >= 1e-3 * (1 - 1e-9) > 5 * b.covars_[..., 0, 0].max()


def test_sample_follows_bakis_structure():
    X, states = _bakis_truth().sample(200, random_state=0)
    assert X.shape == (200, 2) and states[0] == 0
    assert np.all(np.diff(states) >= 0) and np.all(np.diff(states) <= 1)


def test_free_parameters_skip_structural_zeros():
    model = GMMHMM(5, 2, topology="bakis", max_jump=2)
    model.means_ = np.zeros((5, 2, 3))
    # start: 0; transitions: rows allow 3,3,3,2,1 targets -> 2+2+2+1+0; weights 5; gaussians 10*(3+6)
    assert model.n_free_parameters() == 0 + 7 + 5 + 90
    ergodic = GMMHMM(5, 2, topology="ergodic")
    ergodic.means_ = model.means_
    assert ergodic.n_free_parameters() == 4 + 20 + 5 + 90


def test_bic_picks_the_generating_number_of_states():
    truth = GMMHMM(3, 1, topology="bakis")
    truth.startprob_ = np.array([1.0, 0.0, 0.0])
    truth.transmat_ = np.array([[0.9, 0.1, 0.0], [0.0, 0.9, 0.1], [0.0, 0.0, 1.0]])
    truth.weights_ = np.ones((3, 1))
    truth.means_ = np.array([[[0.0, 0.0]], [[4.0, 4.0]], [[-4.0, 4.0]]])
    truth.covars_ = np.tile(np.array([[0.5, 0.1], [0.1, 0.4]]), (3, 1, 1, 1))
    rng = np.random.default_rng(8)
    seqs = [truth.sample(int(n), random_state=rng)[0] for n in rng.integers(25, 36, size=40)]
    template = GMMHMM(1, 1, topology="bakis", n_iter=60, random_state=0)
    result = select_n_states(seqs, n_states=[1, 2, 3, 5, 7], template=template)
    assert [row[0] for row in result.table] == [1, 2, 3, 5, 7]
    assert result.best.n_components == 3


def test_score_of_an_extreme_outlier_is_finite_and_exact():
    """Bakis: the outlier sits near the last state, unreachable at t=0, so every reachable density underflows."""
    model = _bakis_truth()
    X = np.array([[0.0, 0.0], [-8.0, 5.0], [0.1, 0.0]])
    X[0] = [-300.0, 200.0]
    ours = model.score(X)
    ref = to_hmmlearn(model).score(X)  # hmmlearn works in log space throughout
    assert np.isfinite(ours)
    assert ours == pytest.approx(ref, rel=1e-10)


def test_baum_welch_recovers_ergodic_model_up_to_state_order():
    truth = GMMHMM(3, 1, topology="ergodic")
    truth.startprob_ = np.array([0.5, 0.3, 0.2])
    truth.transmat_ = np.array([[0.8, 0.15, 0.05], [0.1, 0.8, 0.1], [0.2, 0.1, 0.7]])
    truth.weights_ = np.ones((3, 1))
    truth.means_ = np.array([[[0.0, 0.0]], [[3.0, 0.0]], [[0.0, 3.0]]])
    truth.covars_ = np.array(
        [[[[0.4, 0.1], [0.1, 0.3]]], [[[0.3, 0.0], [0.0, 0.5]]], [[[0.5, -0.2], [-0.2, 0.4]]]]
    )
    rng = np.random.default_rng(21)
    draws = [truth.sample(300, random_state=rng) for _ in range(10)]
    seqs = [x for x, _ in draws]
    # the transitions that actually happened: what any estimator can recover from this sample
    counts = np.zeros((3, 3))
    for _, states in draws:
        np.add.at(counts, (states[:-1], states[1:]), 1)
    empirical = counts / counts.sum(axis=1, keepdims=True)
    model = GMMHMM(3, 1, topology="ergodic", n_iter=200, tol=1e-6, random_state=0).fit(seqs)
    cost = np.linalg.norm(model.means_[:, 0][:, None] - truth.means_[:, 0][None], axis=-1)
    rows, cols = linear_sum_assignment(cost)
    order = rows[np.argsort(cols)]  # fitted state matching each true state
    np.testing.assert_allclose(model.means_[order, 0], truth.means_[:, 0], atol=0.08)
    np.testing.assert_allclose(model.covars_[order, 0], truth.covars_[:, 0], atol=0.06)
    np.testing.assert_allclose(model.transmat_[np.ix_(order, order)], empirical, atol=0.025)
    np.testing.assert_allclose(model.transmat_[np.ix_(order, order)], truth.transmat_, atol=0.06)


def _passed_state_model():
    """1-D Bakis K = 2 (state 0 at 0, state 1 at 10, unit variance), one component each."""
    model = GMMHMM(n_components=2, n_mix=1, topology="bakis")
    model.startprob_ = np.array([1.0, 0.0])
    model.transmat_ = np.array([[0.99, 0.01], [0.0, 1.0]])
    model.weights_ = np.ones((2, 1))
    model.means_ = np.array([[[0.0]], [[10.0]]])
    model.covars_ = np.ones((2, 1, 1, 1))
    return model


def test_e_step_is_exact_when_the_scaled_backward_pass_overflows():
    """The data return to state 0 after the chain has left it: the scaled α̂ of state 0
    underflows to 0 and its β̂ overflows (0 · ∞, measured on λ_B of the ch. 4
    demonstrations at K = 2 and 4, where it surfaced as a LinAlgError in the M-step's
    eigh). The E-step redoes that sequence in log space: posteriors equal hmmlearn's."""
    from lbg_net.models import forward_backward as fb

    model = _passed_state_model()
    X = np.concatenate([np.zeros(30), np.full(20, 10.0), np.zeros(200)])[:, None]
    batch = fb.PaddedBatch.from_lengths(np.array([len(X)]))
    log_b = model._emission_log_prob(X)
    emis, _ = fb.scaled_emissions(batch.pad(log_b, 0.0))
    _, log_c = fb.forward_scaled(model.startprob_, model.transmat_, emis)
    with np.errstate(over="ignore", invalid="ignore"):
        assert not np.isfinite(fb.backward_scaled(model.transmat_, emis, log_c)).all()
    stats = model._e_step(X, batch)
    assert np.isfinite(stats.comp_resp).all() and np.isfinite(stats.trans).all()
    ref_ll, ref_post = to_hmmlearn(model).score_samples(X)
    assert stats.log_likelihood == pytest.approx(ref_ll, rel=1e-9)
    np.testing.assert_allclose(stats.comp_resp, ref_post, atol=1e-9)
    # Σ_t ξ_t: every transition from t to t+1 counted once
    assert stats.trans.sum() == pytest.approx(len(X) - 1, rel=1e-9)


def test_e_step_is_exact_when_the_scaled_forward_pass_underflows():
    """The chain has left state 0 (20 samples at 10: its α̂ underflows to 0) when a sample
    at -70 comes: state 1 (absorbing, at 10), the only reachable one, is e^-3200 there
    against state 0's e^-2450, below 1e-308 of the best, so the scaled forward pass
    underflows to 0 (log c = -inf; the E-step raised
    FloatingPointError before, and the SEDS-stable set-point HMM hit it on dead-reckoned
    drives). In log space the sequence is possible: the E-step redoes it there, posteriors
    and log P equal hmmlearn's. A sample no state can explain even in log space (1e200:
    every density 0) still raises, naming the sequence."""
    from lbg_net.models import forward_backward as fb

    model = _passed_state_model()
    X = np.concatenate([np.zeros(5), np.full(20, 10.0), [-70.0], np.full(5, 10.0)])[:, None]
    batch = fb.PaddedBatch.from_lengths(np.array([len(X)]))
    emis, _ = fb.scaled_emissions(batch.pad(model._emission_log_prob(X), 0.0))
    _, log_c = fb.forward_scaled(model.startprob_, model.transmat_, emis)
    assert not np.isfinite(log_c).all()   # the case: the scaled pass lost the sequence
    stats = model._e_step(X, batch)
    ref_ll, ref_post = to_hmmlearn(model).score_samples(X)
    assert np.isfinite(stats.log_likelihood) and stats.log_likelihood == pytest.approx(ref_ll, rel=1e-9)
    np.testing.assert_allclose(stats.comp_resp, ref_post, atol=1e-9)
    assert stats.trans.sum() == pytest.approx(len(X) - 1, rel=1e-9)
    np.testing.assert_allclose(model.predict_proba(X), ref_post, atol=1e-9)
    outlier = np.array([[0.0], [1e200], [10.0]])
    with np.errstate(over="ignore", invalid="ignore"), \
            pytest.raises(FloatingPointError, match="training sequence 0 is impossible"):
        model._e_step(outlier, fb.PaddedBatch.from_lengths(np.array([3])))


def test_posteriors_log_equal_the_scaled_pass_where_both_work(random_model):
    from lbg_net.models import forward_backward as fb

    rng = np.random.default_rng(3)
    model = random_model(rng, 4, 2, 3, topology="bakis", max_jump=2)
    X, _ = model.sample(120, random_state=4)
    batch = fb.PaddedBatch.from_lengths(np.array([len(X)]))
    stats = model._e_step(X, batch)
    with np.errstate(divide="ignore"):
        g, xi, log_p = fb.posteriors_log(np.log(model.startprob_), np.log(model.transmat_),
                                         model._emission_log_prob(X))
    assert log_p == pytest.approx(stats.log_likelihood, rel=1e-10)
    np.testing.assert_allclose(stats.trans, xi, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(stats.comp_resp.reshape(len(X), 4, 2).sum(axis=2), g, atol=1e-10)
