import csv
import math

import numpy as np
import pytest
from scipy import stats as sps

from lbg_net.study.report import (
    bar_chart,
    format_table,
    summarize,
    to_rows,
    write_csv,
    write_report,
)
from lbg_net.study.stats import (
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


def test_greenhouse_geisser_matches_orthonormal_contrast_form():
    # Box's epsilon from the eigenvalues of the covariance of orthonormal contrasts:
    # eps = (sum lambda)^2 / ((k-1) sum lambda^2) -- a different route to the same number.
    rng = np.random.default_rng(6)
    y = rng.normal(size=(15, 4)) * np.array([1.0, 2.0, 0.5, 3.0])
    k = y.shape[1]
    helmert = np.zeros((k, k - 1))
    for c in range(1, k):
        helmert[:c, c - 1] = 1.0
        helmert[c, c - 1] = -c
        helmert[:, c - 1] /= np.linalg.norm(helmert[:, c - 1])
    lam = np.linalg.eigvalsh(helmert.T @ np.cov(y, rowvar=False) @ helmert)
    expected = lam.sum() ** 2 / ((k - 1) * (lam**2).sum())
    assert greenhouse_geisser_epsilon(y) == pytest.approx(expected)
    assert expected < 0.9  # unequal variances: clearly non-spherical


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


# ---- report.py (tables, CSV, charts) -------------------------------------------------

MODES = ["NG", "SG-VIC", "MG-VIC"]


def _study(seed=0, n=10):
    rng = np.random.default_rng(seed)
    rows = []
    for s in range(n):
        skill = rng.normal(0, 3)
        for j, mode in enumerate(MODES):
            for rep in range(2):  # two trials per subject and mode
                rows.append({"subject": f"s{s:02d}", "mode": mode, "trial": rep,
                             "time_s": 60 - 6 * j + skill + rng.normal(0, 1),
                             "noise": rng.normal(0, 1)})
    rows[0]["remark"] = "sensor glitch"  # a column only one trial has
    return rows


def test_summarize_repeated_means_and_test():
    rows = _study()
    time_summary, noise_summary = summarize(rows, ["time_s", "noise"], modes=MODES)
    # per-mode mean across subjects equals the mean of per-subject means, computed directly
    for j, mode in enumerate(MODES):
        per_subject = [np.mean([r["time_s"] for r in rows if r["subject"] == s and
                                r["mode"] == mode]) for s in sorted({r["subject"] for r in rows})]
        ms = time_summary.modes[j]
        assert ms.n == 10
        assert ms.mean == pytest.approx(np.mean(per_subject))
        assert ms.se == pytest.approx(np.std(per_subject, ddof=1) / np.sqrt(10))
    assert (time_summary.anova.df_effect, time_summary.anova.df_error) == (2, 18)
    assert time_summary.anova.p < 1e-6
    assert {(p.a, p.b) for p in time_summary.significant_pairs} == {
        ("NG", "SG-VIC"), ("NG", "MG-VIC"), ("SG-VIC", "MG-VIC")}
    assert noise_summary.anova.p > 0.001


def test_summarize_between_with_tukey_and_column_input():
    rows = _study(seed=1)
    cols = {k: [r.get(k) for r in rows] for k in ("subject", "mode", "time_s")}
    (s,) = summarize(cols, ["time_s"], modes=MODES, design="between", posthoc="tukey")
    assert s.anova.design == "one-way" and (s.anova.df_effect, s.anova.df_error) == (2, 27)
    assert all(p.method == "Tukey-Kramer" for p in s.pairs)
    assert len(to_rows(cols)) == len(rows)


def test_table_text_has_every_mode_and_the_f_test():
    summaries = summarize(_study(), ["time_s", "noise"], modes=MODES)
    text = format_table(summaries, title="Table 7 (simulated)")
    lines = text.splitlines()
    assert lines[0] == "Table 7 (simulated)"
    assert all(f"Mean±SE {m}" in lines[1] for m in MODES)
    a = summaries[0].anova
    assert f"F(2,18) = {a.f:.2f}" in text and "< 0.001" in text
    assert "NG vs MG-VIC" in text
    m = summaries[0].modes[0]
    assert f"{m.mean:.2f}±{m.se:.2f}" in text
    m = summaries[1].modes[2]
    assert f"{m.mean:.4f}±{m.se:.4f}" in format_table(summaries, digits={"noise": 4})


def test_too_few_subjects_is_reported_not_raised():
    rows = [{"subject": "a", "mode": "NG", "x": 1.0}, {"subject": "a", "mode": "MG-VIC", "x": 2.0}]
    (s,) = summarize(rows, ["x"])
    assert s.anova is None and s.note
    assert "n/a" in format_table([s])


def test_csv_has_every_column_and_row(tmp_path):
    rows = _study()
    path = write_csv(rows, tmp_path / "out" / "trials.csv")
    with path.open() as fh:
        reader = csv.DictReader(fh)
        got = list(reader)
    assert reader.fieldnames[:2] == ["subject", "mode"]
    assert set(reader.fieldnames) == {"subject", "mode", "trial", "time_s", "noise", "remark"}
    assert len(got) == len(rows)
    assert got[0]["remark"] == "sensor glitch" and got[1]["remark"] == ""
    assert float(got[5]["time_s"]) == pytest.approx(rows[5]["time_s"])


def test_bar_chart_png(tmp_path):
    import matplotlib.image as mpimg

    (s,) = summarize(_study(), ["time_s"], modes=MODES)
    path = bar_chart(s, tmp_path / "time.png", dpi=100, size_in=(4.0, 3.0))
    img = mpimg.imread(path)
    assert img.shape[:2] == (300, 400)
    assert img.std() > 0.01  # something was drawn


def test_write_report(tmp_path):
    table = write_report(_study(), ["time_s", "noise"], tmp_path, modes=MODES)
    assert (tmp_path / "trials.csv").exists() and (tmp_path / "table.txt").read_text() == table
    assert (tmp_path / "time_s.png").exists() and (tmp_path / "noise.png").exists()
