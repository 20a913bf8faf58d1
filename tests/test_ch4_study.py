"""The chapter 4 study runs small and its table has every column."""

import csv
from pathlib import Path

import pytest

from lbg_net.study.runner import run_study
from lbg_net.study.ch4 import METRICS, MODES

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[1]


def test_small_ch4_study(tmp_path):
    result, table, out = run_study(ROOT / "configs" / "experiments" / "ch4_small.yaml", tmp_path, quiet=True)
    assert len(result.records) == 3 * len(MODES)
    for mode in MODES:
        assert mode in table
    for metric in METRICS:
        assert metric in table
        assert (out / f"{metric}.png").exists() or any(metric in p.name for p in out.glob("*.png"))
    rows = list(csv.DictReader(open(out / "trials.csv")))
    assert {r["mode"] for r in rows} == set(MODES)
    assert (out / "models" / "inference.yaml").exists()
    assert "F(" in table or "F =" in table
