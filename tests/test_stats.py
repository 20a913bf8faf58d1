import math

import numpy as np
import pytest
from scipy import stats as sps

from lbg_net.stats import (
    greenhouse_geisser_epsilon,
    mean_se,
    one_way_anova,
    pairwise_independent_t,
    pairwise_paired_t,
    rm_anova,
    tukey_kramer,
)

# 4 subjects x 3 modes, worked by hand:
# mode means 2, 4, 6; subject means 3, 5, 4, 4; grand mean 4.
# SS_total = 11 + 21 + 6 + 6 = 44, SS_modes = 4 * (4 + 0 + 4) = 32,
# SS_subjects = 3 * (1 + 1 + 0 + 0) = 6, SS_error = 44 - 32 - 6 = 6.
# F = (32/2) / (6/6) = 16 with df (2, 6); for df1 = 2, P(F > x) = (1 + 2x/df2)^(-df2/2),
# so p = (1 + 32/6)^-3 = (19/3)^-3 = 27/6859.
HAND = np.array([[1, 3, 5], [2, 5, 8], [3, 3, 6], [2, 5, 5]], dtype=float)


def test_rm_anova_hand_example():
    r = rm_anova(HAND)
    assert (r.df_effect, r.df_error, r.n) == (2, 6, 4)
    assert r.ss_effect == pytest.approx(32.0)
    assert r.ss_subjects == pytest.approx(6.0)
    assert r.ss_error == pytest.approx(6.0)
    assert r.f == pytest.approx(16.0)
    assert r.p == pytest.approx(27 / 6859)
    assert r.format() == "F(2,6) = 16.00, p = 0.004"


def test_one_way_on_hand_example_by_hand():
    # ignoring subjects: SS_within = 44 - 32 = 12, df (2, 9): F = 16 / (12/9) = 12
    r = one_way_anova(HAND.T)
    assert (r.df_effect, r.df_error) == (2, 9)
    assert r.f == pytest.approx(12.0)
    assert r.p == pytest.approx((1 + 2 * 12 / 9) ** (-4.5))


def test_one_way_matches_scipy_unequal_groups():
    rng = np.random.default_rng(1)
    groups = [rng.normal(0, 1, 7), rng.normal(0.8, 1, 7), rng.normal(1.5, 2, 5)]
    ours = one_way_anova(groups)
    ref = sps.f_oneway(*groups)
    assert ours.f == pytest.approx(ref.statistic)
    assert ours.p == pytest.approx(ref.pvalue)
    assert ours.n == 19


def test_rm_anova_two_modes_equals_paired_t_squared():
    rng = np.random.default_rng(2)
    y = rng.normal(size=(12, 2)) + np.array([0.0, 0.7])
    r = rm_anova(y)
    t = sps.ttest_rel(y[:, 0], y[:, 1])
    assert r.f == pytest.approx(t.statistic**2)
    assert r.p == pytest.approx(t.pvalue)
    assert r.epsilon_gg == 1.0


def test_rm_anova_ignores_subject_offsets_and_drops_incomplete_subjects():
    offsets = np.array([[0.0], [100.0], [-50.0], [7.0]])
    assert rm_anova(HAND + offsets).f == pytest.approx(16.0)
    with_nan = np.vstack([HAND, [np.nan, 1.0, 2.0]])
    r = rm_anova(with_nan)
    assert r.n == 4 and r.f == pytest.approx(16.0)


def test_greenhouse_geisser_bounds_and_spherical_case():
    rng = np.random.default_rng(3)
    y = rng.normal(size=(200, 4))
    eps = greenhouse_geisser_epsilon(y)
    assert 1 / 3 <= eps <= 1.0 and eps > 0.9  # iid modes are spherical
    r = rm_anova(HAND)
    assert 0.5 <= r.epsilon_gg <= 1.0 and r.p_gg >= r.p


def test_bonferroni_paired_t_against_scipy():
    rng = np.random.default_rng(4)
    y = rng.normal(size=(16, 3)) + np.array([0.0, 0.2, 1.5])
    res = pairwise_paired_t(y, ["HMM-HG", "CS-HG", "NHG"])
    assert [(r.a, r.b) for r in res] == [("HMM-HG", "CS-HG"), ("HMM-HG", "NHG"),
                                         ("CS-HG", "NHG")]
    for r, (i, j) in zip(res, [(0, 1), (0, 2), (1, 2)]):
        ref = sps.ttest_rel(y[:, i], y[:, j])
        assert r.p == pytest.approx(ref.pvalue)
        assert r.p_adjusted == pytest.approx(min(1.0, 3 * ref.pvalue))
        assert r.significant == (r.p_adjusted < 0.05)
        assert r.mean_diff == pytest.approx(np.mean(y[:, i] - y[:, j]))
    assert res[1].significant and res[2].significant


def test_bonferroni_independent_t():
    a, b = [1.0, 2.0, 3.0, 2.0], [5.0, 6.0, 7.0, 6.5]
    (r,) = pairwise_independent_t([a, b], ["NG", "MG"])
    assert r.p == pytest.approx(sps.ttest_ind(a, b).pvalue) and r.p_adjusted == r.p


def test_tukey_kramer_unequal_sizes():
    rng = np.random.default_rng(5)
    groups = [rng.normal(0, 1, 5), rng.normal(0, 1, 7), rng.normal(4, 1, 7)]
    res = tukey_kramer(groups, ["E-NG", "R-LbG", "R-NG"])
    ref = sps.tukey_hsd(*groups)
    assert res[0].p == pytest.approx(ref.pvalue[0, 1])
    assert not res[0].significant
    assert res[1].significant and res[2].significant


def test_mean_se_by_hand():
    m, se = mean_se([1.0, 2.0, 3.0, 4.0, np.nan])
    assert m == 2.5
    assert se == pytest.approx(math.sqrt(5 / 3) / 2)
    assert math.isnan(mean_se([3.0])[1])
