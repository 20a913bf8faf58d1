"""Labelled sequence files for training and evaluation.

``load_sequences(path, features=None)`` dispatches on the file suffix through
:data:`LOADERS`; another format (e.g. MCAP recordings) is added with
``register_loader(".mcap", load_mcap)`` where ``load_mcap(path) -> SequenceSet``.

CSV (``.csv``)
--------------
One row per sample, a header row, ``#`` comment lines allowed::

    sequence,label,time,x,y,z
    demo1,right,0.00,0.010,0.002,0.000
    demo1,right,0.02,0.012,0.002,0.000
    demo2,up,0.00,...

- ``sequence``: identifier of the sequence; its rows must be contiguous and in time order;
- ``label``: class label of the sequence (the same on every row of it; may be empty);
- ``time`` (optional, s): kept as ``times`` but not a feature;
- every other column is a numeric feature, named by its header.

NPZ (``.npz``, read with ``allow_pickle=False``)
-------------------------------------------------
``X`` (n_samples, n_features) float, ``lengths`` (n_sequences,) int,
``feature_names`` (n_features,) str; optional ``labels`` (n_sequences,) str,
``units`` (n_features,) str, ``sequence_ids`` (n_sequences,) str.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lbg_net.errors import LbgError


class DataFileError(LbgError):
    """A sequence data file is missing, malformed, or lacks a requested feature."""

    def __init__(self, path: str | os.PathLike, reason: str, where: str | None = None):
        self.path, self.reason, self.where = str(path), reason, where
        super().__init__(f"{path}: {where}: {reason}" if where else f"{path}: {reason}")


@dataclass
class SequenceSet:
    """Sequences (T_i, n_features) with one label each."""

    sequences: list[np.ndarray]
    labels: list[str]
    feature_names: list[str]
    units: list[str] = field(default_factory=list)
    ids: list[str] = field(default_factory=list)
    source: str = ""

    def __post_init__(self):
        if not self.units:
            self.units = [""] * len(self.feature_names)
        if not self.ids:
            self.ids = [str(i) for i in range(len(self.sequences))]

    def __len__(self) -> int:
        return len(self.sequences)

    def select(self, features: Sequence[str]) -> SequenceSet:
        """Keep and order the given feature columns."""
        index = []
        for name in features:
            if name not in self.feature_names:
                raise DataFileError(
                    self.source,
                    f"feature {name!r} not in the file (has: {', '.join(self.feature_names)})",
                )
            index.append(self.feature_names.index(name))
        return SequenceSet(
            [s[:, index] for s in self.sequences],
            self.labels,
            list(features),
            [self.units[i] for i in index],
            self.ids,
            self.source,
        )

    def summary(self) -> dict:
        """JSON-able training data summary for model files."""
        lengths = [len(s) for s in self.sequences]
        labels, counts = np.unique(self.labels, return_counts=True) if self.labels else ([], [])
        return {
            "source": self.source,
            "n_sequences": len(self.sequences),
            "n_samples": int(sum(lengths)),
            "length_min": int(min(lengths)) if lengths else 0,
            "length_max": int(max(lengths)) if lengths else 0,
            "labels": {str(k): int(v) for k, v in zip(labels, counts)},
        }


def concat(sets: Sequence[SequenceSet]) -> SequenceSet:
    if not sets:
        raise ValueError("no data sets")
    names = sets[0].feature_names
    for s in sets[1:]:
        if s.feature_names != names:
            raise DataFileError(
                s.source, f"features {s.feature_names} differ from {sets[0].source}'s {names}"
            )
    return SequenceSet(
        [x for s in sets for x in s.sequences],
        [lab for s in sets for lab in s.labels],
        names,
        sets[0].units,
        [f"{Path(s.source).name}:{i}" for s in sets for i in s.ids],
        ", ".join(s.source for s in sets),
    )


# ------------------------------------------------------------------ CSV
RESERVED_COLUMNS = ("sequence", "label", "time")


def load_csv(path: Path) -> SequenceSet:
    try:
        with open(path, newline="") as fh:
            rows = [
                row
                for row in csv.reader(line for line in fh if not line.lstrip().startswith("#"))
                if row
            ]
    except FileNotFoundError:
        raise DataFileError(path, "file not found") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise DataFileError(path, f"unreadable CSV ({exc})") from None
    if not rows:
        raise DataFileError(path, "empty file")
    header = [h.strip() for h in rows[0]]
    if "sequence" not in header:
        raise DataFileError(path, "missing required column 'sequence'", "header")
    feature_cols = [i for i, h in enumerate(header) if h not in RESERVED_COLUMNS]
    if not feature_cols:
        raise DataFileError(path, "no feature columns", "header")
    seq_col, label_col = (
        header.index("sequence"),
        header.index("label") if "label" in header else None,
    )
    ids, labels, blocks, seen = [], [], [], set()
    for line_no, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise DataFileError(
                path, f"{len(row)} fields, header has {len(header)}", f"line {line_no}"
            )
        sid = row[seq_col].strip()
        label = row[label_col].strip() if label_col is not None else ""
        if not ids or ids[-1] != sid:
            if sid in seen:
                raise DataFileError(
                    path, f"rows of sequence {sid!r} are not contiguous", f"line {line_no}"
                )
            seen.add(sid)
            ids.append(sid)
            labels.append(label)
            blocks.append([])
        elif labels[-1] != label:
            raise DataFileError(
                path,
                f"label {label!r} differs from {labels[-1]!r} earlier in sequence {sid!r}",
                f"line {line_no}",
            )
        try:
            values = [float(row[i]) for i in feature_cols]
        except ValueError:
            bad = next(header[i] for i in feature_cols if not _is_float(row[i]))
            raise DataFileError(
                path, f"not a number: {row[header.index(bad)]!r}", f"line {line_no}, column {bad!r}"
            ) from None
        if not all(np.isfinite(values)):
            raise DataFileError(path, "NaN or infinite value", f"line {line_no}")
        blocks[-1].append(values)
    if not blocks:
        raise DataFileError(path, "no data rows")
    return SequenceSet(
        [np.array(b, dtype=float) for b in blocks],
        labels,
        [header[i] for i in feature_cols],
        ids=ids,
        source=str(path),
    )


def _is_float(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def save_csv(path: str | os.PathLike, data: SequenceSet, rate_hz: float | None = None) -> Path:
    """Write ``data`` in the CSV format above (``time`` column if ``rate_hz`` is given)."""
    path = Path(path)
    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["sequence", "label"] + (["time"] if rate_hz else []) + data.feature_names)
        for sid, label, seq in zip(data.ids, data.labels, data.sequences):
            for t, row in enumerate(seq):
                writer.writerow(
                    [sid, label]
                    + ([f"{t / rate_hz:.6f}"] if rate_hz else [])
                    + [repr(float(v)) for v in row]
                )
    return path


# ------------------------------------------------------------------ NPZ
def load_npz(path: Path) -> SequenceSet:
    try:
        npz = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise DataFileError(path, "file not found") from None
    except (OSError, ValueError) as exc:
        raise DataFileError(path, f"not a readable npz file ({exc})") from None
    with npz:

        def get(name, required=True):
            if name not in npz.files:
                if required:
                    raise DataFileError(path, "missing array", name)
                return None
            try:
                return npz[name]
            except ValueError as exc:
                raise DataFileError(path, f"unreadable ({exc})", name) from None

        X, lengths, names = get("X"), get("lengths"), get("feature_names")
        labels, units, ids = get("labels", False), get("units", False), get("sequence_ids", False)
    if X.ndim != 2 or X.dtype.kind not in "fi":
        raise DataFileError(path, f"must be a 2-D numeric array, got {X.dtype} {X.shape}", "X")
    if not np.all(np.isfinite(X)):
        raise DataFileError(path, "contains NaN or infinite values", "X")
    if (
        lengths.ndim != 1
        or lengths.dtype.kind not in "iu"
        or np.any(lengths <= 0)
        or lengths.sum() != len(X)
    ):
        raise DataFileError(path, f"must be positive integers summing to {len(X)}", "lengths")
    if names.shape != (X.shape[1],):
        raise DataFileError(path, f"must have {X.shape[1]} entries", "feature_names")
    for name, arr in (("labels", labels), ("sequence_ids", ids)):
        if arr is not None and arr.shape != lengths.shape:
            raise DataFileError(path, f"must have one entry per sequence ({len(lengths)})", name)
    if units is not None and units.shape != names.shape:
        raise DataFileError(path, f"must have {len(names)} entries", "units")
    seqs = np.split(X.astype(float), np.cumsum(lengths)[:-1])
    return SequenceSet(
        seqs,
        [str(v) for v in labels] if labels is not None else [""] * len(seqs),
        [str(v) for v in names],
        [str(v) for v in units] if units is not None else [],
        [str(v) for v in ids] if ids is not None else [],
        str(path),
    )


def save_npz(path: str | os.PathLike, data: SequenceSet) -> Path:
    path = Path(path)
    np.savez(
        path,
        X=np.concatenate(data.sequences),
        lengths=np.array([len(s) for s in data.sequences]),
        labels=np.array(data.labels, dtype=str),
        feature_names=np.array(data.feature_names, dtype=str),
        units=np.array(data.units, dtype=str),
        sequence_ids=np.array(data.ids, dtype=str),
    )
    return path


# ------------------------------------------------------------- dispatch
#: suffix -> loader; higher layers add theirs (``lbg_net.record.data`` adds ``.mcap`` on import)
LOADERS: dict[str, Callable[[Path], SequenceSet]] = {".csv": load_csv, ".npz": load_npz}


def register_loader(suffix: str, loader: Callable[[Path], SequenceSet]) -> None:
    """Add a file format, e.g. ``register_loader(".mcap", load_mcap)``."""
    LOADERS[suffix.lower()] = loader


def load_sequences(path: str | os.PathLike, features: Sequence[str] | None = None) -> SequenceSet:
    """Load a labelled sequence file; keep only ``features`` (in that order) if given."""
    path = Path(path)
    loader = LOADERS.get(path.suffix.lower())
    if loader is None:
        raise DataFileError(
            path, f"unknown data format {path.suffix!r} (known: {', '.join(sorted(LOADERS))}; "
            "MCAP recordings load once lbg_net.record.data is imported)"
        )
    data = loader(path)
    return data.select(features) if features is not None else data
