"""Metrics, cross-validation, HMM classifier and skill discrimination."""

import numpy as np
import pytest

from lbg_net.models.classify import HMMClassifier, SkillDiscriminator
from lbg_net.models.crossval import cross_validate, evaluate, k_fold, leave_one_out
from lbg_net.models.hmm import GMMHMM
from lbg_net.models.synthetic import gestures


def test_report_rates_from_a_hand_counted_confusion():
    report = evaluate(["a", "a", "b", "b", "c"], ["a", "b", "b", "b", "a"])
    np.testing.assert_array_equal(report.confusion, [[1, 1, 0], [0, 2, 0], [1, 0, 0]])
    assert report.accuracy == pytest.approx(3 / 5)
    np.testing.assert_allclose(report.recognition_rate, [0.5, 1.0, 0.0])
    # eq. 11 one-vs-rest: a: TP1 FP1 FN1 TN2; b: TP2 FP1 FN0 TN2; c: TP0 FP0 FN1 TN4
    np.testing.assert_allclose(report.binary_accuracy, [3 / 5, 4 / 5, 4 / 5])
    text = report.format()
    assert "accuracy: 60.0 %" in text and "confusion" in text


def test_k_fold_is_a_stratified_partition():
    y = np.array(["a"] * 10 + ["b"] * 7 + ["c"] * 5)
    folds = k_fold(y, 4, random_state=0)
    tested = np.concatenate([test for _, test in folds])
    np.testing.assert_array_equal(np.sort(tested), np.arange(len(y)))
    for train, test in folds:
        assert not set(train) & set(test) and len(train) + len(test) == len(y)
        for label, total in (("a", 10), ("b", 7), ("c", 5)):
            assert abs(np.sum(y[test] == label) - total / 4) <= 1


def test_leave_one_out_by_group():
    folds = leave_one_out(6, groups=[0, 0, 1, 1, 2, 2])
    assert [test.tolist() for _, test in folds] == [[0, 1], [2, 3], [4, 5]]
    assert len(leave_one_out(4)) == 4


@pytest.fixture(scope="module")
def gesture_data():
    return gestures(12, seed=10), gestures(6, seed=11)


def hmm_template(**kw):
    # Few states: 9-D full covariances need ~100 samples per state not to overfit.
    return GMMHMM(3, 1, topology="bakis", n_iter=15, random_state=0, **kw)


def test_features_of_variance_1e_minus_4_and_1e2_lose_no_accuracy(gesture_data):
    """Per-class Bakis HMMs with the default (relative) covariance floor classify gestures
    whose velocities are rescaled to variance 1e-4 and positions and accelerations to 1e2
    exactly as they classify the same data standardised. The absolute floor of before
    (1e-3 feature units²) buries the velocities under the floor and loses a third."""
    (train, y_train), (test, y_test) = gesture_data
    X = np.vstack(train)
    mean, std = X.mean(axis=0), X.std(axis=0)
    target = np.r_[[1e2] * 3, [1e-4] * 3, [1e2] * 3]  # x, v, a
    scaled = lambda seqs: [(x - mean) / std * np.sqrt(target) for x in seqs]  # noqa: E731
    standard = lambda seqs: [(x - mean) / std for x in seqs]  # noqa: E731
    np.testing.assert_allclose(np.vstack(scaled(train)).var(axis=0), target, rtol=1e-9)
    on_scaled = HMMClassifier(hmm_template()).fit(scaled(train), y_train).predict(scaled(test))
    on_standard = HMMClassifier(hmm_template()).fit(standard(train), y_train).predict(standard(test))
    acc = evaluate(y_test, on_scaled).accuracy
    print(f"relative floor: {100 * acc:.1f} % on the scaled data, "
          f"{100 * evaluate(y_test, on_standard).accuracy:.1f} % standardised")
    np.testing.assert_array_equal(on_scaled, on_standard)
    assert acc >= 0.9
    absolute = HMMClassifier(hmm_template(covar_floor="absolute")).fit(scaled(train), y_train)
    acc_abs = evaluate(y_test, absolute.predict(scaled(test))).accuracy
    print(f"absolute floor 1e-3: {100 * acc_abs:.1f} % on the scaled data")
    assert acc_abs < acc - 0.2


def test_hmm_classifier_recognises_gestures(gesture_data):
    (train, y_train), (test, y_test) = gesture_data
    clf = HMMClassifier(hmm_template()).fit(train, y_train)
    report = evaluate(y_test, clf.predict(test))
    print(report.format())
    assert report.accuracy >= 0.9
    proba = np.exp(clf.predict_log_proba(test))
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    window = test[0][10:15]
    assert clf.similarity(window) == pytest.approx(max(m.score(window) for m in clf.models_))


def test_cross_validation_pools_every_prediction(gesture_data):
    seqs, y = gestures(15, seed=12)
    report = cross_validate(
        lambda: HMMClassifier(hmm_template()), seqs, y, k_fold(y, 3, random_state=0)
    )
    assert report.n == len(seqs)
    assert report.accuracy >= 0.85


def test_skill_discrimination_expert_vs_novice():
    expert = HMMClassifier(hmm_template()).fit(*gestures(20, seed=20, level="expert"))
    novice = HMMClassifier(hmm_template()).fit(*gestures(20, seed=21, level="novice"))
    disc = SkillDiscriminator({"expert": expert, "novice": novice})
    correct_segments, trials = [], []
    for level, seed in (("expert", 30), ("novice", 31)):
        segments, labels = gestures(3, seed=seed, level=level)
        predicted = disc.predict(segments, labels)
        correct_segments.extend(predicted == level)
        trials.append(disc.predict_trial(segments, labels) == level)
    print(f"skill discrimination: {np.mean(correct_segments):.3f} of segments")
    assert np.mean(correct_segments) >= 0.9
    assert all(trials)
