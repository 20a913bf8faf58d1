"""The chapter 4 study end to end (configs/experiments/ch4_small.yaml through the
runner): training in the thesis form with BIC on training tracks, novices on other
random tracks in every mode, the tables, the recognition report, the negative
control and the thesis comparison."""

import csv
import json

import pytest
import yaml

from lbg_net.study.ch4 import CONTROL, METRICS, MODES, TANK_ARM
from lbg_net.study.ch4_thesis import CLAIMS
from lbg_net.study.runner import CONFIG_COPY

pytestmark = pytest.mark.slow


def test_small_ch4_study(small_study):
    result, table, out = small_study("ch4")  # configs/experiments/ch4_small.yaml, run once a session
    config = yaml.safe_load((out / CONFIG_COPY).read_text())
    n, trials = config["subjects"], config["trials"]
    rows = list(csv.DictReader(open(out / "trials.csv")))
    # the three modes, the negative control and the tank arm (each guided mode again with
    # the tank; the study renders without one, as the thesis: issue 24)
    tank = {m + TANK_ARM for m in MODES if m != "NG"}
    assert {r["mode"] for r in rows} == set(MODES) | {CONTROL} | tank
    assert len(result.records) == n * trials * (len(MODES) + 1 + len(tank))
    for mode in MODES:
        assert mode in table
    for arm in (CONTROL, *tank):
        assert arm not in table  # the control and tank arms are reported apart, not in the ANOVA
    report = (out / "tank_arm.txt").read_text()
    for mode in ("SG-VIC", "MG-VIC"):   # every guided mode paired with its tank run on every subject
        assert f"  {mode:<8} obstacles_hit_pct" in report and f"({n * trials} pairs)" in report
    for metric in METRICS:
        assert metric in table and (out / f"{metric}.png").exists()
    assert f"F(2,{2 * (n - 1)})" in table  # (modes - 1)(subjects - 1)
    # tests ran on random tracks none of which was a training track
    training = json.loads((out / "models" / "training.json").read_text())
    test_tracks = {int(r["track_seed"]) for r in rows}
    assert len(test_tracks) == n * trials and not test_tracks & set(training["track_seeds"])
    assert training["setpoints"] == "thesis" and (out / "models" / "bic.png").exists()
    # every K is its BIC table's minimum over the grid it fitted ([3, 6, 9], extended where
    # the minimum sat on an edge)
    from lbg_net.models.modelfile import load_model

    for label, k in training["n_states"].items():
        bic = load_model(out / "models" / f"{label}.npz").training["bic"]
        fitted = [(b, n) for n, b in zip(bic["n_states"], bic["bic"]) if b is not None]
        assert k == bic["chosen"] == min(fitted)[1] and {3, 6, 9} <= set(bic["n_states"]), label
    # zero-gain guidance drove exactly as no guidance
    assert "max |difference| = 0\n" in (out / "negative_control.txt").read_text()
    assert all(" = 0" in line for line in (out / "negative_control.txt").read_text().splitlines()[1:])
    recognition = json.loads((out / "recognition.json").read_text())
    assert 0.0 <= recognition["window_accuracy"] <= 1.0 and recognition["start_prior"] == "occupancy"
    comparison = (out / "thesis_comparison.md").read_text()
    stated = [row for row in comparison.splitlines() if row.startswith(("| NC (%):", "| TC (s):", "| AC (m):"))]
    assert len(stated) == len(CLAIMS) + 3  # every pair the thesis states, and the three ANOVAs
    assert all(any(v in row for v in ("reproduced", "reversed")) for row in stated)
