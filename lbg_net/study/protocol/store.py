"""The per-study results store: one folder per protocol, one CSV row per trial.

Folder ``<root>/<protocol name>/``:

* ``protocol.yaml`` -- the protocol file the store was made with; a later run with a
  changed protocol is refused (its rows would mix two designs);
* ``trials.csv`` -- one row per trial, written only once the trial has ended, as one
  ``write`` of the whole line followed by ``fsync``; ``status`` is ``finished`` or
  ``aborted`` (metrics empty);
* ``journal.jsonl`` -- a ``start`` line (fsynced) before each trial runs. A start with no
  row after it is a trial the process did not live to finish: :meth:`ResultsStore.recover`
  writes it as ``aborted`` (reason ``interrupted``), so no trial is ever half-recorded
  without being marked;
* ``models/``, ``sessions/`` -- what the executors write (trained models, MCAP files).

A crash can tear only the last line of ``trials.csv`` (no newline yet); opening the store
cuts it off and the journal then marks that trial aborted.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
from collections.abc import Sequence
from pathlib import Path

from lbg_net.errors import ConfigError
from lbg_net.study.protocol.schedule import TrialPlan

TRIALS = "trials.csv"
JOURNAL = "journal.jsonl"
PROTOCOL_COPY = "protocol.yaml"
#: columns every row has, before the task's own
KEY_COLUMNS = ("subject", "mode", "phase", "index", "task", "trial", "group", "guidance", "status", "end_reason",
               "executor", "seed")
FINISHED, ABORTED = "finished", "aborted"


def _append_durably(path: Path, text: str) -> None:
    """One write of ``text`` in append mode, then fsync: a crash leaves it whole or torn at
    the end, never interleaved."""
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        data = text.encode()
        while data:
            data = data[os.write(fd, data):]
        os.fsync(fd)
    finally:
        os.close(fd)


def _cut_torn_tail(path: Path) -> int:
    """Drop a last line that has no newline (a write cut by a crash); bytes dropped."""
    data = path.read_bytes()
    if not data or data.endswith(b"\n"):
        return 0
    keep = data.rfind(b"\n") + 1
    with path.open("r+b") as fh:
        fh.truncate(keep)
        fh.flush()
        os.fsync(fh.fileno())
    return len(data) - keep


class ResultsStore:
    """Open (or create) the store of ``protocol_file`` under ``root``, with ``columns`` (the
    task's metric columns) after :data:`KEY_COLUMNS`."""

    def __init__(self, root: str | Path, name: str, protocol_file: str | Path, columns: Sequence[str]):
        self.folder = Path(root) / name
        self.columns = tuple(KEY_COLUMNS) + tuple(c for c in columns if c not in KEY_COLUMNS)
        self.torn_bytes = 0
        source = Path(protocol_file).read_bytes()
        copy = self.folder / PROTOCOL_COPY
        if copy.is_file():
            if hashlib.sha256(copy.read_bytes()).digest() != hashlib.sha256(source).digest():
                raise ConfigError(f"this store was made with another version of the protocol ({copy}); "
                                  "use a new --out folder or restore the protocol file", file=str(protocol_file))
        else:
            self.folder.mkdir(parents=True, exist_ok=True)
            copy.write_bytes(source)
        path = self.folder / TRIALS
        if path.is_file():
            self.torn_bytes = _cut_torn_tail(path)
            header = path.read_text().partition("\n")[0].split(",")
            if header != list(self.columns):
                raise ConfigError(f"columns {header} differ from this code's {list(self.columns)}", file=str(path))
        else:
            _append_durably(path, ",".join(self.columns) + "\n")
        journal = self.folder / JOURNAL
        if journal.is_file():
            _cut_torn_tail(journal)

    # ----------------------------------------------------------------- reading

    def rows(self, subject: str | None = None) -> list[dict[str, str]]:
        with (self.folder / TRIALS).open(newline="") as fh:
            rows = list(csv.DictReader(fh))
        return [r for r in rows if subject is None or r["subject"] == subject]

    def finished_indices(self, subject: str) -> set[int]:
        return {int(r["index"]) for r in self.rows(subject) if r["status"] == FINISHED}

    def test_rows(self) -> list[dict[str, str]]:
        """The finished test trials: what the analysis reads."""
        return [r for r in self.rows() if r["status"] == FINISHED and r["phase"] == "test"]

    def started(self, subject: str) -> bool:
        """Whether any trial of ``subject`` was ever started (journalled)."""
        return any(s["subject"] == subject for s in self._starts())

    def _starts(self) -> list[dict]:
        path = self.folder / JOURNAL
        if not path.is_file():
            return []
        return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]

    # ----------------------------------------------------------------- writing

    def begin(self, plan: TrialPlan, executor: str) -> None:
        """Journal that ``plan`` starts (before anything of it runs)."""
        line = json.dumps({"event": "start", "subject": plan.subject, "index": plan.index, "executor": executor})
        _append_durably(self.folder / JOURNAL, line + "\n")

    def append(self, row: dict) -> None:
        unknown = sorted(set(row) - set(self.columns))
        if unknown:
            raise ValueError(f"row has columns the store does not: {unknown}")
        buf = io.StringIO()
        csv.DictWriter(buf, fieldnames=self.columns, restval="", lineterminator="\n").writerow(
            {k: ("" if v is None else v) for k, v in row.items()})
        _append_durably(self.folder / TRIALS, buf.getvalue())

    def plan_row(self, plan: TrialPlan, status: str, end_reason: str, executor: str, seed: int | None = None,
                 metrics: dict | None = None) -> dict:
        return {"subject": plan.subject, "mode": plan.condition, "phase": plan.phase, "index": plan.index,
                "task": plan.task, "trial": plan.repetition, "group": plan.group, "guidance": plan.guidance,
                "status": status, "end_reason": end_reason, "executor": executor, "seed": seed, **(metrics or {})}

    def recover(self, plans: Sequence[TrialPlan]) -> list[TrialPlan]:
        """Mark as aborted (reason ``interrupted``) every journalled start of one subject's
        ``plans`` that has no row after it; returns those plans."""
        if not plans:
            return []
        subject, by_index = plans[0].subject, {p.index: p for p in plans}
        starts: dict[int, list[str]] = {}
        for start in self._starts():
            if start["subject"] == subject:
                starts.setdefault(start["index"], []).append(start["executor"])
        rows: dict[int, int] = {}
        for r in self.rows(subject):
            rows[int(r["index"])] = rows.get(int(r["index"]), 0) + 1
        lost = []
        for index, executors in sorted(starts.items()):
            missing = len(executors) - rows.get(index, 0)
            if missing > 0 and index in by_index:
                for executor in executors[-missing:]:
                    self.append(self.plan_row(by_index[index], ABORTED, "interrupted", executor))
                lost.append(by_index[index])
        return lost
