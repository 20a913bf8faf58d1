"""lbg-net train / eval end to end on generated data files."""

import numpy as np
import pytest

from lbg_net.cli import main
from lbg_net.models.data import SequenceSet, save_csv, save_npz
from lbg_net.models.modelfile import load_model
from lbg_net.models.synthetic import GESTURE_FEATURES, GESTURE_UNITS, gestures, steering_demos


@pytest.fixture
def gesture_files(tmp_path):
    train = save_csv(
        tmp_path / "train.csv", SequenceSet(*gestures(12, seed=0), GESTURE_FEATURES, GESTURE_UNITS)
    )
    test = save_npz(
        tmp_path / "test.npz", SequenceSet(*gestures(5, seed=1), GESTURE_FEATURES, GESTURE_UNITS)
    )
    return train, test


def write_config(tmp_path, text):
    path = tmp_path / "train.yaml"
    path.write_text(text)
    return path


def test_train_and_eval_hmm_classifier(tmp_path, gesture_files, capsys):
    cfg = write_config(
        tmp_path,
        f"""
model: hmm_classifier
features: {GESTURE_FEATURES}
data: [train.csv]
output: out/gestures.npz
hmm: {{n_states: {{bic: [2, 3]}}, n_iter: 10, min_covar: 1.0e-6}}
""",
    )
    (tmp_path / "out").mkdir()
    assert main(["train", str(cfg)]) == 0
    out = capsys.readouterr().out
    assert "[right] iter    0  log L =" in out and "BIC chose K" in out
    loaded = load_model(tmp_path / "out/gestures.npz", expected_features=GESTURE_FEATURES)
    assert loaded.kind == "hmm_classifier" and loaded.training["n_sequences"] == 72
    # the BIC curve is in the model file (one per class) and its choice is the model kept
    bic = loaded.training["bic"]["right"]
    # the grid [2, 3] extends while the minimum is on an edge; the choice is the lowest BIC
    assert {2, 3} <= set(bic["n_states"]) and bic["n_states"] == sorted(bic["n_states"])
    fitted = [(b, k) for k, b in zip(bic["n_states"], bic["bic"]) if b is not None]
    assert bic["chosen"] == min(fitted)[1] and len(bic["heldout_ll_per_frame"]) == len(bic["n_states"])
    right = list(loaded.model.classes_).index("right")
    assert loaded.model.models_[right].n_components == bic["chosen"]
    assert (tmp_path / "out/gestures.bic.png").stat().st_size > 1000
    assert main(["eval", str(tmp_path / "out/gestures.npz"), str(gesture_files[1])]) == 0
    out = capsys.readouterr().out
    accuracy = float(out.split("accuracy: ")[1].split(" %")[0])
    assert accuracy >= 90.0 and "confusion (rows: true" in out


def test_train_hcrf_on_windows_and_eval(tmp_path, gesture_files, capsys):
    cfg = write_config(
        tmp_path,
        f"""
model: hcrf
features: {GESTURE_FEATURES}
data: train.csv
output: hcrf.npz
hcrf: {{n_hidden: 4, max_iter: 40, window: 10, window_step: 10}}
""",
    )
    assert main(["train", str(cfg), "--quiet"]) == 0
    assert "windows of 10 samples" in capsys.readouterr().out
    assert main(["eval", str(tmp_path / "hcrf.npz"), str(gesture_files[1]), "--window", "10"]) == 0
    out = capsys.readouterr().out
    assert float(out.split("accuracy: ")[1].split(" %")[0]) >= 80.0


def test_train_hmm_gmr_and_eval_reports_rmse(tmp_path, capsys):
    demos = steering_demos(8, seed=0)
    save_csv(
        tmp_path / "steer.csv",
        SequenceSet(demos, ["steer"] * 8, ["theta_s", "theta_s_dot"], ["rad", "rad/s"]),
    )
    cfg = write_config(
        tmp_path,
        """
model: hmm_gmr
features: [theta_s, theta_s_dot]
data: [steer.csv]
output: gmr.npz
hmm: {n_states: 12, min_covar: 1.0e-6, n_iter: 30}
gmr: {theta: [theta_s], theta_dot: [theta_s_dot]}
""",
    )
    assert main(["train", str(cfg), "-q"]) == 0
    assert main(["eval", str(tmp_path / "gmr.npz"), str(tmp_path / "steer.csv")]) == 0
    out = capsys.readouterr().out
    rmse = float(out.split("RMSE theta_s: ")[1].split()[0])
    assert rmse < 0.1 * np.ptp(np.concatenate(demos)[:, 0])


@pytest.mark.parametrize(
    "text,message",
    [
        (
            "model: svm\nfeatures: [x]\ndata: [d.csv]\noutput: o.npz\n",
            "train.yaml: model: must be one of",
        ),
        (
            "model: gmmhmm\nfeatures: [x]\ndata: [d.csv]\noutput: o.npz\nhmm: {n_stats: 3}\n",
            "train.yaml: hmm.n_stats: unknown key",
        ),
        (
            "model: gmmhmm\nfeatures: [x]\ndata: [d.csv]\noutput: o.npz\nhmm: {n_states: {bic: [5, 2]}}\n",
            "hmm.n_states.bic: must be [min, max]",
        ),
        (
            "model: gmmhmm\nfeatures: [x]\ndata: [d.csv]\noutput: o.npz\nhmm: {n_iter: -1}\n",
            "hmm.n_iter: must be > 0",
        ),
        (
            "model: gmmhmm\nfeatures: [nope]\ndata: [train.csv]\noutput: o.npz\n",
            "train.csv: feature 'nope' not in the file",
        ),
        ("features: [x]\ndata: [d.csv]\noutput: o.npz\n", "train.yaml: model: required"),
    ],
)
def test_bad_config_exits_2_naming_file_and_key(tmp_path, gesture_files, capsys, text, message):
    cfg = write_config(tmp_path, text)
    assert main(["train", str(cfg)]) == 2
    assert message in capsys.readouterr().err


def test_eval_rejects_corrupt_model(tmp_path, gesture_files, capsys):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    assert main(["eval", str(bad), str(gesture_files[1])]) == 2
    assert "bad.npz: not a model file" in capsys.readouterr().err


def test_train_config_covar_floor_reaches_the_model(tmp_path, gesture_files):
    cfg = write_config(tmp_path, f"""
model: gmmhmm
features: {GESTURE_FEATURES}
data: [train.csv]
output: abs.npz
hmm: {{n_states: 2, n_iter: 3, min_covar: 1.0e-6, covar_floor: absolute}}
""")
    assert main(["train", str(cfg)]) == 0
    model = load_model(tmp_path / "abs.npz").model
    assert model.covar_floor == "absolute" and model.min_covar == 1e-6
    bad = write_config(tmp_path, cfg.read_text().replace("covar_floor: absolute", "covar_floor: bogus"))
    assert main(["train", str(bad)]) == 2
