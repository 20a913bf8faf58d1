"""Issue 18's target: a simulated 20-subject chapter 4 protocol through `lbg-net study run`,
killed (SIGKILL) mid-way and resumed, stores the same finished trials (and reports the same
tables) as an uninterrupted run; the trial the kill cut short is stored as aborted.

Run on the protocol's first 6 subjects (``--simulated-subjects 6``, 18 trials): one whole
balanced Latin square, every order of the three conditions once, as in the 20; the kill
comes after 7 rows, as the 20-subject run's after 25, in a session's second trial (S03's
once its first is stored): finished sessions to keep, one cut in mid-order, whole ones
still to run. What resuming has to get right (the journal, the torn trial, the per-subject
seeds) does not grow with the subjects."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
PROTOCOL = ROOT / "configs" / "studies" / "ch4_small.yaml"
SUBJECTS = 6              # of the protocol's 20: one of each of the 6 condition orders
TRIALS = SUBJECTS * 3     # x NG / SG-VIC / MG-VIC
KILL_AFTER_ROWS = 7       # of 18 trials: S03's first stored, its second under way


def study(*args: str, out: Path) -> list[str]:
    return [sys.executable, "-m", "lbg_net.cli", "study", *args, str(PROTOCOL), "--out", str(out)]


def rows(out: Path) -> list[dict]:
    path = out / "ch4_small" / "trials.csv"
    if not path.is_file():
        return []
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def starts(out: Path) -> int:
    path = out / "ch4_small" / "journal.jsonl"
    return path.read_text().count("\n") if path.is_file() else 0


def test_killed_and_resumed_study_equals_an_uninterrupted_one(tmp_path):
    a, b = tmp_path / "uninterrupted", tmp_path / "killed"
    run = ["run", "--simulated-subjects", str(SUBJECTS), "--quiet"]
    full = subprocess.Popen(study(*run, out=a), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    victim = subprocess.Popen(study(*run, out=b), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 240
    # kill while a trial is under way: its start is journalled, its row not written
    while not (len(rows(b)) >= KILL_AFTER_ROWS and starts(b) > len(rows(b))):
        assert victim.poll() is None, "the study ended before it could be killed"
        assert time.monotonic() < deadline, f"only {len(rows(b))} rows after 240 s"
        time.sleep(0.05)
    os.kill(victim.pid, signal.SIGKILL)
    assert victim.wait(timeout=30) == -signal.SIGKILL
    cut = len(rows(b))
    in_flight = starts(b) - cut
    assert cut < TRIALS and in_flight == 1

    resumed = subprocess.run(study(*run, "--resume", out=b), capture_output=True, text=True, timeout=280)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    out, _ = full.communicate(timeout=280)
    assert full.returncode == 0, out

    finished_a = [r for r in rows(a) if r["status"] == "finished"]
    finished_b = [r for r in rows(b) if r["status"] == "finished"]
    assert len(finished_a) == TRIALS and all(r["status"] == "finished" for r in rows(a))
    assert finished_b == finished_a  # same trials, same order, same values to the last digit
    aborted = [r for r in rows(b) if r["status"] == "aborted"]
    assert len(aborted) == in_flight and aborted[0]["end_reason"] == "interrupted"
    assert rows(b).index(aborted[0]) == cut  # marked where the kill cut the study
    assert {(r["subject"], r["index"]) for r in aborted} <= {(r["subject"], r["index"]) for r in finished_b}

    for out_dir in (a, b):
        done = subprocess.run(study("report", out=out_dir), capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
    for name in ("table.txt", "anova.csv", "pairs.csv", "means.csv", "trials.csv"):
        assert (a / "ch4_small" / "report" / name).read_bytes() == (b / "ch4_small" / "report" / name).read_bytes()

    again = subprocess.run(study(*run, out=b), capture_output=True, text=True, timeout=120)
    assert again.returncode == 2 and "subject S01 is finished" in again.stderr
    nothing = subprocess.run(study(*run, "--resume", out=b), capture_output=True, text=True, timeout=120)
    assert nothing.returncode == 0 and len(rows(b)) == TRIALS + in_flight
