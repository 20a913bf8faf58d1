"""Gesture models from simulated basic-gesture strokes: the thesis's four HMMs and the
six-gesture HCRF, trained on routes that are never test routes, recognising held-out
users; the eq. 10 ranges of each option; features as the inference engine computes them."""

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lbg_net.guidance.features import FeatureSampler
from lbg_net.guidance.inference import InferenceEngine
from lbg_net.models.hcrf import HCRF
from lbg_net.models.hmm import GMMHMM
from lbg_net.models.modelfile import load_model
from lbg_net.sim.operators.stylus import StylusOperator, run_trial, square_task, stylus_preset
from lbg_net.study.runner import load_study
from lbg_net.training.drive import load_inference_spec
from lbg_net.training.stylus import (
    CH2_FEATURES,
    HCRF_SPEC,
    HMM_SPEC,
    StylusTrainingConfig,
    gesture_segments,
    gesture_windows,
    record,
    similarity_range,
    thesis_range,
    trial_features,
    trial_messages,
    training_routes,
)
from lbg_net.study.ch2 import route_for


ROOT = Path(__file__).resolve().parents[2]


def square_run(skill="expert", seed=5):
    return run_trial(StylusOperator(square_task(0.04), stylus_preset(skill), seed=seed))


def test_segments_follow_the_ground_truth_labels():
    X, labels = trial_features(square_run())
    segs = gesture_segments(X, labels)
    assert [lab for lab, _ in segs] == ["down", "right", "up", "left"]
    assert sum(len(s) for _, s in segs) == int(np.sum(labels >= 0))
    # during "right" the tool moves along +x on average, during "down" along -y
    by = dict(segs)
    assert by["right"][:, 3].mean() > 0 and abs(by["right"][:, 4].mean()) < by["right"][:, 3].mean()
    assert by["down"][:, 4].mean() < 0
    windows, y = gesture_windows(X, labels, 5, 5)
    assert all(w.shape == (5, 9) for w in windows) and set(y) == {"down", "right", "up", "left"}


def test_features_equal_the_engine_sampler():
    trial = square_run("novice", 6)
    X, _ = trial_features(trial)
    msgs, _ = trial_messages(trial)
    sampler = FeatureSampler(CH2_FEATURES, 0.02)
    again = np.array([sampler.sample({"stylus": m}) for m in msgs])
    np.testing.assert_array_equal(X, again)
    # acceleration: difference of consecutive 50 Hz velocities (past data only)
    np.testing.assert_allclose(X[1:, 6:], np.diff(X[:, 3:6], axis=0) / 0.02)


def test_four_gesture_hmms_and_a_six_gesture_hcrf(tiny_models):
    hmm_spec = load_inference_spec(tiny_models / HMM_SPEC)
    files = [load_model(p, expected_features=CH2_FEATURES) for p in hmm_spec.stiffness.models]
    assert {type(f.model) for f in files} == {GMMHMM}
    assert sorted(f.training["gesture"] for f in files) == ["down", "left", "right", "up"]
    assert all(f.model.n_components == 4 for f in files)
    hcrf = load_model(load_inference_spec(tiny_models / HCRF_SPEC).stiffness.models[0]).model
    assert isinstance(hcrf, HCRF) and hcrf.n_hidden == 4
    assert sorted(map(str, hcrf.classes_)) == sorted(["right", "up", "left", "down", "in", "out"])


def test_models_recognise_strokes_of_users_they_were_not_trained_on(tiny_models, tiny_config):
    report = json.loads((tiny_models / "training.json").read_text())
    assert report["accuracy"]["hmm_segments"] >= 0.8
    hmm_spec = load_inference_spec(tiny_models / HMM_SPEC)
    files = [load_model(p) for p in hmm_spec.stiffness.models]
    names = [f.training["gesture"] for f in files]
    fresh = replace(tiny_config, seed=777)
    segs = [
        s
        for r in record(fresh, "heldout")
        for s in gesture_segments(*trial_features(r.trial))
        if s[0] in names
    ]
    predicted = [names[int(np.argmax([f.model.score(s) for f in files]))] for _, s in segs]
    assert np.mean([p == lab for p, (lab, _) in zip(predicted, segs)]) >= 0.8


def test_specs_carry_the_thesis_ranges_and_run_in_the_engine(tiny_models):
    trial = square_run("novice", 77)
    msgs, _ = trial_messages(trial)
    expected = {HMM_SPEC: (-400.0, 0.0), HCRF_SPEC: (-math.log(6), 0.0)}
    for spec, (s_min, s_max) in expected.items():
        loaded = load_inference_spec(tiny_models / spec)
        m = loaded.stiffness.modulation
        assert (m.s_min, m.s_max, m.k_min, m.k_max) == pytest.approx((s_min, s_max, 0.0, 222.0))
        assert loaded.window == 5 and loaded.stiffness.filter_window == 3
        engine = InferenceEngine(loaded)
        ks = [engine.step("r", {"stylus": m}).stiffness for m in msgs]
        assert all(0.0 <= k <= 222.0 for k in ks)
        assert np.ptp(ks) > 1.0  # the gain adapts along the trial
    scales = json.loads((tiny_models / "training.json").read_text())["score_percentiles"]
    for kind in ("hmm", "hcrf"):
        assert {"p50", "share_at_k_min", "share_at_k_max"} <= set(scales[kind]["novice"])


def _segments_of(route):
    return [tuple(map(tuple, np.round(route.points[i : i + 2], 4))) for i in range(len(route.labels))]


@pytest.mark.parametrize("config", ["ch2", "ch2_small", "ch2_exp1"])
def test_no_test_route_is_a_training_route(config):
    _, cfg = load_study(ROOT / "configs" / "experiments" / f"{config}.yaml")
    train = training_routes(cfg.training)
    assert train and all(len(r.labels) == 1 for r in train)  # basic-gesture strokes only
    trained = {s for r in train for s in _segments_of(r)}
    for task in cfg.tasks:
        for subject in range(cfg.subjects):
            route = route_for(cfg, task, subject)
            assert not trained & set(_segments_of(route)), (config, task, subject)
            for r in train:
                assert not np.array_equal(r.points, route.points)
    # also with per-subject peg routes
    for subject in range(cfg.subjects):
        cfg_ps = replace(cfg, peg_route="per_subject")
        assert not trained & set(_segments_of(route_for(cfg_ps, "peg", subject)))


def test_range_options():
    rng = np.random.default_rng(0)
    expert, novice = rng.normal(100, 10, 500), rng.normal(-700, 300, 500)
    # thesis (default): [-400, 0]; the HCRF's whole posterior domain, or [-400, 0] literally
    assert similarity_range(expert, novice, StylusTrainingConfig()) == (-400.0, 0.0)
    assert similarity_range(expert, novice, StylusTrainingConfig(), "hcrf") == pytest.approx(
        (-math.log(6), 0.0)
    )
    literal = StylusTrainingConfig(hcrf_range="thesis")
    assert thesis_range("hcrf", literal) == (-400.0, 0.0)
    # mm: [-400, 0] for log-likelihoods of features in mm = + 5 * 9 * ln 1000 in SI
    shift = 5 * 9 * math.log(1000.0)
    assert thesis_range("hmm", StylusTrainingConfig(feature_units="mm")) == pytest.approx(
        (-400.0 + shift, shift)
    )
    # mean_gain: novices get the target gain on average, by construction
    s_min, s_max = similarity_range(expert, novice, StylusTrainingConfig(calibration="mean_gain"))
    assert s_max == pytest.approx(np.median(expert))
    k = 222.0 * np.clip((s_max - novice) / (s_max - s_min), 0, 1)  # eq. 10 by hand
    assert k.mean() == pytest.approx(118.0, abs=0.5)
    s_min, _ = similarity_range(
        expert, novice, StylusTrainingConfig(calibration="percentile", s_min_percentile=10)
    )
    assert s_min == pytest.approx(np.percentile(novice, 10))


def test_mm_shift_is_the_density_jacobian():
    """log p(O in mm) = log p(O in m) - n d ln 1000 for a Gaussian model: the mm option
    is exactly the thesis range applied to scores of mm features."""
    from scipy.stats import multivariate_normal

    rng = np.random.default_rng(1)
    mean, cov = rng.normal(size=9) * 0.01, np.diag(rng.uniform(1e-5, 1e-3, 9))
    window = rng.multivariate_normal(mean, cov, size=5)
    si = multivariate_normal(mean, cov).logpdf(window).sum()
    mm = multivariate_normal(1e3 * mean, 1e6 * cov).logpdf(1e3 * window).sum()
    assert si - mm == pytest.approx(5 * 9 * math.log(1000.0))


def test_bad_training_config_is_named():
    with pytest.raises(ValueError, match="hmm_gestures"):
        StylusTrainingConfig(hmm_gestures=("right", "sideways"))
    with pytest.raises(ValueError, match="users"):
        StylusTrainingConfig(users=0)
    with pytest.raises(ValueError, match="hcrf_gestures"):
        StylusTrainingConfig(hmm_gestures=("in", "out"), hcrf_gestures=("right", "left"))


def test_rerange_changes_only_the_range(tiny_models, tiny_config, tmp_path):
    from lbg_net.training.stylus import rerange

    literal = replace(tiny_config, hcrf_range="thesis", feature_units="mm")
    out = rerange(tiny_models, tmp_path / "mm", literal)
    hcrf = load_inference_spec(out / HCRF_SPEC).stiffness.modulation
    hmm = load_inference_spec(out / HMM_SPEC).stiffness.modulation
    assert (hcrf.s_min, hcrf.s_max) == (-400.0, 0.0)
    assert (hmm.s_min, hmm.s_max) == pytest.approx(thesis_range("hmm", literal))
    for p in tiny_models.glob("*.npz"):
        assert (out / p.name).read_bytes() == p.read_bytes()  # the same models
    with pytest.raises(ValueError, match="n_states"):
        rerange(tiny_models, tmp_path / "no", replace(tiny_config, n_states=7))


def test_pretest_range_is_the_recognition_threshold_of_its_own_cohort(tiny_models, tiny_config, tmp_path):
    """calibration: pretest: GS_min = the balanced-error argmin over the pretest experts' and
    novices' windows (scored again here through the written spec), GS_max as printed; the
    curve in training.json and pretest.png; the cohort's people and seeds are their own."""
    from lbg_net.training.pretest import recognition_threshold
    from lbg_net.training.stylus import (group_ids, pretest_ids, rerange, thesis_range,
                                         window_similarities)

    cfg = replace(tiny_config, calibration="pretest", feature_units="mm")
    out = rerange(tiny_models, tmp_path / "pretest", cfg)
    report = json.loads((out / "training.json").read_text())
    assert (out / "pretest.png").read_bytes()[:4] == b"\x89PNG"
    experts = [r.trial for r in record(cfg, "pretest_expert")]
    novices = [r.trial for r in record(cfg, "novice")]
    for kind, spec, gestures in (("hmm", HMM_SPEC, cfg.hmm_gestures), ("hcrf", HCRF_SPEC, cfg.hcrf_gestures)):
        m = load_inference_spec(out / spec).stiffness.modulation
        pre = report["ranges"][kind]["pretest"]
        assert m.s_max == pytest.approx(thesis_range(kind, cfg)[1])  # printed upper end
        assert m.s_min == pytest.approx(pre["threshold"]) and m.s_min < m.s_max
        t, curve = recognition_threshold(window_similarities(out / spec, experts, gestures),
                                         window_similarities(out / spec, novices, gestures))
        assert t == pytest.approx(m.s_min) and pre["min_error"] == pytest.approx(curve.min_error)
        assert pre["min_error"] == pytest.approx(min(pre["curve"]["error"]))
        assert pre["min_error"] < 0.5  # the models tell the cohort's experts from its novices
    # the HMM threshold in mm log-likelihoods lies in the printed [-400, 0]
    assert -400.0 < report["ranges"]["hmm"]["pretest"]["threshold_in_feature_units"] < 0.0
    ids = pretest_ids(cfg)
    for group in ("train", "heldout"):
        other = group_ids(cfg, group)
        assert not ids["seeds"] & other["seeds"] and not ids["people"] & other["people"]
    assert {u["user"] for u in report["pretest_cohort"]["pretest_expert"]} == {"pretest_expert1",
                                                                               "pretest_expert2"}


def test_pretest_range_in_si_is_refused_by_name(tiny_models, tiny_config, tmp_path):
    from lbg_net.errors import ConfigError
    from lbg_net.training.stylus import rerange

    with pytest.raises(ConfigError, match="training.calibration: hmm: the pretest threshold .* not below "
                                          "the printed upper end 0 .*feature_units: mm"):
        rerange(tiny_models, tmp_path / "si", replace(tiny_config, calibration="pretest"))


def test_pretest_cohort_overlapping_a_study_arm_stops_before_anything_is_written(tmp_path):
    """32 subjects and training.seed 8000: the study's trial seeds reach the pretest cohort's."""
    import subprocess
    import sys

    from lbg_net.errors import ConfigError

    config = tmp_path / "overlap.yaml"
    config.write_text("study: ch2\nsubjects: 32\ntasks: [square]\nmodes: [NHG, HMM-HG]\n"
                      "training: {calibration: pretest, seed: 8000}\n")
    with pytest.raises(ConfigError, match=r"overlap\.yaml: training\.seed: the pretest cohort shares "
                                          r"\d+ seeds with study arm NHG"):
        load_study(config)
    ok = tmp_path / "ok.yaml"
    ok.write_text(config.read_text().replace("seed: 8000", "seed: 1000"))
    load_study(ok)  # the default training seed keeps the cohort apart
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, "-m", "lbg_net.cli", "experiment", str(config), "--out", str(out),
                          "--quiet"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and "training.seed" in run.stderr and "overlap.yaml" in run.stderr
    assert not out.exists()
