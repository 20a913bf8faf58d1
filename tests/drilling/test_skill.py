"""Simulated drilling operators, skill HCRFs, skill discrimination, Table 5 recognition and LbG.

Fast setting: 1 mm phantom with a 1.5 mm cortical shell, the 14 mm head path.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from lbg_net.sim.operators.drilling import SKILL_LEVELS, DrillTrialSetup, drilling_world, run_trial
from lbg_net.control.modulation import LinearModulation
from lbg_net.guidance.drilling import (
    DrillingLbG,
    SkillModelParams,
    SkillModels,
    discrimination_rate,
    pretest_ms_min,
    recognition_loo,
    trial_windows,
)
from lbg_net.sim.drilling.volume import Layer
from lbg_net.study.metrics import rmse_to_path

# 18 simulated trials at 1 kHz: ~40 s on an idle 2-core machine, many minutes on a loaded one
pytestmark = [pytest.mark.slow, pytest.mark.timeout(1800)]
PARAMS = SkillModelParams(max_iter=30)
SUBJECTS, TRIALS = 2, 3
SETUP = DrillTrialSetup(max_time_s=40.0)


@pytest.fixture(scope="module")
def world():
    return drilling_world(1e-3, 0.0015, "head")


@pytest.fixture(scope="module")
def data(world):
    """{level: [[trial per repetition] per subject]}, each subject's skill drawn once."""
    volume, path = world
    rng = np.random.default_rng(11)
    out = {}
    for level in ("expert", "resident"):
        out[level] = []
        for _ in range(SUBJECTS):
            skill = SKILL_LEVELS[level].draw(rng)
            out[level].append([run_trial(volume, path, skill, rng, setup=SETUP) for _ in range(TRIALS)])
    return out


@pytest.fixture(scope="module")
def models(data):
    """Trained on each subject's first two trials; the third trials are held out."""
    return SkillModels(PARAMS).fit([t for s in data["expert"] for t in s[:2]],
                                   [t for s in data["resident"] for t in s[:2]])


def test_trials_reach_the_target_through_the_layers(data, world):
    _, path = world
    for level in data:
        for subject in data[level]:
            for trial in subject:
                assert trial.completed
                assert trial.features.shape == (len(trial.t), 12)
                # 50 Hz block means: t steps of 20 ms
                assert np.allclose(np.diff(trial.t), 0.02)
                seen = set(np.unique(trial.labels))
                assert {Layer.NONE, Layer.CORTICAL, Layer.CANCELLOUS, Layer.NECROSIS} <= seen
                # the tip ends at the planned target (projection within 0.5 mm + lateral error)
                assert np.linalg.norm(trial.position[-1] - path[1]) < 4e-3


def test_residents_deviate_more_than_experts(data):
    def mean_rmse(level):
        return np.mean([rmse_to_path(t.position[t.in_bone], t.planned) for s in data[level] for t in s])

    assert mean_rmse("resident") > 1.3 * mean_rmse("expert")


def test_skill_discrimination_on_held_out_trials(data, models):
    """Every method classifies every held-out trial; the rates are reported, not asserted."""
    held_out = [s[2] for s in data["expert"]] + [s[2] for s in data["resident"]]
    truth = ["expert"] * SUBJECTS + ["resident"] * SUBJECTS
    for method in ("label_vote", "sum", "threshold"):
        rate = discrimination_rate(models, held_out, truth, method)
        print(f"\nskill discrimination ({method}) on {len(held_out)} held-out trials: {100 * rate:.1f} %")
        assert {models.classify(t, method) for t in held_out} <= {"expert", "resident"}
    # the trained cut lies between the two levels' mean gaps on the training trials
    gaps = {lv: np.mean([models.trial_scores(t).gap for s in data[lv] for t in s[:2]]) for lv in data}
    assert min(gaps.values()) <= models.threshold_ <= max(gaps.values())


def test_models_have_the_thesis_sizes(models):
    assert models.expert_.n_hidden == 9 and models.resident_.n_hidden == 12
    assert set(models.expert_.classes_) >= {"none", "cortical", "cancellous", "necrosis"}


def test_leave_one_out_recognition_rates(data):
    trials = [t for s in data["expert"] for t in s][:4]
    n_windows = sum(len(trial_windows(t)[0]) for t in trials)
    report = recognition_loo(trials, 9, PARAMS)
    print(f"\nexpert LOO recognition over {len(trials)} trials:\n{report.format()}")
    assert report.confusion.sum() == n_windows
    rates = report.recognition_rate
    assert np.all((rates >= 0) & (rates <= 1))
    assert report.accuracy > 0.5  # far above chance for 4 layers


def test_windows_carry_the_majority_layer(data):
    trial = data["expert"][0][0]
    windows, labels = trial_windows(trial, window=5, step=5)
    assert len(windows) == len(trial.t) // 5
    for i in range(0, len(labels), 7):
        block = trial.labels[5 * i:5 * i + 5]
        assert labels[i] == Layer(np.bincount(block).argmax()).name.lower()


def test_gain_follows_eq17_and_the_moving_average(models, data):
    trial = data["resident"][0][0]
    lbg = DrillingLbG(models.expert_)
    ms, gains = [], []
    for row in trial.features:
        gains.append(lbg.update(row))
        ms.append(lbg.last_similarity)
    ms = np.array(ms)
    # eq. 15 literally is a log posterior: within [-ln |Y|, 0]
    assert np.all(ms <= 1e-12) and np.all(ms >= -math.log(len(models.expert_.classes_)) - 1e-9)
    k = 250.0 * np.clip(ms / -2500.0, 0, 1)
    expected = np.array([k[max(0, i - 2):i + 1].mean() for i in range(len(k))])
    assert np.allclose(gains, expected)


def test_calibrated_lbg_reduces_resident_rmse_on_a_seeded_pair(world, data, models):
    volume, path = world
    residents = [t for s in data["resident"] for t in s[:2]]
    ms_min = pretest_ms_min(models.expert_, residents)
    modulation = LinearModulation(s_min=ms_min, s_max=0.0, k_min=0.0, k_max=250.0)
    skill = SKILL_LEVELS["resident"].draw(np.random.default_rng(5))
    free = run_trial(volume, path, skill, np.random.default_rng(6), setup=SETUP)
    guided = run_trial(volume, path, skill, np.random.default_rng(6), setup=SETUP,
                       guidance=DrillingLbG(models.expert_, modulation=modulation))
    e_free = rmse_to_path(free.position[free.in_bone], path)
    e_guided = rmse_to_path(guided.position[guided.in_bone], path)
    print(f"\nresident RMSE without guidance {1e3 * e_free:.2f} mm, with LbG {1e3 * e_guided:.2f} mm "
          f"(mean K {guided.gain.mean():.0f} N/m, MS_min {ms_min:.3g})")
    assert guided.gain.max() > 0 and free.gain.max() == 0
    assert e_guided < e_free  # a spring toward the path, K >= 0: physics, not a tuned result


@pytest.mark.timeout(60)
def test_operator_rejects_curved_paths(world):
    volume, path = world
    bent = np.array([path[0], (path[0] + path[1]) / 2 + [0, 1e-3, 0], path[1]])
    with pytest.raises(ValueError, match="straight"):
        run_trial(volume, bent, SKILL_LEVELS["expert"].mean, np.random.default_rng(0))


def test_mm_features_give_the_same_models_and_similarity(data):
    """feature_units: mm scales position, velocity, acceleration by 1000 before the HCRF; its
    per-feature standardisation makes MS unit-free (the printed [-2500, 0] covers the same MS)."""
    from dataclasses import replace

    from lbg_net.guidance.drilling import motion_similarities

    train_e = [t for s in data["expert"] for t in s[:1]]
    train_r = [t for s in data["resident"] for t in s[:1]]
    quick = replace(PARAMS, max_iter=10)
    si = SkillModels(quick).fit(train_e, train_r)
    mm = SkillModels(replace(quick, feature_units="mm")).fit(train_e, train_r)
    np.testing.assert_allclose(mm.expert_.feature_mean_[:9], 1e3 * si.expert_.feature_mean_[:9], rtol=1e-9)
    held = data["resident"][0][2]
    a, b = si.trial_scores(held), mm.trial_scores(held)
    np.testing.assert_allclose(b.expert_ms, a.expert_ms, atol=1e-6)
    ms_si = motion_similarities(si.expert_, [held])[0]
    ms_mm = motion_similarities(mm.expert_, [held], feature_units="mm")[0]
    np.testing.assert_allclose(ms_mm, ms_si, atol=1e-6)
    # the models see what they were trained on: mm models fed SI features give other scores
    assert not np.allclose(motion_similarities(mm.expert_, [held])[0], ms_si, atol=1e-3)
    with pytest.raises(ValueError, match="feature_units"):
        SkillModelParams(feature_units="inch")


def test_pretest_range_is_the_recognition_threshold_of_the_cohort(data, models):
    """MS_min of ms_range: pretest: the balanced-error threshold between the expert HCRF's MS
    on the pretest experts' full windows and on the pretest residents'."""
    from lbg_net.guidance.drilling import motion_similarities
    from lbg_net.study.ch3 import Config, _Subject, pretest_ranges
    from lbg_net.training.pretest import recognition_threshold

    cfg = Config(ms_range="pretest", compare_options=("none", "true_layer/pretest"))
    cohort = {"P-E": [_Subject("P-E-01", "expert", "P-E", 0, [data["expert"][0][2], data["expert"][1][2]])],
              "P-R": [_Subject("P-R-01", "resident", "P-R", 0, [data["resident"][0][2], data["resident"][1][2]])]}
    ms_min, curves = pretest_ranges(models.expert_, cohort, cfg)
    assert set(ms_min) == {"max", "true_layer"}
    e = np.concatenate([v[4:] for v in motion_similarities(models.expert_, cohort["P-E"][0].trials)])
    r = np.concatenate([v[4:] for v in motion_similarities(models.expert_, cohort["P-R"][0].trials)])
    t, curve = recognition_threshold(e, r)
    assert ms_min["max"] == pytest.approx(min(t, -1e-6)) and curves["max"].min_error == curve.min_error
    assert -math.log(5) <= ms_min["max"] < 0.0  # a log posterior over the five layers
    assert curves["max"].n_expert == e.size and curves["max"].n_novice == r.size
