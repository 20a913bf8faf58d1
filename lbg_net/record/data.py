"""Recordings as training data: MCAP sessions -> :class:`lbg_net.models.data.SequenceSet`.

:func:`load_mcap_sequences` picks fields by name (``"wheel/state:steer_rad"``,
``"phantom/state:position_m[0]"``; a key is a full key or a suffix of one on
whole segments), samples them at every message of the *first* field's key
(the others are held at their latest value, rows before every field has a
value are dropped), and cuts the rows into sequences by time ranges (s from
the first message of the file) and/or by a label field (runs of equal
value). Times are the recorder's log times; messages are validated with
:func:`lbg_net.bus.messages.decode` and invalid ones skipped.

:func:`load_mcap` is the no-argument form for ``load_sequences``' suffix
dispatch: one sequence per recording, labelled with the manifest's ``label``,
with the features the training configs use (``theta_s``, ``theta_s_dot``,
``theta_p``, ``theta_p_dot`` from the wheel/pedal; ``x y z vx vy vz ax ay az``
from the stylus, acceleration by finite differences of the velocity).
"""

from __future__ import annotations

import re
from collections.abc import Container, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lbg_net.errors import DecodeError
from lbg_net.bus.messages import Message, decode
from lbg_net.models.data import SequenceSet, register_loader
from lbg_net.record.reader import RecordingError, RecordingReader

_SPEC = re.compile(r"^(?P<key>[^:\[\]]+):(?P<field>[A-Za-z_][A-Za-z0-9_]*)(\[(?P<index>\d+)\])?$")


@dataclass(frozen=True)
class FieldSpec:
    key: str
    field: str
    index: int | None
    text: str

    @classmethod
    def parse(cls, text: str) -> FieldSpec:
        m = _SPEC.match(text.strip())
        if m is None:
            raise ValueError(
                f"field {text!r}: expected KEY:FIELD or KEY:FIELD[i], e.g. wheel/state:steer_rad"
            )
        index = m.group("index")
        return cls(
            m.group("key").strip("/"),
            m.group("field"),
            int(index) if index is not None else None,
            text,
        )

    def matches(self, topic: str) -> bool:
        return topic == self.key or topic.endswith("/" + self.key)

    def value(self, msg: Message, path: Path) -> float:
        if not hasattr(msg, self.field):
            names = ", ".join(f.name for f in msg.__dataclass_fields__.values())
            raise RecordingError(
                f"{path}: {self.text}: {msg.SCHEMA} has no field {self.field!r} (fields: {names})"
            )
        v: Any = getattr(msg, self.field)
        if isinstance(v, tuple):
            if self.index is None:
                raise RecordingError(
                    f"{path}: {self.text}: {self.field} is a list; pick an element, "
                    f"e.g. {self.key}:{self.field}[0]"
                )
            if self.index >= len(v):
                return float("nan")
            v = v[self.index]
        if isinstance(v, (bool, int, float)):
            return float(v)
        raise RecordingError(f"{path}: {self.text}: {self.field} is not numeric")


def _resolve(specs: list[FieldSpec], topic: str, bound: dict[str, str], path: Path) -> list[int]:
    """Indices of the specs this channel serves; a spec key matching two channels is an error."""
    hit = []
    for i, s in enumerate(specs):
        if s.matches(topic):
            other = bound.get(s.key)
            if other is not None and other != topic:
                raise RecordingError(
                    f"{path}: {s.text}: key {s.key!r} matches both {other} and {topic}; "
                    f"use the full key"
                )
            bound[s.key] = topic
            hit.append(i)
    return hit


def _runs(values: list, keep) -> list[tuple[int, int, Any]]:
    """(start, stop, value) of runs of equal values that ``keep(value)`` accepts."""
    out, start = [], 0
    for i in range(1, len(values) + 1):
        if i == len(values) or values[i] != values[start]:
            if keep(values[start]):
                out.append((start, i, values[start]))
            start = i
    return out


def load_mcap_sequences(
    path: str | Path,
    fields: Sequence[str],
    *,
    names: Sequence[str] | None = None,
    time_ranges: Sequence[tuple[float, float]] | None = None,
    label: str | None = None,
    label_values: Container | None = None,
    default_label: str = "",
    min_length: int = 2,
):
    """Sequences of ``fields`` from one recording, as a ``SequenceSet``.

    ``names`` name the features (default: the field specs). ``time_ranges``
    [(t0, t1) s) from the first message keep rows in each range, one sequence each.
    ``label`` (``KEY:FIELD``) cuts rows into runs of equal label value; runs whose
    value is falsy (``""``, ``False``, 0) are dropped unless ``label_values`` lists
    which to keep. Sequences shorter than ``min_length`` rows are dropped.
    A damaged file is read up to the damage; the set's ``source`` says so."""
    path = Path(path)
    specs = [FieldSpec.parse(f) for f in fields]
    if not specs:
        raise ValueError("no fields given")
    names = list(names) if names is not None else [s.text for s in specs]
    if len(names) != len(specs):
        raise ValueError(f"{len(names)} names for {len(specs)} fields")
    label_spec = FieldSpec.parse(label) if label else None
    reader = RecordingReader(path)
    bound: dict[str, str] = {}
    routes: dict[int, tuple[list[int], bool, bool]] = {}
    current = [float("nan")] * len(specs)
    have = [False] * len(specs)
    label_now: Any = None
    rows, times, labels = [], [], []
    t_first = None
    for m in reader.messages():
        ch = m.channel
        if t_first is None:
            t_first = m.log_time_ns
        route = routes.get(ch.id)
        if route is None:
            if ch.rejected or ch.schema is None or ch.schema.known_class() is None:
                route = ([], False, False)
            else:
                idx = _resolve(specs, ch.topic, bound, path)
                is_label = label_spec is not None and label_spec.matches(ch.topic)
                route = (idx, is_label, bool(idx) and specs[0].matches(ch.topic))
            routes[ch.id] = route
        idx, is_label, is_ref = route
        if not idx and not is_label:
            continue
        try:
            msg = decode(m.data)
        except DecodeError:
            continue
        if is_label:
            v = getattr(msg, label_spec.field, None)
            if v is None:
                raise RecordingError(
                    f"{path}: {label}: {msg.SCHEMA} has no field {label_spec.field!r}"
                )
            label_now = v
        for i in idx:
            current[i] = specs[i].value(msg, path)
            have[i] = True
        if is_ref and all(have):
            rows.append(list(current))
            times.append((m.log_time_ns - t_first) * 1e-9)
            labels.append(label_now)
    missing = [s.text for s in specs if s.key not in bound]
    if missing:
        topics = sorted({c.topic for c in reader.channels.values()})
        raise RecordingError(
            f"{path}: no channel for {', '.join(missing)} (channels: {', '.join(topics)})"
        )
    if label_spec is not None and not any(
        label_spec.matches(c.topic) for c in reader.channels.values()
    ):
        raise RecordingError(f"{path}: no channel for label {label}")
    X = np.asarray(rows, float).reshape(-1, len(specs))
    t = np.asarray(times, float)
    pieces: list[tuple[np.ndarray, str]] = []
    windows = list(time_ranges) if time_ranges else [(-np.inf, np.inf)]
    keep = (lambda v: v in label_values) if label_values is not None else bool
    for t0, t1 in windows:
        sel = np.flatnonzero((t >= t0) & (t < t1))
        if not sel.size:
            continue
        if label_spec is None:
            tag = (
                default_label
                if not time_ranges
                else f"{default_label}{'@' if default_label else ''}{t0:g}-{t1:g}"
            )
            pieces.append((sel, tag))
            continue
        for a, b, value in _runs([labels[i] for i in sel], keep):
            pieces.append((sel[a:b], str(value)))
    seqs = [
        (X[sel], tag, f"{path.stem}@{t[sel[0]]:.3f}s")
        for sel, tag in pieces
        if len(sel) >= min_length
    ]
    source = str(path) + (f" (read up to damage: {reader.damage})" if reader.damage else "")
    return SequenceSet(
        [s for s, _, _ in seqs],
        [lab for _, lab, _ in seqs],
        names,
        ids=[i for _, _, i in seqs],
        source=source,
    )


# --------------------------------------------------------------------------- training hook

_WHEEL = [
    ("theta_s", "wheel/state:steer_rad"),
    ("theta_s_dot", "wheel/state:steer_rate_rad_s"),
    ("theta_p", "wheel/state:pedal_rad"),
    ("theta_p_dot", "wheel/state:pedal_rate_rad_s"),
]
_STYLUS = [
    (f"{n}", f"phantom/state:{f}[{i}]")
    for f, ns in (("position_m", "xyz"), ("velocity_m_s", ("vx", "vy", "vz")))
    for i, n in enumerate(ns)
]
_UNITS = {
    "theta_s": "rad",
    "theta_s_dot": "rad/s",
    "theta_p": "rad",
    "theta_p_dot": "rad/s",
    "x": "m",
    "y": "m",
    "z": "m",
    "vx": "m/s",
    "vy": "m/s",
    "vz": "m/s",
    "ax": "m/s^2",
    "ay": "m/s^2",
    "az": "m/s^2",
}


def load_mcap(path: str | Path):
    """One recording -> one labelled sequence with the standard features (see module doc)."""
    path = Path(path)
    reader = RecordingReader(path).scan()
    topics = [c.topic for c in reader.channels.values() if not c.rejected]
    label = reader.session.get("label", "")
    if any(t.endswith("/phantom/state") for t in topics):
        data = load_mcap_sequences(
            path,
            [f for _, f in _STYLUS],
            names=[n for n, _ in _STYLUS],
            default_label=label,
            min_length=3,
        )
        data = _with_acceleration(path, data)
    elif any(t.endswith("/wheel/state") for t in topics):
        data = load_mcap_sequences(
            path, [f for _, f in _WHEEL], names=[n for n, _ in _WHEEL], default_label=label
        )
    else:
        raise RecordingError(
            f"{path}: no wheel/pedal or stylus state recorded (channels: {', '.join(topics)})"
        )
    data.units = [_UNITS.get(n, "") for n in data.feature_names]
    return data


def _with_acceleration(path: Path, data):
    """Append ax, ay, az: d(velocity)/dt over the stylus' own stamps."""
    stamps = load_mcap_sequences(path, ["phantom/state:stamp_s"], min_length=3)
    out = []
    for seq, st in zip(data.sequences, stamps.sequences):
        t = st[:, 0]
        acc = (
            np.gradient(seq[:, 3:6], t, axis=0)
            if np.all(np.diff(t) > 0)
            else np.zeros((len(seq), 3))
        )
        out.append(np.hstack([seq, acc]))
    data.sequences = out
    data.feature_names = data.feature_names + ["ax", "ay", "az"]
    return data


register_loader(".mcap", load_mcap)
