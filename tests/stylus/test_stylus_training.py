"""Gesture models from simulated expert demonstrations: segments follow the operator's
labels, per-gesture HMMs recognise held-out segments, model files and inference specs
load, features match what the inference engine computes."""

import json

import numpy as np
import pytest
from lbg_net.sim.operators.stylus import square_task

from lbg_net.guidance.features import FeatureSampler
from lbg_net.guidance.inference import InferenceEngine
from lbg_net.models.hcrf import HCRF
from lbg_net.models.hmm import GMMHMM
from lbg_net.models.modelfile import load_model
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
    trial_features,
    trial_messages,
)


def test_segments_follow_the_ground_truth_labels():
    trial = record([square_task(0.04)], "expert", 1, seed=5)[0]
    X, labels = trial_features(trial)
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
    trial = record([square_task(0.04)], "novice", 1, seed=6)[0]
    X, _ = trial_features(trial)
    msgs, _ = trial_messages(trial)
    sampler = FeatureSampler(CH2_FEATURES, 0.02)
    again = np.array([sampler.sample({"stylus": m}) for m in msgs])
    np.testing.assert_array_equal(X, again)
    # acceleration: difference of consecutive 50 Hz velocities (past data only)
    np.testing.assert_allclose(X[1:, 6:], np.diff(X[:, 3:6], axis=0) / 0.02)


def test_trained_models_load_and_recognise_held_out_segments(tiny_models):
    hmm_spec = load_inference_spec(tiny_models / HMM_SPEC)
    files = [load_model(p, expected_features=CH2_FEATURES) for p in hmm_spec.stiffness.models]
    assert {type(f.model) for f in files} == {GMMHMM}
    assert sorted(f.training["gesture"] for f in files) == sorted(
        ["right", "up", "left", "down", "in", "out"]
    )
    assert all(f.model.n_components == 4 for f in files)
    hcrf = load_model(load_inference_spec(tiny_models / HCRF_SPEC).stiffness.models[0]).model
    assert isinstance(hcrf, HCRF) and hcrf.n_hidden == 4
    # fresh held-out expert runs of the square (other seeds than training)
    held = record([square_task(0.05)], "expert", 3, seed=4242)
    segs = [s for t in held for s in gesture_segments(*trial_features(t))]
    names = [f.training["gesture"] for f in files]
    predicted = [names[int(np.argmax([f.model.score(s) for f in files]))] for _, s in segs]
    acc = np.mean([p == lab for p, (lab, _) in zip(predicted, segs)])
    assert acc >= 0.8, acc
    report = json.loads((tiny_models / "training.json").read_text())
    assert report["accuracy"]["hmm_segments"] >= 0.8


def test_specs_run_in_the_inference_engine(tiny_models):
    trial = record([square_task(0.05)], "novice", 1, seed=77)[0]
    msgs, _ = trial_messages(trial)
    for spec in (HMM_SPEC, HCRF_SPEC):
        loaded = load_inference_spec(tiny_models / spec)
        assert loaded.window == 5 and loaded.stiffness.filter_window == 3
        assert (loaded.stiffness.modulation.k_min, loaded.stiffness.modulation.k_max) == (
            0.0,
            222.0,
        )
        engine = InferenceEngine(loaded)
        ks = [engine.step("r", {"stylus": m}).stiffness for m in msgs]
        assert all(0.0 <= k <= 222.0 for k in ks)
        assert np.ptp(ks) > 1.0  # the gain adapts along the trial


def test_calibrated_range_matches_the_target_mean_gain():
    rng = np.random.default_rng(0)
    expert, novice = rng.normal(100, 10, 500), rng.normal(-700, 300, 500)
    cfg = StylusTrainingConfig(target_gain=118.0)
    s_min, s_max = similarity_range(expert, novice, cfg)
    assert s_max == pytest.approx(np.median(expert))
    k = 222.0 * np.clip((s_max - novice) / (s_max - s_min), 0, 1)  # eq. 10 by hand
    assert k.mean() == pytest.approx(118.0, abs=0.5)
    assert similarity_range(expert, novice, StylusTrainingConfig(calibration="thesis")) == (
        -400.0,
        0.0,
    )
    s_min, _ = similarity_range(
        expert, novice, StylusTrainingConfig(calibration="percentile", s_min_percentile=10)
    )
    assert s_min == pytest.approx(np.percentile(novice, 10))
