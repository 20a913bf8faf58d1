"""K by BIC with an effective sample count (lbg_net.models.bic, lbg_net.models.autocorr):
the estimator recovers AR(1) autocorrelation times; on sticky, autocorrelated Bakis data
naive BIC overfits while effective-N BIC picks the truth; edges, failed fits, EM
convergence and the leave-one-demonstration-out column."""

from __future__ import annotations

import numpy as np
import pytest

from lbg_net.models import bic as bic_module
from lbg_net.models.autocorr import effective_samples, feature_times, integrated_time, sequence_time
from lbg_net.models.bic import BICEdgeError, heldout_log_likelihood, select_n_states
from lbg_net.models.hmm import GMMHMM

MEANS = np.array([[0.0, 0.0], [3.0, 1.0], [1.0, 4.0], [-2.0, 2.0]])


def ar1(phi: float, n: int, rng: np.random.Generator, dim: int = 1) -> np.ndarray:
    e = rng.standard_normal((n, dim))
    x = np.zeros((n, dim))
    for t in range(1, n):
        x[t] = phi * x[t - 1] + e[t]
    return x


def sticky_bakis(n_seq: int = 8, dur: int = 150, phi: float = 0.97, seed: int = 0) -> list[np.ndarray]:
    """A 4-state Bakis chain, each state held 150-300 frames (50 Hz-like), emissions the
    state's mean plus AR(1) noise (φ = 0.97: τ = 66 frames)."""
    rng = np.random.default_rng(seed)
    seqs = []
    for _ in range(n_seq):
        states = np.concatenate([[k] * int(rng.integers(dur, 2 * dur)) for k in range(len(MEANS))])
        noise = 0.5 * np.sqrt(1 - phi**2) * ar1(phi, len(states), rng, 2)
        seqs.append(MEANS[states] + noise)
    return seqs


@pytest.fixture(scope="module")
def sticky():
    return sticky_bakis()


TEMPLATE = GMMHMM(1, 1, topology="bakis", n_iter=300, random_state=0)


@pytest.mark.parametrize("phi", [0.5, 0.8, 0.95])
def test_integrated_time_recovers_ar1(phi):
    rng = np.random.default_rng(1)
    x = ar1(phi, 40_000, rng)[:, 0]
    assert integrated_time(x) == pytest.approx((1 + phi) / (1 - phi), rel=0.15)


def test_sequence_time_combines_features_and_skips_constant_ones():
    rng = np.random.default_rng(2)
    X = np.column_stack([ar1(0.5, 20_000, rng)[:, 0], ar1(0.9, 20_000, rng)[:, 0], np.full(20_000, 3.0)])
    taus = feature_times(X)
    assert np.isnan(taus[2]) and taus[0] == pytest.approx(3, rel=0.15) and taus[1] == pytest.approx(19, rel=0.15)
    assert sequence_time(X, "max") == taus[1]
    assert sequence_time(X, "mean") == pytest.approx((taus[0] + taus[1]) / 2)
    assert effective_samples([X], "max")[0] == pytest.approx(20_000 / taus[1])
    assert sequence_time(np.ones((50, 2))) == 50.0  # all constant: one effective sample
    # white noise: τ = 1, N_eff = T
    assert effective_samples([rng.standard_normal((5000, 2))], "mean")[0] == pytest.approx(5000, rel=0.1)


def test_naive_bic_overfits_sticky_autocorrelated_data_effective_bic_picks_the_truth(sticky):
    naive = select_n_states(sticky, n_states=[2, 3, 4, 6, 8], template=TEMPLATE, effective=None,
                            max_states=16, heldout=False)
    assert naive.chosen >= 8  # the naive penalty is far too small
    eff = select_n_states(sticky, n_states=[2, 3, 4, 6, 8], template=TEMPLATE, effective="mean", heldout=False)
    assert eff.chosen == 4
    ks = [r.n_states for r in eff.table if r.ok]
    assert ks[0] < eff.chosen < ks[-1]  # an interior minimum
    assert eff.n_effective < 0.05 * eff.n_samples
    # both columns are there; the naive one of the effective result equals the naive result's BIC
    assert [r.bic_naive for r in eff.table] == pytest.approx([r.bic for r in naive.table][:len(eff.table)])


def test_effective_bic_is_the_tempered_likelihood_plus_the_effective_penalty(sticky):
    res = select_n_states(sticky, n_states=[3, 4, 6], template=TEMPLATE, effective="max", heldout=False,
                          extend=False)
    n_eff = effective_samples(sticky, "max")
    w = n_eff / np.array([len(s) for s in sticky])
    row = next(r for r in res.table if r.n_states == 4)
    model = GMMHMM(**(TEMPLATE.get_params() | {"n_components": 4})).fit(sticky)
    direct = -2 * np.dot(w, model.score_sequences(sticky)) + model.n_free_parameters() * np.log(n_eff.sum())
    assert row.bic == pytest.approx(direct, rel=1e-9)
    assert res.tau == pytest.approx(list(np.array([len(s) for s in sticky]) / n_eff))


def test_a_minimum_at_the_top_edge_after_the_cap_is_a_named_error(sticky):
    with pytest.raises(BICEdgeError, match=r"lambda_X: the BIC minimum is at the top of the grid \(K = 3; grid 1, 2, 3"):
        select_n_states(sticky, n_states=[1, 2, 3], template=TEMPLATE, effective="mean", max_states=3,
                        heldout=False, name="lambda_X")


def test_the_grid_extends_upward_until_the_curve_turns(sticky):
    res = select_n_states(sticky, n_states=[1, 2], template=TEMPLATE, effective="mean", max_states=10,
                          heldout=False)
    assert res.chosen == 4 and [r.n_states for r in res.table] == [1, 2, 3, 4, 5]


def test_a_fit_that_fails_at_small_k_is_skipped_and_reported(sticky, monkeypatch):
    real = bic_module._fit

    def failing(template, k, X, lengths=None):
        if k <= 2:
            raise np.linalg.LinAlgError("Matrix is not positive definite")
        return real(template, k, X, lengths)

    monkeypatch.setattr(bic_module, "_fit", failing)
    res = select_n_states(sticky, n_states=[2, 3, 4, 6], template=TEMPLATE, effective="mean", heldout=False)
    rows = {r.n_states: r for r in res.table}
    assert "LinAlgError" in rows[2].error and not rows[2].ok and np.isnan(rows[2].bic)
    assert res.chosen == 4
    # the bottom fitted K is a minimum with nothing fittable below: the named error, no silent pick
    # (here: K = 4, the truth, with K = 3 rejected by ``check``: nothing below it is tried)
    with pytest.raises(BICEdgeError, match=r"lambda_B: the BIC minimum is at the bottom of the grid \(K = 4; "
                                           r"grid 3 \(skipped\), 4, 6\)"):
        select_n_states(sticky, n_states=[3, 4, 6], template=TEMPLATE, effective="mean", heldout=False,
                        check=lambda k: "rejected" if k == 3 else None, name="lambda_B")


def test_nan_in_the_data_is_an_error_naming_the_sample(sticky):
    bad = [s.copy() for s in sticky]
    bad[0][5, 1] = np.nan
    with pytest.raises(ValueError, match="lambda_K: NaN or infinity in the data \\(sample 5, feature 1\\)"):
        select_n_states(bad, n_states=[2, 3], template=TEMPLATE, name="lambda_K")


def test_em_runs_to_its_tolerance_and_reports_it(sticky):
    capped = GMMHMM(4, 1, n_iter=2, random_state=0).fit(sticky)
    assert not capped.converged_ and capped.n_iter_ == 2
    full = GMMHMM(4, 1, n_iter=500, tol=1e-2, random_state=0).fit(sticky)
    assert full.converged_ and full.n_iter_ < 500 and full.n_iter_ == len(full.history_)
    assert full.history_[-1] - full.history_[-2] < 1e-2
    res = select_n_states(sticky, n_states=[3, 4, 5], template=TEMPLATE, heldout=False)
    assert all(r.converged and 1 <= r.n_iter < 300 for r in res.table)


def test_heldout_column_is_leave_one_demonstration_out(sticky):
    seqs = sticky[:4]
    res = select_n_states(seqs, n_states=[3, 4, 5], template=TEMPLATE, effective="mean", extend=False)
    row = next(r for r in res.table if r.n_states == 4)
    direct = 0.0
    for i in range(len(seqs)):
        model = GMMHMM(**(TEMPLATE.get_params() | {"n_components": 4})).fit([s for j, s in enumerate(seqs) if j != i])
        direct += model.score(seqs[i])
    assert row.heldout_ll == pytest.approx(direct / sum(len(s) for s in seqs), rel=1e-10)
    assert heldout_log_likelihood(seqs[:1], None, TEMPLATE, 4) != heldout_log_likelihood(seqs[:1], None, TEMPLATE, 4)
    assert "held-out log-likelihood" in res.reason()


def test_heldout_score_matches_hmmlearn_on_the_same_parameters(sticky):
    """The held-out column scores with GMMHMM.score; check that score against hmmlearn."""
    hmmlearn = pytest.importorskip("hmmlearn.hmm")
    model = GMMHMM(4, 1, random_state=0).fit(sticky[:3])
    ref = hmmlearn.GMMHMM(4, 1, covariance_type="full", init_params="", params="")
    ref.startprob_, ref.transmat_, ref.weights_ = model.startprob_, model.transmat_, model.weights_
    ref.means_, ref.covars_ = model.means_, model.covars_
    assert model.score(sticky[3]) == pytest.approx(ref.score(sticky[3]), rel=1e-9)


def test_heldout_column_can_leave_one_group_out(sticky):
    """heldout_groups (e.g. the demonstrations' tracks): each fold fits on the other groups'
    demonstrations and scores the whole held-out group; one label per sequence is LODO."""
    seqs = sticky[:4]
    groups = ["a", "b", "a", "b"]
    direct = 0.0
    for g in ("a", "b"):
        model = GMMHMM(**(TEMPLATE.get_params() | {"n_components": 4})).fit(
            [s for s, lab in zip(seqs, groups) if lab != g])
        direct += sum(model.score(s) for s, lab in zip(seqs, groups) if lab == g)
    assert heldout_log_likelihood(seqs, None, TEMPLATE, 4, groups) == pytest.approx(
        direct / sum(len(s) for s in seqs), rel=1e-10)
    assert heldout_log_likelihood(seqs, None, TEMPLATE, 4, [0, 1, 2, 3]) == heldout_log_likelihood(
        seqs, None, TEMPLATE, 4)
    assert np.isnan(heldout_log_likelihood(seqs, None, TEMPLATE, 4, ["a"] * 4))
    res = select_n_states(seqs, n_states=[3, 4, 5], template=TEMPLATE, effective="mean", extend=False,
                          heldout_groups=groups)
    assert res.heldout_by == "group"
    with pytest.raises(ValueError, match="3 labels for 4 sequences"):
        heldout_log_likelihood(seqs, None, TEMPLATE, 4, groups[:3])
