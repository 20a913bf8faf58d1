"""Model files: round trip, and every kind of corruption rejected with a message naming file and field."""

import io
import json
import zipfile

import numpy as np
import pytest

from lbg_net.errors import ModelFileError
from lbg_net.models.modelfile import load_model, save_model

FEATURES = ["theta_s", "theta_s_dot"]
UNITS = ["rad", "rad/s"]


@pytest.fixture
def hmm_file(tmp_path, random_model):
    model = random_model(np.random.default_rng(0), 4, 2, 2, topology="bakis", max_jump=1)
    model.occupancy_ = np.full(4, 0.25)
    path = tmp_path / "skill.npz"
    save_model(path, model, FEATURES, UNITS, training={"n_sequences": 3})
    return path, model


def rewrite(path, *, drop=None, replace=None, metadata=None):
    """Copy a model file with one member dropped or replaced (bytes or array)."""
    with zipfile.ZipFile(path) as zf:
        members = {name: zf.read(name) for name in zf.namelist()}
    if drop:
        del members[drop]
    for name, value in (replace or {}).items():
        if isinstance(value, np.ndarray):
            buf = io.BytesIO()
            np.lib.format.write_array(buf, value)
            value = buf.getvalue()
        members[name] = value
    if metadata is not None:
        meta = json.loads(members["metadata.json"])
        meta.update(metadata)
        members["metadata.json"] = json.dumps(meta).encode()
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return path


def test_round_trip_preserves_parameters_and_metadata(hmm_file):
    path, model = hmm_file
    loaded = load_model(path, expected_features=FEATURES)
    assert loaded.kind == "gmmhmm" and loaded.feature_names == FEATURES and loaded.units == UNITS
    assert loaded.training == {"n_sequences": 3}
    for name in ("startprob_", "transmat_", "weights_", "means_", "covars_", "occupancy_"):
        np.testing.assert_array_equal(getattr(loaded.model, name), getattr(model, name))
    assert loaded.model.get_params() == model.get_params()
    X, _ = model.sample(30, random_state=1)
    assert loaded.model.score(X) == model.score(X)
    # readable by plain numpy, without pickle
    with np.load(path, allow_pickle=False) as npz:
        np.testing.assert_array_equal(npz["transmat_"], model.transmat_)


def _bad_cov(model):
    cov = model.covars_.copy()
    cov[1, 0] = np.diag([1.0, -1.0])
    return cov


CORRUPTIONS = {
    "missing array": ({"drop": "transmat_.npy"}, "transmat_: missing"),
    "missing metadata": ({"drop": "metadata.json"}, "metadata.json: missing"),
    "bad json": ({"replace": {"metadata.json": b"{not json"}}, "metadata.json: invalid JSON"),
    "format version": ({"metadata": {"format_version": 99}}, "format_version: unsupported 99"),
    "unknown kind": ({"metadata": {"kind": "svm"}}, "kind: unknown 'svm'"),
    "no feature names": ({"metadata": {"feature_names": []}}, "feature_names: must be a non-empty"),
    "nan mean": ({"replace": {"means_.npy": np.full((4, 2, 2), np.nan)}}, "means_: contains NaN"),
    "wrong shape": (
        {"replace": {"means_.npy": np.zeros((4, 2, 3))}},
        "means_: expected shape (4, 2, 2)",
    ),
    "rows not stochastic": (
        {"replace": {"transmat_.npy": np.eye(4) * 0.5}},
        "transmat_: row [0] sums to 0.5",
    ),
    "negative prob": (
        {"replace": {"weights_.npy": np.tile([1.5, -0.5], (4, 1))}},
        "weights_: has negative",
    ),
    "bakis zero broken": (
        {"replace": {"transmat_.npy": np.full((4, 4), 0.25)}},
        "transmat_: non-zero entries outside the bakis",
    ),
    "object array": (
        {"replace": {"startprob_.npy": np.array([None, 1], dtype=object)}},
        "startprob_: unreadable array",
    ),
    "hyper mismatch": (
        {"metadata": {"hyperparameters": {"n_components": 5, "topology": "bakis"}}},
        "hyperparameters.n_components: says 5",
    ),
}


@pytest.mark.parametrize("case", sorted(CORRUPTIONS))
def test_corrupted_file_is_rejected_with_file_and_field(hmm_file, case):
    path, _ = hmm_file
    change, message = CORRUPTIONS[case]
    rewrite(path, **change)
    with pytest.raises(ModelFileError) as info:
        load_model(path)
    assert str(path) in str(info.value)
    assert message in str(info.value)


def test_non_positive_definite_covariance_rejected(hmm_file):
    path, model = hmm_file
    rewrite(path, replace={"covars_.npy": _bad_cov(model)})
    with pytest.raises(
        ModelFileError, match=r"covars_: covariance \[1, 0\] is not positive definite"
    ):
        load_model(path)


def test_truncated_and_missing_files(hmm_file, tmp_path):
    path, _ = hmm_file
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ModelFileError, match="not a model file"):
        load_model(path)
    with pytest.raises(ModelFileError, match="file not found"):
        load_model(tmp_path / "nope.npz")


def test_feature_mismatch_names_both_lists(hmm_file):
    path, _ = hmm_file
    with pytest.raises(
        ModelFileError,
        match=r"feature_names: model expects \['theta_s', 'theta_s_dot'\], consumer provides \['theta_p', 'theta_p_dot'\]",
    ):
        load_model(path, expected_features=["theta_p", "theta_p_dot"])


def test_hmm_gmr_round_trip(tmp_path, random_model):
    from lbg_net.models.hmm_gmr import HMMGMR

    hmm = random_model(np.random.default_rng(3), 5, 1, 2, topology="bakis")
    original = HMMGMR(hmm, [0], [1], weights="input", start_prior="model")
    path = save_model(tmp_path / "gmr.npz", original, FEATURES, UNITS)
    loaded = load_model(path, expected_features=FEATURES)
    assert loaded.kind == "hmm_gmr"
    assert (loaded.model.weights, loaded.model.start_prior) == ("input", "model")
    for x in np.random.default_rng(4).normal(size=(10, 2)):
        a = original.step(0, x[:1], x[1:])
        b = loaded.model.step(0, x[:1], x[1:])
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])


def test_hcrf_round_trip_and_bad_class_list(tmp_path):
    from lbg_net.models.hcrf import HCRF
    from lbg_net.models.synthetic import GESTURE_FEATURES, gestures

    seqs, labels = gestures(3, seed=0)
    model = HCRF(n_hidden=3, max_iter=15, random_state=0).fit(seqs, labels)
    path = save_model(
        tmp_path / "hcrf.npz", model, GESTURE_FEATURES, training={"n_sequences": len(seqs)}
    )
    loaded = load_model(path, expected_features=GESTURE_FEATURES).model
    np.testing.assert_array_equal(loaded.predict_log_proba(seqs), model.predict_log_proba(seqs))
    np.testing.assert_array_equal(loaded.predict(seqs), model.predict(seqs))
    rewrite(path, metadata={"extra": {"classes": ["up"]}})
    with pytest.raises(ModelFileError, match="extra.classes: must list at least two"):
        load_model(path)


def test_hmm_classifier_round_trip_and_nested_field_in_errors(tmp_path):
    from lbg_net.models.classify import HMMClassifier
    from lbg_net.models.hmm import GMMHMM
    from lbg_net.models.synthetic import GESTURE_FEATURES, gestures

    seqs, labels = gestures(4, seed=0)
    clf = HMMClassifier(GMMHMM(2, 1, n_iter=5, min_covar=1e-6, random_state=0)).fit(seqs, labels)
    path = save_model(tmp_path / "clf.npz", clf, GESTURE_FEATURES)
    loaded = load_model(path, expected_features=GESTURE_FEATURES).model
    np.testing.assert_array_equal(loaded.score_matrix(seqs), clf.score_matrix(seqs))
    assert list(loaded.classes_) == list(clf.classes_)
    rewrite(path, replace={"models/2/covars_.npy": np.zeros((2, 1, 9, 9))})
    with pytest.raises(
        ModelFileError,
        match=r"clf.npz: models/2/covars_: covariance \[0, 0\] is not positive definite",
    ):
        load_model(path)


def test_fitted_floor_round_trips_and_a_file_from_before_relative_floors_loads(tmp_path):
    """The floor a fit used is stored (covar_floor_, feature units²). A file written before
    floors became relative (no covar_floor hyperparameter, no covar_floor_ array) loads as
    covar_floor="absolute" with covar_floor_ = min_covar, so refitting behaves as then."""
    from lbg_net.models.hmm import GMMHMM

    rng = np.random.default_rng(6)
    X = np.column_stack([rng.normal(scale=0.01, size=200), rng.normal(scale=50.0, size=200)])
    model = GMMHMM(2, 1, n_iter=5, random_state=0).fit(X)
    path = save_model(tmp_path / "fitted.npz", model, FEATURES)
    loaded = load_model(path).model
    np.testing.assert_array_equal(loaded.covar_floor_, 1e-3 * X.var(axis=0))
    assert loaded.get_params() == model.get_params() and loaded.covar_floor == "relative"
    with zipfile.ZipFile(path) as zf:
        meta = json.loads(zf.read("metadata.json"))
    old_hyper = {k: v for k, v in meta["hyperparameters"].items() if k != "covar_floor"}
    rewrite(path, drop="covar_floor_.npy", metadata={"hyperparameters": old_hyper})
    legacy = load_model(path).model
    assert legacy.covar_floor == "absolute" and legacy.min_covar == 1e-3
    np.testing.assert_array_equal(legacy.covar_floor_, [1e-3, 1e-3])
    assert legacy.score(X) == model.score(X)
    rewrite(path, metadata={"hyperparameters": {**old_hyper, "covar_floor": "percent"}})
    with pytest.raises(ModelFileError, match=r"fitted.npz: hyperparameters.covar_floor: must be one of"):
        load_model(path)
    rewrite(path, metadata={"hyperparameters": meta["hyperparameters"]},
            replace={"covar_floor_.npy": np.array([1e-3, -1.0])})
    with pytest.raises(ModelFileError, match=r"fitted.npz: covar_floor_: must be positive"):
        load_model(path)
