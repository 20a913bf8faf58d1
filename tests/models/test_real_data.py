"""Real motion data: UEA BasicMotions (bundled with aeon, loaded offline).

Accelerometer + gyroscope (6 channels, 100 samples at 10 Hz) of four activities;
the standard 40/40 train/test split. Reports per-class test accuracy of the
per-class HMM classifier and the HCRF beside 1-NN DTW on the same split.
Skipped cleanly when aeon is not installed.
"""

import numpy as np
import pytest

from lbg_net.models.classify import HMMClassifier
from lbg_net.models.crossval import evaluate
from lbg_net.models.hcrf import HCRF
from lbg_net.models.hmm import GMMHMM

datasets = pytest.importorskip("aeon.datasets")

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def basic_motions():
    X_train, y_train = datasets.load_basic_motions(split="train")
    X_test, y_test = datasets.load_basic_motions(split="test")
    return X_train, np.asarray(y_train).astype(str), X_test, np.asarray(y_test).astype(str)


def report(name, y_true, y_pred):
    rep = evaluate(y_true, y_pred)
    rates = ", ".join(
        f"{label} {100 * r:.0f} %" for label, r in zip(rep.labels, rep.recognition_rate)
    )
    print(f"\nBasicMotions {name}: accuracy {100 * rep.accuracy:.1f} % ({rates})")
    return rep


def test_hmm_hcrf_and_dtw_on_basic_motions(basic_motions):
    X_train, y_train, X_test, y_test = basic_motions
    train = [x.T for x in X_train]  # (channels, time) -> (time, channels)
    test = [x.T for x in X_test]
    # default covariance floor: 1e-3 of each feature's variance in the class's data
    hmm = HMMClassifier(GMMHMM(3, 1, topology="bakis", n_iter=30, random_state=0)).fit(
        train, y_train
    )
    hmm_report = report("HMM classifier (Bakis, 3 states)", y_test, hmm.predict(test))
    hcrf = HCRF(n_hidden=4, sigma2=10.0, max_iter=100, random_state=0).fit(train, y_train)
    hcrf_report = report("HCRF (4 hidden states)", y_test, hcrf.predict(test))
    from aeon.classification.distance_based import KNeighborsTimeSeriesClassifier

    knn = KNeighborsTimeSeriesClassifier(n_neighbors=1, distance="dtw").fit(X_train, y_train)
    dtw_report = report("1-NN DTW", y_test, np.asarray(knn.predict(X_test)).astype(str))
    # chance is 25 %; the published 1-NN DTW accuracy on this split is ~97.5 %
    assert dtw_report.accuracy >= 0.9
    assert hmm_report.accuracy >= 0.95
    assert hcrf_report.accuracy >= 0.85


def test_rescaled_channels_classify_as_the_standardised_ones(basic_motions):
    """Per-class Bakis HMMs with the default floor give the same test predictions when
    the channels are rescaled to variances 1e-4 and 1e2 (alternately) as on the
    standardised channels, and reach the same >= 0.95."""
    X_train, y_train, X_test, y_test = basic_motions
    train = [x.T for x in X_train]
    test = [x.T for x in X_test]
    pooled = np.vstack(train)
    mean, std = pooled.mean(axis=0), pooled.std(axis=0)
    target = np.where(np.arange(pooled.shape[1]) % 2 == 0, 1e-4, 1e2)
    preds = {}
    for name, f in (("standardised", lambda x: (x - mean) / std),
                    ("variances 1e-4 / 1e2", lambda x: (x - mean) / std * np.sqrt(target))):
        clf = HMMClassifier(GMMHMM(3, 1, topology="bakis", n_iter=30, random_state=0))
        preds[name] = clf.fit([f(x) for x in train], y_train).predict([f(x) for x in test])
        rep = report(f"HMM classifier, {name}", y_test, preds[name])
        assert rep.accuracy >= 0.95
    np.testing.assert_array_equal(*preds.values())
