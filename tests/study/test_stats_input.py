"""Bad input to the two-way ANOVA, the cell builder and Mauchly's test gets a ValueError
that names the factor, level or subject; the hand-worked two-way example checks the sums
of squares without any library."""

from __future__ import annotations

import numpy as np
import pytest

from lbg_net.study.stats import mauchly_test, rm_anova_two_way, simple_effects, within_cells

FACTORS = ("mode", "task")
LEVELS = (("NHG", "CS-HG", "HMM-HG"), ("square", "peg"))


def test_two_way_hand_example():
    # 2 subjects x 2 x 2 with y[s, a, b] = s + 2a + 3b + (a*b interaction 1) + residual +-0.5
    y = np.array([[[0.0, 3.0], [2.0, 6.0]], [[1.0, 4.0], [3.0, 7.0]]])
    y[0] += np.array([[0.5, -0.5], [-0.5, 0.5]])
    y[1] -= np.array([[0.5, -0.5], [-0.5, 0.5]])
    res = rm_anova_two_way(y)
    # cell means [[0.5, 3.5], [2.5, 6.5]]: A effect +-1.25, B effect +-1.75, AB +-0.25 per cell,
    # each on 8 values; subject means 2.75, 3.75 (SS_S = 4 * 2 * 0.25 = 2); residual +-0.5 -> SS 2
    assert res.a.ss_effect == pytest.approx(8 * 1.25**2)
    assert res.b.ss_effect == pytest.approx(8 * 1.75**2)
    assert res.interaction.ss_effect == pytest.approx(8 * 0.25**2)
    assert res.a.ss_subjects == pytest.approx(2.0)
    assert res.a.ss_error == pytest.approx(0.0, abs=1e-12) and res.b.ss_error == pytest.approx(0.0, abs=1e-12)
    assert res.interaction.ss_error == pytest.approx(2.0)
    assert res.interaction.f == pytest.approx(0.5 / 2.0)
    assert res.a.f == float("inf") and res.a.p == 0.0  # no A x subject variance at all


def test_nan_names_the_subject_and_cell():
    y = np.ones((4, 3, 2)) + np.arange(24).reshape(4, 3, 2) ** 0.5
    y[2, 1, 0] = np.nan
    with pytest.raises(ValueError, match=r"subject 2, mode=CS-HG, task=square: value is nan"):
        rm_anova_two_way(y, FACTORS, LEVELS)
    with pytest.raises(ValueError, match=r"subject 2, mode=CS-HG, task=square"):
        simple_effects(y, FACTORS, LEVELS)


def test_too_few_subjects_and_one_level_factors():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match=r"mode x task repeated-measures ANOVA needs >= 2 subjects \(got 1\)"):
        rm_anova_two_way(rng.normal(size=(1, 3, 2)), FACTORS, LEVELS)
    with pytest.raises(ValueError, match=r"factor 'task' has 1 level\(s\) \(peg\)"):
        rm_anova_two_way(rng.normal(size=(5, 3, 1)), FACTORS, (LEVELS[0], ("peg",)))
    with pytest.raises(ValueError, match=r"factor 'mode': 2 level names for 3 levels"):
        rm_anova_two_way(rng.normal(size=(5, 3, 2)), FACTORS, (("NHG", "CS-HG"), LEVELS[1]))
    with pytest.raises(ValueError, match="Mauchly's test of factor 'mode' \\(4 levels\\) needs at least 4"):
        mauchly_test(rng.normal(size=(3, 4)), factor="mode")
    with pytest.raises(ValueError, match=r"subject 1, mode level 2: value is inf"):
        mauchly_test(np.array([[1.0, 2, 3], [1, 2, np.inf], [3, 2, 1], [0, 1, 1]]), factor="mode")


def test_too_few_subjects_for_mauchly_leaves_the_anova_without_it():
    rng = np.random.default_rng(1)
    res = rm_anova_two_way(rng.normal(size=(3, 4, 2)), FACTORS)
    assert res.a.mauchly is None  # 3 subjects cannot test 3 contrasts
    assert res.b.mauchly.w == 1.0  # one df: spherical by definition
    assert np.isfinite(res.a.epsilon_gg) and np.isfinite(res.a.p_gg)


def _long(drop=None, duplicate=None, value=None):
    rows = [(f"s{i}", m, t, float(i + j + 2 * k))
            for i in range(3) for j, m in enumerate(LEVELS[0]) for k, t in enumerate(LEVELS[1])]
    if drop is not None:
        rows = [r for r in rows if r[:3] != drop]
    if duplicate is not None:
        rows.append(next(r for r in rows if r[:3] == duplicate))
    if value is not None:
        rows = [(*r[:3], value[1]) if r[:3] == value[0] else r for r in rows]
    return [list(c) for c in zip(*rows)]


def test_within_cells_builds_the_array_in_level_order():
    s, lv, y = within_cells(*_long(), factors=FACTORS, levels=(None, ("peg", "square")))
    assert s == ("s0", "s1", "s2") and lv == (LEVELS[0], ("peg", "square"))
    assert y.shape == (3, 3, 2) and y[1, 2, 0] == 1 + 2 + 2  # s1, HMM-HG, peg
    res = rm_anova_two_way(y, FACTORS, lv)
    assert res.a.f == float("inf")  # the data is exactly additive: no error at all


def test_within_cells_rejects_an_unbalanced_design():
    with pytest.raises(ValueError, match=r"unbalanced within-subject design: subject 's1' has no "
                                         r"value for mode=HMM-HG, task=peg \(1 missing"):
        within_cells(*_long(drop=("s1", "HMM-HG", "peg")), factors=FACTORS)
    with pytest.raises(ValueError, match=r"subject 's0', mode=NHG, task=square: more than one value"):
        within_cells(*_long(duplicate=("s0", "NHG", "square")), factors=FACTORS)
    with pytest.raises(ValueError, match=r"subject 's2', mode=CS-HG, task=peg: value is nan"):
        within_cells(*_long(value=(("s2", "CS-HG", "peg"), float("nan"))), factors=FACTORS)
    with pytest.raises(ValueError, match=r"subject 's0': unknown task level 'square'"):
        within_cells(*_long(), factors=FACTORS, levels=(None, ("peg", "maze")))
