"""Post-hoc tests -- Holm and Bonferroni adjustments, paired/independent t families,
Tukey HSD / Tukey-Kramer, simple effects -- against statsmodels and pingouin."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pingouin as pg
import pytest
from scipy import stats as sps
from statsmodels.sandbox.stats.multicomp import MultiComparison
from statsmodels.stats.libqsturng import psturng
from statsmodels.stats.multitest import multipletests

from lbg_net.study.stats import (
    bonferroni,
    holm,
    pairwise_independent_t,
    pairwise_paired_t,
    simple_effects,
    tukey_hsd,
    tukey_kramer,
)

from .oracles import ATOL, RTOL, long_frame, two_way_design

close = dict(rel=RTOL, abs=ATOL)


@pytest.mark.parametrize("seed", range(4))
def test_holm_and_bonferroni_match_statsmodels(seed):
    rng = np.random.default_rng(seed)
    p = np.concatenate([rng.uniform(0, 0.05, 3), rng.uniform(0, 1, 5), [0.02, 0.02]])  # ties too
    rng.shuffle(p)
    for method, ours in (("holm", holm(p)), ("bonferroni", bonferroni(p))):
        reject, ref, _, _ = multipletests(p, alpha=0.05, method=method)
        assert ours == pytest.approx(ref, **close)
        assert list(ours < 0.05) == list(reject)


def test_holm_by_hand():
    # sorted 0.01, 0.02, 0.04 with m = 3: 0.03, max(0.03, 0.04), max(0.04, 0.04)
    assert holm([0.04, 0.01, 0.02]) == pytest.approx([0.04, 0.03, 0.04])
    assert holm([0.9, 0.3]) == pytest.approx([0.9, 0.6])  # 2 x 0.3, then max(0.6, 0.9)
    assert holm([0.6, 0.5]) == pytest.approx([1.0, 1.0])  # 2 x 0.5 capped at 1, monotone


def test_adjustments_reject_bad_p_values():
    with pytest.raises(ValueError, match="p value 1 is nan"):
        holm([0.1, float("nan")])
    with pytest.raises(ValueError, match="p value 0 is 1.5"):
        bonferroni([1.5])
    with pytest.raises(ValueError, match=r"unknown correction 'sidak' \(known: bonferroni, holm\)"):
        pairwise_paired_t(np.eye(3) + 1.0, correction="sidak")


@pytest.mark.parametrize("correction", ["holm", "bonferroni"])
def test_paired_t_family_matches_pingouin(correction):
    rng = np.random.default_rng(3)
    y = rng.normal(size=(15, 4)) + np.array([0.0, 0.3, 0.9, 1.0]) + rng.normal(size=(15, 1))
    ours = pairwise_paired_t(y, ["a0", "a1", "a2", "a3"], correction=correction)
    ref = pg.pairwise_tests(long_frame(y), dv="y", within="A", subject="s", padjust=correction)
    assert [(r.a, r.b) for r in ours] == list(zip(ref["A"], ref["B"]))
    for r, (_, row) in zip(ours, ref.iterrows()):
        assert r.statistic == pytest.approx(row["T"], **close)
        assert r.p == pytest.approx(row["p_unc"], **close)
        assert r.p_adjusted == pytest.approx(row["p_corr"], **close)
        assert r.method == f"paired t, {correction.capitalize()}"


def test_holm_finds_at_least_what_bonferroni_finds():
    rng = np.random.default_rng(8)
    groups = [rng.normal(m, 1.0, 12) for m in (0.0, 0.7, 1.2, 1.3)]
    b = pairwise_independent_t(groups)
    h = pairwise_independent_t(groups, correction="holm")
    ref = multipletests([r.p for r in b], method="holm")[1]
    assert [r.p_adjusted for r in h] == pytest.approx(ref, **close)
    assert all(rh.p_adjusted <= rb.p_adjusted for rh, rb in zip(h, b))
    assert {(r.a, r.b) for r in h if r.significant} >= {(r.a, r.b) for r in b if r.significant}


def _groups(sizes, means, seed):
    rng = np.random.default_rng(seed)
    return [rng.normal(m, 1.0, n) for n, m in zip(sizes, means)]


@pytest.mark.parametrize("sizes", [(8, 8, 8), (5, 7, 9), (2, 2, 2, 6)])
def test_tukey_matches_statsmodels_and_pingouin(sizes):
    groups = _groups(sizes, (0.0, 1.0, 2.5, 0.5)[: len(sizes)], seed=len(sizes))
    labels = [f"g{i}" for i in range(len(sizes))]
    ours = tukey_hsd(groups, labels)
    assert all(r.method == ("Tukey HSD" if len(set(sizes)) == 1 else "Tukey-Kramer") for r in ours)
    values = np.concatenate(groups)
    tags = np.repeat(labels, sizes)
    sm = MultiComparison(values, tags).tukeyhsd(alpha=0.05)
    frame = pd.DataFrame({"y": values, "g": tags})
    pgt = pg.pairwise_tukey(frame, dv="y", between="g")
    for r, p_sm, (lo, hi), md, (_, row) in zip(ours, sm.pvalues, sm.confint, sm.meandiffs,
                                               pgt.iterrows()):
        # statsmodels' mean difference is b - a; ours and pingouin's are a - b
        assert r.mean_diff == pytest.approx(-md, **close)
        assert r.p == pytest.approx(p_sm, **close)
        assert (r.ci_low, r.ci_high) == pytest.approx((-hi, -lo), **close)
        assert r.statistic == pytest.approx(np.sqrt(2) * abs(row["T"]), **close)  # q = sqrt2 |t|
        assert r.p == pytest.approx(row["p_tukey"], **close)
    ref = sps.tukey_hsd(*groups)
    for r, (i, j) in zip(ours, [(i, j) for i in range(len(sizes)) for j in range(i + 1, len(sizes))]):
        assert r.p == pytest.approx(ref.pvalue[i, j], **close)


def test_tukey_p_by_independent_routes():
    # two groups: Q(2, df) = sqrt2 |T(df)| exactly, so Tukey's p is the pooled t-test's p
    a, b = _groups((6, 9), (0.0, 1.2), seed=2)
    (r,) = tukey_hsd([a, b])
    assert r.p == pytest.approx(sps.ttest_ind(a, b).pvalue, rel=1e-8)
    # k groups: Copenhaver-Holland's approximation (statsmodels' psturng) is good to ~1e-3
    groups = _groups((6, 6, 6), (0.0, 0.8, 1.6), seed=4)
    for r in tukey_hsd(groups):
        assert r.p == pytest.approx(float(np.squeeze(psturng(r.statistic, 3, 15))), abs=2e-3)


def test_tukey_bad_input_names_the_group():
    with pytest.raises(ValueError, match="group 'R-NG' has a non-finite value"):
        tukey_hsd([[1.0, 2.0], [1.0, np.nan]], ["E-NG", "R-NG"])
    with pytest.raises(ValueError, match="group 'E-NG' is empty"):
        tukey_hsd([[], [1.0, 2.0]], ["E-NG", "R-NG"])
    with pytest.raises(ValueError, match="more observations"):
        tukey_hsd([[1.0], [2.0]])
    # the older name keeps dropping non-finite values
    (r,) = tukey_kramer([[1.0, 2.0, np.nan, 1.5], [3.0, 4.0, 3.5]])
    assert r.method == "Tukey-Kramer" and r.p == pytest.approx(tukey_hsd([[1.0, 2.0, 1.5],
                                                                           [3.0, 4.0, 3.5]])[0].p)


def test_simple_effects_match_pingouin_interaction_pairs():
    # B (2 levels) at each level of A: F(1, n-1) = T^2 of pingouin's paired test, Holm over A
    y = two_way_design(6, 18, 3, 2, interaction=0.6)
    ours = simple_effects(y, ("A", "B"), (["a0", "a1", "a2"], ["b0", "b1"]), of=1,
                          correction="holm")
    ref = pg.pairwise_tests(long_frame(y, ("mode", "tc")), dv="y", within=["mode", "tc"],
                            subject="s", padjust="holm")
    ref = ref[ref["Contrast"] == "mode * tc"]
    assert [e.level for e in ours] == list(ref["mode"]) == ["a0", "a1", "a2"]
    for e, (_, row) in zip(ours, ref.iterrows()):
        assert (e.factor, e.at) == ("B", "A") and (row["A"], row["B"]) == ("b0", "b1")
        assert (e.anova.df_effect, e.anova.df_error) == (1, 17)
        assert e.anova.f == pytest.approx(row["T"] ** 2, **close)
        assert e.anova.p == pytest.approx(row["p_unc"], **close)
        assert e.p_adjusted == pytest.approx(row["p_corr"], **close)


def test_simple_effects_of_a_at_each_level_of_b():
    y = two_way_design(4, 10, 3, 2, effect_a=0.0)
    y[:, :, 1] += np.array([0.0, 2.0, 4.0])  # A matters only at b1
    at_b0, at_b1 = simple_effects(y, ("mode", "tc"), (None, ["Low", "Medium"]), of=0,
                                  correction="bonferroni")
    assert (at_b1.factor, at_b1.at, at_b1.level) == ("mode", "tc", "Medium")
    assert at_b1.anova.df_effect == 2 and at_b1.p_adjusted < 1e-4 < at_b0.p_adjusted
    assert at_b0.p_adjusted == pytest.approx(min(1.0, 2 * at_b0.anova.p))
