"""The pretest recipe's threshold (lbg_net.training.pretest): the balanced window
recognition error, its argmin against the analytic Bayes boundary, ties, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from lbg_net.errors import ConfigError
from lbg_net.training.pretest import (bayes_threshold_gaussian, check_cohort_disjoint, error_curve,
                                      plot_curves, recognition_threshold)


@pytest.mark.parametrize("mu_e, sd_e, mu_n, sd_n", [(0.0, 1.0, -4.0, 1.0), (-50.0, 10.0, -120.0, 25.0)])
def test_recovers_the_bayes_threshold_of_two_gaussians(mu_e, sd_e, mu_n, sd_n):
    rng = np.random.default_rng(7)
    expert = rng.normal(mu_e, sd_e, 40_000)
    novice = rng.normal(mu_n, sd_n, 25_000)  # unequal class sizes: the balanced error ignores them
    t, curve = recognition_threshold(expert, novice)
    bayes = bayes_threshold_gaussian(mu_e, sd_e, mu_n, sd_n)
    if sd_e == sd_n:
        assert bayes == pytest.approx(0.5 * (mu_e + mu_n))
    # the argmin of an empirical error is within a few % of the smaller sd of the analytic one
    assert abs(t - bayes) < 0.06 * min(sd_e, sd_n) + 0.02 * abs(mu_e - mu_n)
    from scipy.stats import norm
    analytic = 0.5 * (norm.cdf(bayes, mu_e, sd_e) + norm.sf(bayes, mu_n, sd_n))
    assert curve.min_error == pytest.approx(analytic, abs=0.01)
    assert curve.min_error == pytest.approx(curve.error.min())
    assert curve.thresholds[0] < min(expert.min(), novice.min())
    assert curve.thresholds[-1] > max(expert.max(), novice.max())


def test_unequal_variances_move_the_threshold_off_the_midpoint():
    bayes = bayes_threshold_gaussian(0.0, 1.0, -10.0, 5.0)
    assert bayes > -5.0  # the wide novice class claims more of the gap
    rng = np.random.default_rng(3)
    t, _ = recognition_threshold(rng.normal(0, 1, 50_000), rng.normal(-10, 5, 50_000))
    assert t == pytest.approx(bayes, abs=0.15)


def test_error_definition_counts_each_class_once():
    err, ee, ne = error_curve([1.0, 2.0, 3.0, 4.0], [0.0, 2.5], [2.25])
    assert ee[0] == pytest.approx(0.5)    # experts 1, 2 below 2.25: called novice
    assert ne[0] == pytest.approx(0.5)    # novice 2.5 >= 2.25: called expert
    assert err[0] == pytest.approx(0.5)


def test_ties_give_the_middle_tied_candidate():
    t, curve = recognition_threshold([10.0, 11.0, 12.0], [0.0, 1.0, 2.0])
    assert curve.min_error == 0.0
    assert t == pytest.approx(6.0)  # the one zero-error midpoint: between 2 and 10
    # two tied stretches of 1/8 error: (2, 5) (novice 8 called expert) and (8, 10) (expert 5
    # called novice); (5, 8) errs on both (1/4); tied candidates 3.5 and 9: the lower middle one,
    # never a point between them (6.25 would err 1/4)
    t, curve = recognition_threshold([5.0, 10.0, 11.0, 12.0], [0.0, 1.0, 2.0, 8.0])
    assert curve.min_error == pytest.approx(0.125)
    assert t == pytest.approx(3.5)
    assert error_curve([5.0, 10.0, 11.0, 12.0], [0.0, 1.0, 2.0, 8.0], [t])[0][0] == curve.min_error
    # a flat stretch of three candidates (2, 5, 8 all err 1/3: crossing 4 and 6, where an expert
    # and a novice window coincide, trades one error for the other): the middle one
    t, curve = recognition_threshold([4.0, 6.0, 10.0], [0.0, 4.0, 6.0])
    assert curve.min_error == pytest.approx(1 / 3) and t == pytest.approx(5.0)


def test_minus_infinity_counts_as_below_every_threshold():
    t, curve = recognition_threshold([0.0, 1.0], [-np.inf, -3.0])
    assert curve.min_error == 0.0 and -3.0 < t < 0.0


@pytest.mark.parametrize("expert, novice, match", [
    ([], [1.0], "no expert windows"), ([1.0], [], "no novice windows"),
    ([1.0, np.nan], [0.0], "NaN expert"), ([1.0], [np.nan], "NaN novice"),
    ([np.inf], [-np.inf], "no finite score"),
])
def test_degenerate_input_raises_a_clear_error(expert, novice, match):
    with pytest.raises(ValueError, match=match):
        recognition_threshold(expert, novice)


def test_curve_json_and_png(tmp_path):
    rng = np.random.default_rng(0)
    t, curve = recognition_threshold(rng.normal(0, 1, 3000), rng.normal(-3, 1, 3000))
    d = curve.to_dict(max_points=50)
    assert d["threshold"] == t and len(d["curve"]["threshold"]) <= 51
    assert d["n_expert_windows"] == 3000 and d["min_error"] == pytest.approx(curve.min_error)
    png = plot_curves({"hmm": curve}, tmp_path / "pretest.png", title="x")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_overlapping_cohort_names_the_key():
    check_cohort_disjoint({"seeds": {1, 2}}, {"study arm E-NG/seeds": {3}}, key="pretest_seed")
    with pytest.raises(ConfigError, match=r"f\.yaml: pretest_seed: .*shares 1 seeds with study arm E-NG"):
        check_cohort_disjoint({"seeds": {1, 2}}, {"study arm E-NG/seeds": {2, 5}}, file="f.yaml",
                              key="pretest_seed")
