"""Repeated-measures ANOVAs (one and two within-subject factors), their sphericity
corrections and Mauchly's test, against pingouin 0.7 and statsmodels' AnovaRM on the
same data (tolerances in tests/study/oracles.py and docs/statistics.md)."""

from __future__ import annotations

import numpy as np
import pingouin as pg
import pytest
from statsmodels.stats.anova import AnovaRM

from lbg_net.study.stats import (
    huynh_feldt_epsilon,
    mauchly_test,
    rm_anova,
    rm_anova_two_way,
)

from .oracles import ATOL, RTOL, long_frame, two_way_design

close = dict(rel=RTOL, abs=ATOL)

# (seed, n, a, b, interaction, noise scales of B): spherical and clearly non-spherical
# designs, the thesis's 3 modes x 2 complexities with 16 subjects, and 2 x 2.
TWO_WAY_CASES = [
    (0, 16, 3, 2, 0.0, None),
    (1, 16, 3, 2, 0.8, (1.0, 3.0)),
    (2, 10, 3, 4, 0.3, (0.5, 1.0, 2.0, 4.0)),
    (3, 8, 4, 3, 0.0, (1.0, 1.0, 5.0)),
    (4, 12, 2, 2, 0.5, None),
]


def _pingouin_rows(y):
    table = pg.rm_anova(long_frame(y), dv="y", within=["A", "B"], subject="s", detailed=True)
    return [table.iloc[i] for i in range(3)]


@pytest.mark.parametrize("seed,n,a,b,inter,scales", TWO_WAY_CASES)
def test_two_way_matches_pingouin(seed, n, a, b, inter, scales):
    y = two_way_design(seed, n, a, b, interaction=inter, scale_b=scales)
    res = rm_anova_two_way(y, ("A", "B"))
    for ours, ref in zip(res.effects, _pingouin_rows(y)):
        assert (ours.df_effect, ours.df_error) == (ref["ddof1"], ref["ddof2"])
        assert ours.ss_effect == pytest.approx(ref["SS"], **close)
        assert ours.f == pytest.approx(ref["F"], **close)
        assert ours.p == pytest.approx(ref["p_unc"], **close)
        assert ours.epsilon_gg == pytest.approx(ref["eps"], **close)
        assert ours.p_gg == pytest.approx(ref["p_GG_corr"], **close)
        assert ours.generalized_eta_squared == pytest.approx(ref["ng2"], **close)
        if ours.df_effect == 1:
            assert ours.mauchly.w == 1.0 and ours.mauchly.p == 1.0 and ref["p_spher"] == 1.0
        elif n - 1 >= ours.df_effect:
            assert ours.mauchly.w == pytest.approx(ref["W_spher"], **close)
            assert ours.mauchly.p == pytest.approx(ref["p_spher"], **close)


@pytest.mark.parametrize("seed,n,a,b,inter,scales", TWO_WAY_CASES)
def test_two_way_huynh_feldt_matches_pingouin(seed, n, a, b, inter, scales):
    y = two_way_design(seed, n, a, b, interaction=inter, scale_b=scales)
    df = long_frame(y)
    res = rm_anova_two_way(y, ("A", "B"))
    wide = df.pivot_table(index="s", columns=["A", "B"], values="y")
    refs = [pg.epsilon(df, dv="y", within="A", subject="s", correction="hf"),
            pg.epsilon(df, dv="y", within="B", subject="s", correction="hf"),
            pg.epsilon(wide, correction="hf")]
    for ours, ref in zip(res.effects, refs):
        assert ours.epsilon_hf == pytest.approx(ref, **close)


@pytest.mark.parametrize("seed,n,a,b,inter,scales", TWO_WAY_CASES)
def test_two_way_matches_statsmodels(seed, n, a, b, inter, scales):
    y = two_way_design(seed, n, a, b, interaction=inter, scale_b=scales)
    table = AnovaRM(long_frame(y), "y", "s", within=["A", "B"]).fit().anova_table
    res = rm_anova_two_way(y, ("A", "B"))
    for ours, source in zip(res.effects, ("A", "B", "A:B")):
        ref = table.loc[source]
        assert (ours.df_effect, ours.df_error) == (ref["Num DF"], ref["Den DF"])
        assert ours.f == pytest.approx(ref["F Value"], **close)
        assert ours.p == pytest.approx(ref["Pr > F"], **close)


def test_two_way_reports_the_thesis_design_dfs_and_detects_the_planted_effects():
    # ch. 2 Table 3: 16 subjects, TC (2 levels) x HG mode (3 levels): F(1,15), F(2,30), F(2,30)
    y = two_way_design(7, 16, 3, 2, effect_a=2.0, interaction=0.0)
    y[:, :, 1] += 3.0  # a complexity effect, the same in every mode
    res = rm_anova_two_way(y, ("mode", "tc"), (["HMM-HG", "CS-HG", "NHG"], ["Low", "Medium"]))
    assert [(e.effect, e.df_effect, e.df_error) for e in res.effects] == [
        ("mode", 2, 30), ("tc", 1, 15), ("mode x tc", 2, 30)]
    assert res.a.p < 1e-6 and res.b.p < 1e-6 and res.interaction.p > 0.01
    assert res.levels == (("HMM-HG", "CS-HG", "NHG"), ("Low", "Medium"))


def test_two_by_two_effects_are_squared_paired_t_of_the_contrasts():
    # an independent route: each 1-df effect equals t^2 of a paired t-test on contrast scores
    from scipy import stats as sps

    y = two_way_design(5, 9, 2, 2, interaction=0.7)
    res = rm_anova_two_way(y)
    contrasts = [y[:, 0, :].mean(1) - y[:, 1, :].mean(1), y[:, :, 0].mean(1) - y[:, :, 1].mean(1),
                 y[:, 0, 0] - y[:, 0, 1] - y[:, 1, 0] + y[:, 1, 1]]
    for effect, c in zip(res.effects, contrasts):
        t = sps.ttest_1samp(c, 0.0)
        assert effect.f == pytest.approx(t.statistic**2, rel=1e-12)
        assert effect.p == pytest.approx(t.pvalue, rel=1e-10)


@pytest.mark.parametrize("seed,n,k,scales", [(0, 12, 3, None), (1, 18, 4, (1, 2, 3, 6)),
                                             (2, 6, 5, (1, 1, 1, 1, 4))])
def test_one_way_matches_pingouin_and_statsmodels(seed, n, k, scales):
    y = two_way_design(seed, n, k, 1, scale_b=None)[:, :, 0]
    if scales is not None:
        y = y * np.asarray(scales, float)
    df = long_frame(y)
    ours = rm_anova(y, factor="A")
    ref = pg.rm_anova(df, dv="y", within="A", subject="s", detailed=True, correction=True).iloc[0]
    assert (ours.df_effect, ours.df_error) == (ref["DF"], pg.rm_anova(df, dv="y", within="A",
                                                                      subject="s").iloc[0]["ddof2"])
    assert ours.f == pytest.approx(ref["F"], **close)
    assert ours.p == pytest.approx(ref["p_unc"], **close)
    assert ours.epsilon_gg == pytest.approx(ref["eps"], **close)
    assert ours.p_gg == pytest.approx(ref["p_GG_corr"], **close)
    assert ours.generalized_eta_squared == pytest.approx(ref["ng2"], **close)
    assert ours.mauchly.w == pytest.approx(ref["W_spher"], **close)
    assert ours.mauchly.p == pytest.approx(ref["p_spher"], **close)
    assert ours.epsilon_hf == pytest.approx(pg.epsilon(df, dv="y", within="A", subject="s",
                                                       correction="hf"), **close)
    assert huynh_feldt_epsilon(y) == ours.epsilon_hf
    sm = AnovaRM(df, "y", "s", within=["A"]).fit().anova_table.loc["A"]
    assert ours.f == pytest.approx(sm["F Value"], **close)
    assert ours.p == pytest.approx(sm["Pr > F"], **close)


@pytest.mark.parametrize("k,scales", [(3, (1.0, 1.0, 1.0)), (4, (1.0, 2.0, 0.5, 4.0)),
                                      (5, (1.0, 1.0, 1.0, 1.0, 1.0))])
def test_mauchly_matches_pingouin_sphericity(k, scales):
    rng = np.random.default_rng(k)
    y = rng.normal(size=(14, k)) * np.asarray(scales) + rng.normal(size=(14, 1))
    ours = mauchly_test(y, factor="mode")
    ref = pg.sphericity(long_frame(y), dv="y", within="A", subject="s")
    assert ours.w == pytest.approx(ref.W, **close)
    assert ours.chi2 == pytest.approx(ref.chi2, **close)
    assert ours.df == ref.dof == k * (k - 1) // 2 - 1
    assert ours.p == pytest.approx(ref.pval, **close)


def test_mauchly_w_by_hand_and_its_verdicts():
    # W = det(M) / (tr(M)/d)^d on the contrast covariance M: compute M a second way,
    # from the double-centred covariance's non-zero eigenvalues
    rng = np.random.default_rng(11)
    y = rng.normal(size=(40, 3)) * np.array([1.0, 1.0, 6.0])
    s = np.cov(y, rowvar=False)
    c = np.eye(3) - 1.0 / 3
    lam = np.sort(np.linalg.eigvalsh(c @ s @ c))[1:]  # one eigenvalue is 0 (the mean direction)
    w = lam.prod() / (lam.mean() ** 2)
    res = mauchly_test(y)
    assert res.w == pytest.approx(w, rel=1e-10)
    assert not res.spherical() and res.p < 1e-6  # one level six times as noisy
    spherical = mauchly_test(rng.normal(size=(40, 3)))
    assert spherical.spherical() and spherical.w > 0.8
    two = mauchly_test(rng.normal(size=(5, 2)))
    assert (two.w, two.df, two.p) == (1.0, 0, 1.0)  # one df: spherical by definition


def test_huynh_feldt_is_between_gg_and_one():
    y = two_way_design(9, 20, 4, 1)[:, :, 0] * np.array([1.0, 2.0, 3.0, 4.0])
    r = rm_anova(y)
    assert r.epsilon_gg <= r.epsilon_hf <= 1.0
    assert r.p <= r.p_hf <= r.p_gg  # larger epsilon -> less conservative
