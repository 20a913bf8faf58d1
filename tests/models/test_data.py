"""Sequence files: CSV and NPZ round trips, dispatch, and clear errors."""

import numpy as np
import pytest

from lbg_net.models.data import (
    DataFileError,
    SequenceSet,
    load_sequences,
    register_loader,
    save_csv,
    save_npz,
)


@pytest.fixture
def data():
    rng = np.random.default_rng(0)
    seqs = [rng.normal(size=(n, 3)) for n in (4, 7, 5)]
    return SequenceSet(
        seqs, ["up", "down", "up"], ["x", "y", "z"], ["m", "m", "m"], ["a", "b", "c"]
    )


@pytest.mark.parametrize("save,suffix", [(save_csv, ".csv"), (save_npz, ".npz")])
def test_round_trip(tmp_path, data, save, suffix):
    path = save(tmp_path / f"d{suffix}", data)
    loaded = load_sequences(path)
    assert (
        loaded.labels == data.labels
        and loaded.feature_names == data.feature_names
        and loaded.ids == data.ids
    )
    for a, b in zip(loaded.sequences, data.sequences):
        np.testing.assert_array_equal(a, b)
    picked = load_sequences(path, features=["z", "x"])
    np.testing.assert_array_equal(picked.sequences[1], data.sequences[1][:, [2, 0]])
    assert loaded.summary()["labels"] == {"down": 1, "up": 2}


def test_csv_time_column_is_not_a_feature(tmp_path, data):
    path = save_csv(tmp_path / "d.csv", data, rate_hz=50.0)
    assert load_sequences(path).feature_names == ["x", "y", "z"]


@pytest.mark.parametrize(
    "text,message",
    [
        ("label,x\nup,1\n", "header: missing required column 'sequence'"),
        (
            "sequence,label,x\na,up,1\nb,up,2\na,up,3\n",
            "line 4: rows of sequence 'a' are not contiguous",
        ),
        ("sequence,label,x\na,up,1\na,down,2\n", "line 3: label 'down' differs"),
        ("sequence,label,x\na,up,oops\n", "line 2, column 'x': not a number: 'oops'"),
        ("sequence,label,x\na,up,1,2\n", "line 2: 4 fields, header has 3"),
        ("sequence,label,x\na,up,nan\n", "line 2: NaN or infinite"),
    ],
)
def test_bad_csv_names_the_line(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(DataFileError) as info:
        load_sequences(path)
    assert str(path) in str(info.value) and message in str(info.value)


def test_missing_feature_and_unknown_suffix(tmp_path, data):
    path = save_npz(tmp_path / "d.npz", data)
    with pytest.raises(DataFileError, match="feature 'w' not in the file"):
        load_sequences(path, features=["w"])
    with pytest.raises(DataFileError, match="unknown data format '.xyz'"):
        load_sequences(tmp_path / "rec.xyz")


def test_bad_npz_lengths(tmp_path):
    path = tmp_path / "bad.npz"
    np.savez(path, X=np.zeros((5, 2)), lengths=np.array([2, 2]), feature_names=np.array(["a", "b"]))
    with pytest.raises(DataFileError, match="lengths: must be positive integers summing to 5"):
        load_sequences(path)


def test_registered_loader_is_used(tmp_path, data, monkeypatch):
    from lbg_net.models import data as data_module

    monkeypatch.setattr(data_module, "LOADERS", dict(data_module.LOADERS))
    register_loader(".FAKE", lambda p: data)
    assert load_sequences(tmp_path / "x.fake").labels == data.labels
